"""The one exception type a user can cause, and how the command line shows it.

Raise `UserError(cause, fix)` for anything the user can mend (a bad parameter file, a
missing serial port, a corrupt log, a missing toolchain). The command line prints it as one
clear message and exits 2; it never shows a traceback for these.
"""
from __future__ import annotations


class UserError(Exception):
    """An error the user can fix: `cause` says what is wrong, `fix` what to do."""

    def __init__(self, cause: str, fix: str = "") -> None:
        super().__init__(cause)
        self.cause = cause
        self.fix = fix

    def __str__(self) -> str:
        return f"{self.cause}\n  fix: {self.fix}" if self.fix else self.cause
