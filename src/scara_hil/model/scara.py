"""ScaraModel: the two-joint SCARA's dynamics as a small public API for scripts and notebooks."""
from __future__ import annotations


import numpy as np

from . import dynamics
from .parameters import Arm


def _vec(x) -> np.ndarray:
    arr = np.ascontiguousarray(x, dtype=float)
    if arr.shape != (2,):
        raise ValueError(f"expected a joint vector of shape (2,), got {arr.shape}")
    return arr


class ScaraModel:
    """D(q) q̈ + B(q, q̇) q̇ + g(q̇) = τ with θ1..θ10 (paper, eq. 1 and section 4)."""

    def __init__(self, theta):
        theta = np.ascontiguousarray(theta, dtype=float)
        if theta.shape != (dynamics.N_THETA,):
            raise ValueError(f"theta must have shape (10,), got {theta.shape}")
        self.theta = theta

    @classmethod
    def from_arm(cls, arm: Arm) -> "ScaraModel":
        return cls(arm.theta())

    def inertia(self, q) -> np.ndarray:
        """D(q), 2x2, symmetric positive definite."""
        return dynamics.inertia(self.theta, _vec(q))

    def coriolis(self, q, qd) -> np.ndarray:
        """B(q, q̇), 2x2, with Ḋ − 2B skew (NOTES.md's signs)."""
        return dynamics.coriolis(self.theta, _vec(q), _vec(qd))

    def friction(self, qd) -> np.ndarray:
        """g(q̇): viscous plus Coulomb (the SCARA is horizontal: no gravity)."""
        return dynamics.friction(self.theta, _vec(qd))

    def inverse_dynamics(self, q, qd, qdd) -> np.ndarray:
        """τ that gives q̈ at (q, q̇)."""
        return dynamics.inverse_dynamics(self.theta, _vec(q), _vec(qd), _vec(qdd))

    def forward_dynamics(self, q, qd, tau) -> np.ndarray:
        """q̈ under τ at (q, q̇)."""
        return dynamics.forward_dynamics(self.theta, _vec(q), _vec(qd), _vec(tau))

    def regressor(self, q, qd, v, a) -> np.ndarray:
        """Y (2x10) with Y θ = D(q) a + B(q, q̇) v + g(q̇)."""
        return dynamics.regressor(_vec(q), _vec(qd), _vec(v), _vec(a))

    def error_regressor(self, q, qd, q_des, qd_des, qdd_des, a_gain: float) -> np.ndarray:
        """Y_e (2x10), the computed-error regressor of τ_ce = Y_e θ̂."""
        return dynamics.error_regressor(_vec(q), _vec(qd), _vec(q_des), _vec(qd_des),
                                       _vec(qdd_des), float(a_gain))
