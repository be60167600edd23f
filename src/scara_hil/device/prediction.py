"""What a stale cycle reports: the last measured state carried forward.

Holding q̇ over a missing sample is an error of q̈ T in q̇, ~0.05 rad/s on this trajectory and
50× the z the learning works at: every stale cycle kicked the feedback and wrote that kick
into the learning memory (README, "Interpretations"). Carrying the last measured acceleration
instead leaves an error of the order of the jerk times T².
"""
from __future__ import annotations

import numpy as np


class StatePredictor:
    def __init__(self, sample_period: float):
        self.dt = sample_period
        self.q = self.qd = None          # the newest state, measured or predicted
        self._pair = None                # q̇ of the last two consecutive measurements
        self._measured_last = False

    def start_from(self, q: np.ndarray, qd: np.ndarray) -> None:
        """The state read before arming (SDO): a first cycle without feedback predicts from it,
        never from an origin the arm is not at (its feedback would command the torque limits)."""
        self.q, self.qd = np.array(q, float), np.array(qd, float)
        self._pair, self._measured_last = None, False

    def measured(self, q: np.ndarray, qd: np.ndarray) -> None:
        """A cycle with complete feedback (every cycle: the acceleration is worked out only when
        a cycle needs it)."""
        if self._measured_last:
            self._pair = (self.qd, qd)
        self.q, self.qd, self._measured_last = q, qd, True

    @property
    def acceleration(self) -> np.ndarray:
        """From the last two consecutive measurements (zero before any)."""
        if self._pair is None:
            return np.zeros(2)
        before, after = self._pair
        return (after - before) / self.dt

    def predict(self) -> tuple[np.ndarray, np.ndarray] | None:
        """A cycle without feedback: one period on from the newest state at constant acceleration;
        None before any state (nothing to predict from)."""
        if self.q is None:
            return None
        dt, a = self.dt, self.acceleration
        self.q, self.qd = self.q + self.qd * dt + 0.5 * a * dt * dt, self.qd + a * dt
        self._measured_last = False
        return self.q, self.qd
