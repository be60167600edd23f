"""The PD loop as the learning sees it: how a feedforward torque u(j), added to the PD feedback
at sample j, moves the joints over one period of continuous, periodic motion.

The nominal arm linearised about the reference's mean configuration (inertia D(q̄), viscous
friction), discretised exactly under the zero-order hold, with the loop's own sampled PD
(τ = Γ(ė + a e) + u) and the rig's command delay d: what the classic iterative-learning
designs need (control/ilc.py). The motion repeats without a reset, so the response to an
impulse is folded over the period: u repeated every period gives q repeated every period, and
the period's maps from u to q are circulant, diagonal in the harmonics of 1/δ.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from ..model.dynamics import inertia, inverse_dynamics

FOLDS = 8       # periods the impulse response is followed for (it has decayed long before)


@dataclass(frozen=True)
class LoopModel:
    """impulse (m, 2, 2): q(j) of joint a for a unit u(0) of joint b, over one period, folded;
    velocity (m, 2, 2): the same for q̇; period_s: δ; delay: the rig's command delay d."""
    impulse: np.ndarray
    velocity: np.ndarray
    period_s: float
    delay: int

    @property
    def samples(self) -> int:
        return self.impulse.shape[0]

    def harmonics_hz(self) -> np.ndarray:
        """The frequencies of the rfft bins: 0, 1/δ, 2/δ, ..."""
        return np.arange(self.samples // 2 + 1) / self.period_s

    def frequency_response(self) -> np.ndarray:
        """P(e^{jωT}) at each harmonic of 1/δ: (m//2 + 1, 2, 2) complex, q per unit u."""
        return np.fft.rfft(self.impulse, axis=0)

    def velocity_response(self) -> np.ndarray:
        """The same for q̇."""
        return np.fft.rfft(self.velocity, axis=0)

    def z_response(self, a: float) -> np.ndarray:
        """The same for q̇ + a q: how much a unit u takes off z = ė + a e at each harmonic."""
        return self.velocity_response() + a * self.frequency_response()

    def lifted(self) -> np.ndarray:
        """G (2m, 2m): the period's q (samples × joints, flattened) for its u, block-circulant."""
        m = self.samples
        lag = (np.arange(m)[:, None] - np.arange(m)[None, :]) % m         # j − i, circularly
        return self.impulse[lag].transpose(0, 2, 1, 3).reshape(2 * m, 2 * m)


def loop_model(experiment, delay: int, arm=None) -> LoopModel:
    """The experiment's PD loop (Γ, a, the sample period) about its reference, from the nominal
    arm (what a controller knows; `arm`: another, e.g. the plant's own, experiment.robot), with
    `delay` cycles between a command and the drives acting on it."""
    theta = (arm or experiment.nominal).theta()
    dt = experiment.sample_period
    table = experiment.trajectory.sampled(dt)
    m = len(table)
    held = _held(inertia(theta, table[:, 0].mean(axis=0)), np.zeros((2, 2)), np.diag(theta[6:8]), dt)
    response = _folded_response([held] * m, _feedback(experiment.controller), delay, m, starts=1)
    return LoopModel(response[:, :2], response[:, 2:], experiment.trajectory.period, delay)


def lifted_along_reference(experiment, delay: int, arm=None) -> np.ndarray:
    """G (2M, 2M): the period's q (samples × joints, flattened) for its u, with the arm
    linearised about the reference at every sample: D(q_d), and the inverse dynamics'
    derivatives in q and q̇ there (Coulomb friction left out: its sign has none), each sample
    discretised under the zero-order hold, with the loop's PD and the command delay. Column i
    follows a unit u at sample i over FOLDS periods, folded into the period (u repeats with it)."""
    theta = (arm or experiment.nominal).theta()
    smooth = theta.copy()
    smooth[8:10] = 0.0
    dt = experiment.sample_period
    table = experiment.trajectory.sampled(dt)
    m = len(table)
    held = [_held(inertia(smooth, q), *_stiffness_and_damping(smooth, q, qd, qdd), dt) for q, qd, qdd in table]
    response = _folded_response(held, _feedback(experiment.controller), delay, m, starts=m)
    return response[:, :2].reshape(2 * m, 2 * m)


def _folded_response(held: list, feedback: np.ndarray, delay: int, m: int, starts: int) -> np.ndarray:
    """The closed loop's state (m, 4, 2 starts): column (s, b) follows a unit u on joint b at
    sample s of the first period over FOLDS periods, folded into the period (u repeats with it).
    held[j]: (Φ, Γ) at sample j of the period; τ = feedback δx + u, acting `delay` samples on."""
    inputs = 2 * starts
    x = np.zeros((4, inputs))
    commands = np.zeros((delay + 1, 2, inputs))           # a ring of the last delay + 1 commands
    folded = np.zeros((m, 4, inputs))
    for t in range(FOLDS * m):
        j = t % m
        folded[j] += x
        command = feedback @ x
        if t < starts:                                     # column (t, b) gets its unit now
            command[0, 2 * t] += 1.0
            command[1, 2 * t + 1] += 1.0
        commands[t % (delay + 1)] = command
        phi, gamma = held[j]
        if t >= delay:
            x = phi @ x + gamma @ commands[(t - delay) % (delay + 1)]
        else:
            x = phi @ x
    return folded


def _held(d: np.ndarray, stiffness: np.ndarray, damping: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(Φ, Γ) of D δq̈ + C δq̇ + K δq = δτ over dt under the zero-order hold: expm of
    [[A, B], [0, 0]] dt, exact."""
    inverse = np.linalg.inv(d)
    augmented = np.zeros((6, 6))
    augmented[:2, 2:4] = np.eye(2)
    augmented[2:4, :2] = -inverse @ stiffness
    augmented[2:4, 2:4] = -inverse @ damping
    augmented[2:4, 4:] = inverse
    held = expm(augmented * dt)
    return held[:4, :4], held[:4, 4:]


def _feedback(spec) -> np.ndarray:
    """τ_fb = Γ z = −Γ(a δq + δq̇) for a deviation δx = (δq, δq̇) from the reference."""
    return -np.asarray(spec.Gamma, float) @ np.hstack([spec.a * np.eye(2), np.eye(2)])


def _stiffness_and_damping(theta, q, qd, qdd, step: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """∂τ/∂q and ∂τ/∂q̇ of the inverse dynamics at (q, q̇, q̈), by central differences."""
    stiffness, damping = np.zeros((2, 2)), np.zeros((2, 2))
    for c in range(2):
        h = np.zeros(2)
        h[c] = step
        stiffness[:, c] = (inverse_dynamics(theta, q + h, qd, qdd) - inverse_dynamics(theta, q - h, qd, qdd)) / (2 * step)
        damping[:, c] = (inverse_dynamics(theta, q, qd + h, qdd) - inverse_dynamics(theta, q, qd - h, qdd)) / (2 * step)
    return stiffness, damping
