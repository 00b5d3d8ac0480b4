"""The CLI commands that are only a command (eval, models, run, export, choose, fit, scenes, explain, advise); cli.COMMANDS lists them all."""
