"""The simulated plant: true dynamics, disturbance, zero-order-hold torque, fixed-step RK4.

D(q) q̈ + B(q, q̇) q̇ + g(q̇) + d1(t) + d2 = τ (eq. 1). Between two control samples τ and d2 are
held; d1 is taken at each RK4 stage time. The step is checked against scipy's solve_ivp.
"""
import numpy as np
from .._numba_cache import njit

from .dynamics import acceleration


def periodic_disturbance(t, period, d_cos, d_sin) -> np.ndarray:
    """d1(t) = Σ_h cos[:, h] cos(2πht/δ) + sin[:, h] sin(2πht/δ); shape (len(t), 2) or (2,)."""
    wt = np.multiply.outer(np.asarray(t, dtype=float), 2 * np.pi / period * np.arange(1, d_cos.shape[1] + 1))
    return np.cos(wt) @ np.asarray(d_cos).T + np.sin(wt) @ np.asarray(d_sin).T


def disturbance_table(period, d_cos, d_sin, dt, substeps) -> np.ndarray:
    """d1 at every RK4 stage time of one period: (M, 2·substeps + 1, 2), row j at jT + i h/2.

    d1 repeats with δ, so the integrator looks it up instead of evaluating trigonometry.
    """
    m = int(round(period / dt))
    stages = np.arange(2 * substeps + 1) * (dt / substeps / 2)
    t = np.arange(m)[:, None] * dt + stages[None, :]
    return np.ascontiguousarray(periodic_disturbance(t, period, d_cos, d_sin))


@njit(cache=True)
def _derivative(theta, x, tau1, tau2, d1):
    """ẋ for x = (q1, q2, q̇1, q̇2) as a tuple: no arrays inside the integrator."""
    a1, a2 = acceleration(theta, x[1], x[2], x[3], tau1 - d1[0], tau2 - d1[1])
    return x[2], x[3], a1, a2


@njit(cache=True)
def advance(theta, q, qd, tau_minus_d2, d1_stages, dt, substeps):
    """Integrate one control period dt with `substeps` RK4 steps; returns the new (q, q̇).

    d1_stages[i] is d1 at t0 + i h/2 (h = dt / substeps), from disturbance_table.
    """
    h = dt / substeps
    u1, u2 = tau_minus_d2[0], tau_minus_d2[1]
    x = (q[0], q[1], qd[0], qd[1])
    for i in range(substeps):
        k1 = _derivative(theta, x, u1, u2, d1_stages[2 * i])
        x2 = (x[0] + 0.5 * h * k1[0], x[1] + 0.5 * h * k1[1], x[2] + 0.5 * h * k1[2], x[3] + 0.5 * h * k1[3])
        k2 = _derivative(theta, x2, u1, u2, d1_stages[2 * i + 1])
        x3 = (x[0] + 0.5 * h * k2[0], x[1] + 0.5 * h * k2[1], x[2] + 0.5 * h * k2[2], x[3] + 0.5 * h * k2[3])
        k3 = _derivative(theta, x3, u1, u2, d1_stages[2 * i + 1])
        x4 = (x[0] + h * k3[0], x[1] + h * k3[1], x[2] + h * k3[2], x[3] + h * k3[3])
        k4 = _derivative(theta, x4, u1, u2, d1_stages[2 * i + 2])
        x = (x[0] + h / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
             x[1] + h / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
             x[2] + h / 6.0 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
             x[3] + h / 6.0 * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]))
    return np.array([x[0], x[1]]), np.array([x[2], x[3]])


def random_disturbance(bound: float, n: int, seed: int) -> np.ndarray:
    """d2: one value per control sample, uniform over the disc |d2| ≤ bound, reproducible by seed.

    Sample k is drawn from row k of one (n, 2) draw, so a longer run shares a shorter one's start.
    """
    u = np.random.default_rng(seed).random((n, 2))
    radius, angle = bound * np.sqrt(u[:, 0]), 2 * np.pi * u[:, 1]
    return np.ascontiguousarray(np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=1))


class HeldTorquePlant:
    """The true plant stepped one control period at a time with its torque held, d1 and d2
    included: what firmware_sim integrates between SYNCs and the direct device per exchange.

    d2 repeats after 1000 periods; its first samples are simulate()'s for the same seed.
    """

    def __init__(self, plant):
        """plant: an experiment.Plant (or Experiment): robot, disturbance, trajectory, timing."""
        self.theta = plant.robot.theta()
        self.dt, self.substeps = plant.sample_period, plant.substeps
        self.m = plant.trajectory.samples_per_period(self.dt)
        dist = plant.disturbance
        self.d1 = disturbance_table(plant.trajectory.period, dist.cos, dist.sin, self.dt, self.substeps)
        self.d2 = random_disturbance(dist.bound, 1000 * self.m, dist.seed)
        self.state = plant.initial_state()
        self.k = 0
        self.step(np.zeros(2), advance_clock=False)      # load the compiled integrator now

    def step(self, tau, *, advance_clock: bool = True) -> None:
        k = self.k
        q, qd = advance(self.theta, self.state[:2], self.state[2:], np.asarray(tau, float) - self.d2[k % len(self.d2)],
                        self.d1[k % self.m], self.dt, self.substeps)
        if advance_clock:
            self.state = np.concatenate([q, qd])
            self.k += 1
