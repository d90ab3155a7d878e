"""User-facing errors: each is reported as one line and exits with code 2."""


class UserError(Exception):
    """Bad input from a user: a one-line message, exit code 2, no traceback."""


class DesignError(UserError, ValueError):
    """A design parameter is out of range or inconsistent with another one."""


class CheckError(UserError):
    """A rendered design fails a manufacturability check."""
