"""The simulated plant: true dynamics, disturbance, zero-order-hold torque, fixed-step RK4.

D(q) q̈ + B(q, q̇) q̇ + g(q̇) + d1(t) + d2 = τ (eq. 1). Between two control samples τ and d2 are
held; d1 is evaluated at each RK4 stage. The step is checked against scipy's solve_ivp.
"""
import numpy as np
from numba import njit

from ..model.kernels import forward_dynamics


@njit(cache=True)
def periodic_disturbance(t, omega, d_cos, d_sin):
    """d1(t) = Σ_h cos[:, h] cos(hωt) + sin[:, h] sin(hωt)."""
    out = np.zeros(2)
    for h in range(d_cos.shape[1]):
        wt = (h + 1) * omega * t
        out += d_cos[:, h] * np.cos(wt) + d_sin[:, h] * np.sin(wt)
    return out


@njit(cache=True)
def acceleration(theta, q, qd, tau_minus_d2, t, omega, d_cos, d_sin):
    return forward_dynamics(theta, q, qd, tau_minus_d2 - periodic_disturbance(t, omega, d_cos, d_sin))


@njit(cache=True)
def advance(theta, q, qd, tau_minus_d2, t0, dt, substeps, omega, d_cos, d_sin):
    """Integrate one control period dt with `substeps` RK4 steps; returns the new (q, q̇)."""
    h = dt / substeps
    for i in range(substeps):
        t = t0 + i * h
        k1q, k1v = qd, acceleration(theta, q, qd, tau_minus_d2, t, omega, d_cos, d_sin)
        q2, v2 = q + 0.5 * h * k1q, qd + 0.5 * h * k1v
        k2q, k2v = v2, acceleration(theta, q2, v2, tau_minus_d2, t + 0.5 * h, omega, d_cos, d_sin)
        q3, v3 = q + 0.5 * h * k2q, qd + 0.5 * h * k2v
        k3q, k3v = v3, acceleration(theta, q3, v3, tau_minus_d2, t + 0.5 * h, omega, d_cos, d_sin)
        q4, v4 = q + h * k3q, qd + h * k3v
        k4q, k4v = v4, acceleration(theta, q4, v4, tau_minus_d2, t + h, omega, d_cos, d_sin)
        q = q + (h / 6.0) * (k1q + 2.0 * k2q + 2.0 * k3q + k4q)
        qd = qd + (h / 6.0) * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
    return q, qd


def random_disturbance(bound: float, n: int, seed: int) -> np.ndarray:
    """d2: one value per control sample, uniform over the disc |d2| ≤ bound, reproducible by seed."""
    rng = np.random.default_rng(seed)
    radius = bound * np.sqrt(rng.random(n))
    angle = rng.uniform(0.0, 2 * np.pi, n)
    return np.ascontiguousarray(np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=1))
