"""One module per ``twin`` subcommand; each provides ``register(subparsers) -> None``."""
