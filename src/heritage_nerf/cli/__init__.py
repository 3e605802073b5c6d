"""Command-line interface: thin subcommands that parse arguments, call the library, set exit codes."""
