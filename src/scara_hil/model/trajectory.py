"""Periodic C² desired trajectories q_d(t), q̇_d(t), q̈_d(t) with period δ.

The learning rules store one value per sample of the period, so a trajectory that does not
repeat exactly with δ, or whose derivatives do not belong to its positions, would make the
controller learn the wrong thing. Both are checked when a trajectory is built.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from ..errors import ScaraHilError

Evaluator = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


class TrajectoryError(ScaraHilError, ValueError):
    """A reference motion that is not periodic, smooth or finite."""


class Trajectory:
    """A periodic desired motion; `evaluate(t)` gives q_d, q̇_d, q̈_d of shape (len(t), 2)."""

    def __init__(self, period: float, evaluate: Evaluator, description: str):
        if not period > 0:
            raise TrajectoryError(f"the period must be positive, got {period}")
        self.period, self.description = float(period), description
        self._evaluate = evaluate
        self._check()

    @classmethod
    def fourier(cls, period: float, offset, cos, sin, frequency: float | None = None):
        """q_i(t) = offset_i + Σ_h cos[i,h−1] cos(hωt) + sin[i,h−1] sin(hωt), ω = 2π·frequency."""
        offset, cos, sin = (np.asarray(x, dtype=float) for x in (offset, cos, sin))
        omega = 2 * np.pi * (1.0 / period if frequency is None else frequency)
        h = np.arange(1, cos.shape[1] + 1) * omega          # harmonic frequencies, rad/s

        def evaluate(t):
            wt = np.multiply.outer(np.atleast_1d(t), h)     # (n, H)
            c, s = np.cos(wt), np.sin(wt)
            q = offset + c @ cos.T + s @ sin.T
            qd = (-s * h) @ cos.T + (c * h) @ sin.T
            qdd = (-c * h**2) @ cos.T + (-s * h**2) @ sin.T
            return q, qd, qdd

        return cls(period, evaluate, f"fourier ({cos.shape[1]} harmonics at {omega / 2 / np.pi:g} Hz)")

    @classmethod
    def sinusoid(cls, period: float, amplitude, offset=(0.0, 0.0), phase=(0.0, 0.0),
                 frequency: float | None = None):
        """q_i = offset_i + A_i sin(2π f t + φ_i): the paper's q_d = ±(π/6) sin 2πt."""
        amplitude, phase = np.asarray(amplitude, float), np.asarray(phase, float)
        traj = cls.fourier(period, offset, (amplitude * np.sin(phase))[:, None],
                           (amplitude * np.cos(phase))[:, None], frequency)
        traj.description = f"sinusoid {np.round(amplitude, 4).tolist()} rad"
        return traj

    @classmethod
    def from_samples(cls, period: float, t, q, qd=None):
        """A periodic cubic spline through sampled positions over one period (t[0] to t[0] + δ)."""
        from scipy.interpolate import CubicSpline

        t, q = np.asarray(t, float), np.asarray(q, float)
        if t.ndim != 1 or q.shape != (len(t), 2) or len(t) < 4:
            raise TrajectoryError("samples need columns t, q1, q2 and at least 4 rows")
        if np.any(np.diff(t) <= 0):
            raise TrajectoryError("sample times must increase")
        if not np.isclose(t[-1] - t[0], period, rtol=0, atol=1e-9 * period):
            raise TrajectoryError(f"samples span {t[-1] - t[0]:g} s, not one period of {period:g} s")
        if not np.allclose(q[0], q[-1], rtol=0, atol=1e-9):
            raise TrajectoryError(f"not periodic: q(t0) = {q[0].tolist()} but q(t0 + δ) = {q[-1].tolist()}")
        spline = CubicSpline(t, q, bc_type="periodic")
        if qd is not None:
            qd = np.asarray(qd, float)
            worst = np.abs(spline(t, 1) - qd).max()
            scale = max(np.abs(qd).max(), 1e-6)
            if worst > 1e-2 * scale:
                raise TrajectoryError(f"derivatives inconsistent: the given q̇ differs from dq/dt by "
                                      f"up to {worst:.3g} rad/s ({100 * worst / scale:.1f} % of its peak)")

        def evaluate(times):
            tt = t[0] + np.mod(np.atleast_1d(times) - t[0], period)
            return spline(tt), spline(tt, 1), spline(tt, 2)

        return cls(period, evaluate, f"spline through {len(t)} samples")

    def evaluate(self, t):
        return self._evaluate(np.atleast_1d(np.asarray(t, dtype=float)))

    def sampled(self, sample_period: float) -> np.ndarray:
        """One period at the control rate: array (M, 3, 2) of (q_d, q̇_d, q̈_d) at t = j T."""
        m = self.samples_per_period(sample_period)
        q, qd, qdd = self.evaluate(np.arange(m) * sample_period)
        return np.ascontiguousarray(np.stack([q, qd, qdd], axis=1))

    def samples_per_period(self, sample_period: float) -> int:
        m = self.period / sample_period
        if abs(m - round(m)) > 1e-9 * m:
            raise TrajectoryError(f"the period {self.period:g} s is not a whole number of "
                                  f"{sample_period:g} s samples")
        return int(round(m))

    def _check(self, n: int = 2000) -> None:
        """Refuse a motion that does not repeat with δ or whose derivatives do not match."""
        t = np.linspace(0.0, self.period, n, endpoint=False)
        now, later = self.evaluate(t), self.evaluate(t + self.period)
        for name, a, b in zip(("q", "q̇", "q̈"), now, later):
            scale = max(np.abs(a).max(), 1e-9)
            if np.abs(a - b).max() > 1e-6 * scale:
                raise TrajectoryError(f"not periodic with δ = {self.period:g} s: {name}(t + δ) ≠ {name}(t)")
        h = self.period * 1e-5
        for name, lower, upper in (("q̇", 0, 1), ("q̈", 1, 2)):
            numeric = (self.evaluate(t + h)[lower] - self.evaluate(t - h)[lower]) / (2 * h)
            given = now[upper]
            scale = max(np.abs(given).max(), 1e-6)
            if np.abs(numeric - given).max() > 1e-4 * scale:
                raise TrajectoryError(f"derivatives inconsistent: {name} is not the derivative of the "
                                      f"{'position' if lower == 0 else 'velocity'}")
