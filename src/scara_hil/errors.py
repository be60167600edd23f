"""The errors scara-hil raises on purpose, in one family, and the exit status of each.

Every such error derives from ScaraHilError: a user can act on it, so the CLI says it in one
line and exits with its status. Anything else that escapes a command is a defect and is shown
whole. A Fault is what ends a run (the loop's one safe stop); a DeviceFault is the rig's own.
"""
from __future__ import annotations

REFUSED = 2          # the input: a configuration, an argument, a file or folder
RIG = 3              # the bus or the drives, or a fault that ended a run
NOT_READY = 4        # doctor: the rig failed a check (run: so it was not armed)
INTERRUPTED = 130    # Ctrl-C
TERMINATED = 143     # SIGTERM

FAULT_EXIT_STATUS = {"interrupt": INTERRUPTED, "sigterm": TERMINATED}     # any other kind: RIG


class ScaraHilError(Exception):
    """The base: `exit_status` is what the CLI returns, `headline` what it says before the message."""
    exit_status = REFUSED
    headline = ""

    def said(self) -> str:
        return f"{self.headline}{self}"


class UsageError(ScaraHilError, ValueError):
    """Arguments that do not go together or make no sense (after argparse's own checks)."""


class Fault(ScaraHilError, RuntimeError):
    """What ends a run, from any layer, with a kind (limit, stale, heartbeat, drive, bus, …) and
    a reason: the loop catches it, runs the single safe sequence and exits non-zero."""

    def __init__(self, kind: str, reason: str):
        self.kind, self.reason = kind, reason
        super().__init__(f"{kind}: {reason}")

    @property
    def exit_status(self) -> int:
        return FAULT_EXIT_STATUS.get(self.kind, RIG)

    @property
    def stopped_by(self) -> str:
        """"kind: reason", as summary.json and the log's fault event say it."""
        return f"{self.kind}: {self.reason}"


class DeviceFault(Fault):
    """The rig reported or suffered a fault; the loop must go to its safe end. The one exception
    a Device raises: kind says whose (drive: a drive refused or faulted; bus: the interface
    refused a frame or went bus-off; heartbeat: a drive fell silent)."""
    headline = "drives not ready: "

    def __init__(self, message: str, kind: str = "drive"):
        super().__init__(kind, message)

    def __str__(self) -> str:
        return self.reason              # the rig's own words (doctor's lines, the CLI's)


def refusal(exc: BaseException) -> tuple[int, str] | None:
    """(exit status, line) for an error a user can act on; None for a defect. Beside the family:
    the operating system's and python-can's own errors, by what they were about."""
    if isinstance(exc, ScaraHilError):
        return exc.exit_status, exc.said()
    if isinstance(exc, MemoryError):        # e.g. --trials far beyond what the machine can record
        return REFUSED, f"not enough memory for what was asked: {exc or 'an allocation failed'}"
    if isinstance(exc, OSError) and exc.filename is not None:      # a file or folder, not the bus
        return REFUSED, f"cannot write {exc.filename}: {exc.strerror}"
    import can                                                     # loaded by then if a bus was used
    if isinstance(exc, (OSError, can.CanError)):
        return RIG, f"bus error: {exc}"
    return None
