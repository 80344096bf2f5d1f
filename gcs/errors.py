"""User-facing errors: the CLI prints them as one line and exits non-zero."""


class UserError(Exception):
    """Bad input or an unusable environment, explained in one line (exit code 2)."""

    exit_code = 2
