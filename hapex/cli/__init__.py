"""Command line (typer + rich). Each command lives in its own module with a ``register(app)``."""
