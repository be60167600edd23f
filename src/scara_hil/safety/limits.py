"""Host-side limits: what may reach the wire, and where the joints may go."""
from __future__ import annotations

import math

import numpy as np

from ..errors import Fault


class TorqueGuard:
    """Clamp commands to the actuator limits; a NaN or infinite command is a fault, never sent."""

    def __init__(self, limit: np.ndarray):
        self.limit = np.asarray(limit, float)
        self._bounds = [float(x) for x in self.limit]     # per cycle on floats: np.clip costs ~8 µs

    def __call__(self, tau: np.ndarray) -> tuple[np.ndarray, bool]:
        """(the command to send: a new array, the loop's own; whether it was clamped)."""
        values = tau.tolist()
        if not all(map(math.isfinite, values)):
            raise Fault("nan", f"controller output {values} is not finite; nothing was sent")
        clamped = [min(max(x, -bound), bound) for x, bound in zip(values, self._bounds)]
        return np.array(clamped), clamped != values


class SoftLimits:
    """Joint position and velocity bounds inside the hard ones: crossing one is a fault."""

    def __init__(self, position: np.ndarray | None, velocity: np.ndarray | None,
                 tracking_error: float | None = None):
        self.position, self.velocity = position, velocity      # (2, 2) [lo, hi] per joint; (2,)
        self.tracking_error = tracking_error
        # checked every cycle on Python floats: numpy's per-element access costs ~10 µs a cycle
        self._position = None if position is None else np.asarray(position, float).tolist()
        self._velocity = None if velocity is None else np.asarray(velocity, float).tolist()

    def check(self, q: np.ndarray, qd: np.ndarray, error: np.ndarray | None = None) -> None:
        if self.tracking_error is not None and error is not None:
            size = list(map(abs, error.tolist()))
            worst = max(size)
            if worst > self.tracking_error:
                raise Fault("limit", f"tracking error {worst:.3f} rad exceeds {self.tracking_error:g} rad "
                                     f"(joint {size.index(worst) + 1}: jammed or running away?)")
        if self._position is not None:
            for j, (x, (lo, hi)) in enumerate(zip(q.tolist(), self._position)):
                if not lo <= x <= hi:
                    raise Fault("limit", f"joint {j + 1} at {x:.4f} rad is outside its soft limits "
                                         f"[{lo:g}, {hi:g}] rad")
        if self._velocity is not None:
            for j, (v, bound) in enumerate(zip(qd.tolist(), self._velocity)):
                if abs(v) > bound:
                    raise Fault("limit", f"joint {j + 1} moves at {v:.3f} rad/s, over its soft limit "
                                         f"{bound:g} rad/s")


class MissPolicy:
    """Latches a fault on `consecutive` misses in a row, or more than `max_in_window` misses
    in the last `window` cycles (overruns, stale feedback)."""

    def __init__(self, kind: str, consecutive: int, max_in_window: int, window: int):
        self.kind, self.consecutive, self.max_in_window = kind, consecutive, max_in_window
        self.history = bytearray(window)        # 0 or 1 per cycle (a bytearray: numpy's items cost more)
        self.k = 0
        self.run = 0
        self.in_window = 0

    def record(self, missed: bool) -> None:
        slot = self.k % len(self.history)
        missed = 1 if missed else 0
        self.in_window += missed - self.history[slot]
        self.history[slot] = missed
        self.k += 1
        self.run = self.run + 1 if missed else 0
        if self.consecutive and self.run >= self.consecutive:
            raise Fault(self.kind, f"{self.run} consecutive {self.kind} cycles (policy: {self.consecutive})")
        if self.max_in_window and self.in_window > self.max_in_window:
            raise Fault(self.kind, f"{self.in_window} {self.kind} cycles in the last {len(self.history)} "
                                   f"(policy: at most {self.max_in_window})")


class StaleCommandHold:
    """A cycle without fresh feedback sends what the last fresh cycle commanded (zero before
    the first): its own command would come from a predicted state, and a prediction must never
    move the arm further than a measurement did. Drives hold their last target the same way
    when an RPDO is missing."""

    def __init__(self, joints: int = 2):
        self.held = np.zeros(joints)

    def __call__(self, tau: np.ndarray, stale: bool) -> np.ndarray:
        """tau: the guard's command, an array no one else holds (so it is kept without a copy)."""
        if stale:
            return self.held.copy()
        self.held = tau
        return tau
