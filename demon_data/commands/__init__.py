"""One module per ``demon-data`` command, each with ``register(subparsers)``."""
