"""Faults: any failure, from any layer, as one exception with a kind and a reason.

The loop catches Fault (and the device's own errors, wrapped), runs the single safe sequence
— zero torque, quick stop, drives disabled, trial log closed — and exits non-zero.
"""
from __future__ import annotations

EXIT_CODES = {"limit": 3, "overrun": 3, "stale": 3, "heartbeat": 3, "drive": 3, "emcy": 3,
              "nan": 3, "bus": 3, "interrupt": 130, "sigterm": 143}


class Fault(RuntimeError):
    def __init__(self, kind: str, reason: str):
        self.kind, self.reason = kind, reason
        super().__init__(f"{kind}: {reason}")

    @property
    def exit_code(self) -> int:
        return EXIT_CODES.get(self.kind, 3)
