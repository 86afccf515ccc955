"""The one exception type for bad input: the CLI prints it as a single ``error:`` line (exit 2)."""


class InputError(ValueError):
    """Input that cannot be used: unreadable or malformed files, non-finite numbers, wrong shapes."""
