"""User-facing errors: each is reported as one line and exits with code 2; stops by signal."""

import signal


class UserError(Exception):
    """Bad input from a user: a one-line message, exit code 2, no traceback."""


class DesignError(UserError, ValueError):
    """A design parameter is out of range or inconsistent with another one."""


class CheckError(UserError):
    """A rendered design fails a manufacturability check."""


class Stopped(KeyboardInterrupt):
    """SIGTERM or SIGHUP asked this process to stop: unwound like Ctrl-C, exit code 128 + signal."""

    def __init__(self, signum: int):
        super().__init__(f"stopped by {signal.Signals(signum).name}")
        self.signum = signum

    @property
    def exit_code(self) -> int:
        return 128 + self.signum
