"""The subcommands of the geodex-drake command line (geodex_drake.cli dispatches to them)."""
