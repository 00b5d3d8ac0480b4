"""The `run` client: options, plan, cache, executor, records and report (it alone owns cache and output)."""
