"""The CLI commands that are only a command (eval, models, run, export); cli.COMMANDS lists them all."""
