"""The two exception types a run can end in besides a verdict, and how each is told apart.

Raise `UserError(cause, fix)` for anything the user can mend (a bad parameter file, a
missing serial port, a corrupt log, a missing toolchain): the command line prints one clear
message and exits 2. Raise `MachineError(cause, kept)` when the machine failed the run, not
the walker nor the user (a worker or scheduler lost, the disk full, out of memory, a
toolchain that broke while it ran): one line naming the cause and what of the run is kept
on disk, exit 3. Neither ever shows a traceback (host/cli.py, docs/gate.md).
"""
from __future__ import annotations

import errno


class UserError(Exception):
    """An error the user can fix: `cause` says what is wrong, `fix` what to do."""

    def __init__(self, cause: str, fix: str = "") -> None:
        super().__init__(cause)
        self.cause = cause
        self.fix = fix

    def __str__(self) -> str:
        return f"{self.cause}\n  fix: {self.fix}" if self.fix else self.cause


class MachineError(Exception):
    """The machine failed the run: `cause` in one line, `kept` what of it is on disk."""

    def __init__(self, cause: str, kept: str = "") -> None:
        super().__init__(cause)
        self.cause = cause
        self.kept = kept

    def __str__(self) -> str:
        return f"{self.cause}; kept: {self.kept}" if self.kept else self.cause


# errno values that say the machine, not the path the user gave, failed a write or read
MACHINE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EIO, errno.ENOMEM, errno.EROFS})


def os_error(err: OSError, doing: str, fix: str, kept: str = "") -> Exception:
    """An OSError met while `doing` something, as the error it is: a MachineError for a full
    disk, an I/O error or no memory; otherwise a UserError (a path the user gave is wrong)."""
    reason = err.strerror or str(err)
    if err.errno in MACHINE_ERRNOS:
        return MachineError(f"{doing}: {reason}", kept)
    return UserError(f"{doing}: {reason}", fix)
