"""Subcommands of the `introspect` command line, one module each."""
