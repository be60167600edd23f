"""The controllers of the paper as pure objects: numbers in, torques out; no I/O, no clock."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model import dynamics
from . import law
from .law import Gains
from .sampled_loop import boundary_layer_floor
from .spec import ControlProblem

MODES = {"pd": law.PD, "learning": law.LEARNING, "adaptive": law.ADAPTIVE}


@dataclass(frozen=True)
class TorqueComponents:
    """τ = τ_fb + τ_ce + τ_o⁺ (eq. 2), before any actuator limit; z for the record."""
    tau_fb: np.ndarray
    tau_ce: np.ndarray
    tau_o: np.ndarray
    total: np.ndarray
    z: np.ndarray


def gains_for(experiment: ControlProblem, input_delay: int = 0) -> Gains:
    """The step's constants; input_delay: cycles the rig holds a command back (CAN drives: 1).
    An auto boundary layer is chosen for that delay. The classic learning laws (control/ilc.py)
    get their PD loop's: their own settings are controller.ilc's."""
    spec = experiment.controller
    epsilon = spec.boundary_layer
    if epsilon is None:
        epsilon = boundary_layer_floor(experiment, input_delay) if spec.kind in ("learning", "adaptive") else 0.0
    lead = 1 + input_delay if spec.learning_lead is None else spec.learning_lead
    period = experiment.trajectory.period
    alpha = spec.alpha(period)
    beta_bar = alpha * spec.beta
    theta_nominal = experiment.nominal.theta()
    lower, upper = (m * theta_nominal for m in spec.theta_range)
    decay_after, decay_floor = learning_decay(spec)
    return Gains(
        mode=MODES.get(spec.kind, law.PD), current_error=spec.current_error, lead=lead, a=spec.a,
        Gamma=np.ascontiguousarray(spec.Gamma), alpha=alpha, lam=spec.lam, period=period,
        beta_bar_L=beta_bar * spec.L, beta_bar=beta_bar, beta_bar_S_inv=beta_bar * np.linalg.inv(spec.S),
        sigma0=spec.sigma0, theta_norm=float(np.linalg.norm(np.maximum(abs(lower), abs(upper)))),
        epsilon=float(epsilon), tau_o_bound=np.array(spec.feedforward_bound, dtype=float),
        d0_bound=spec.d0_bound, theta_lower=lower, theta_upper=upper,
        decay_after=decay_after, decay_floor=decay_floor,
        q_filter=q_filter(experiment.samples_per_trial, experiment.sample_period, spec.learning_filter_hz),
    )


def learning_decay(spec) -> tuple[int, float]:
    """(after, floor) of the falling learning gains as the step runs them: only with α = 1.
    With λ > 0 the forgetting factor already bounds the memories, and a falling gain would
    let them forget what they learned (their fixed point is the gain over 1 − α)."""
    if spec.kind == "pd" or spec.lam > 0 or spec.learning_decay_after <= 0:
        return 0, 1.0
    return spec.learning_decay_after, spec.learning_decay_floor


def q_filter(m: int, sample_period: float, cutoff_hz: float) -> np.ndarray:
    """The (m, m) zero-phase low-pass of one period: harmonics of 1/(m T) above cutoff_hz removed.

    The memory is periodic, so the filter is circular and exact (no phase, no edge effects);
    0 Hz means no filter: an empty matrix the step skips."""
    if cutoff_hz <= 0:
        return np.zeros((0, 0))
    keep = (np.fft.rfftfreq(m, sample_period) <= cutoff_hz).astype(float)
    return np.ascontiguousarray(np.fft.irfft(keep[:, None] * np.fft.rfft(np.eye(m), axis=0), n=m, axis=0))


class LearningMemory:
    """τ_o⁺, d̂0⁺ and θ̂⁺ as functions of time over one period: one row per sample."""

    def __init__(self, experiment: ControlProblem, gains: Gains):
        spec = experiment.controller
        table = experiment.trajectory.sampled(experiment.sample_period)
        theta_nominal = experiment.nominal.theta()
        if spec.initial_feedforward == "nominal":
            # The paper starts from τ_d − d1; the nominal model's inverse dynamics is what we know of it.
            tau_o = np.array([dynamics.inverse_dynamics(theta_nominal, *row) for row in table])
        else:
            tau_o = np.zeros((len(table), 2))
        self.tau_o = np.clip(tau_o, -gains.tau_o_bound, gains.tau_o_bound)
        self.d0_hat = np.full(len(table), spec.d0_initial)
        self.theta_hat = np.tile(theta_nominal, (len(table), 1))
        self.ye_buffer = np.zeros((gains.lead + 1, 2, 10))   # ring of the last Y_e (see kernels)


class Controller:
    """PD, nonadaptive (Proposition 1) or adaptive (Proposition 2) learning controller."""

    def __init__(self, experiment: ControlProblem, input_delay: int = 0):
        self.kind = experiment.controller.kind
        self.gains = gains_for(experiment, input_delay)
        self.memory = LearningMemory(experiment, self.gains)
        self._out = np.zeros((5, 2))          # the torques' rows, then z's (law.Z)
        self._gains = tuple(self.gains)        # what law.controller_step_from_python takes

    def step(self, k: int, q, qd, q_des, qd_des, qdd_des) -> TorqueComponents:
        """Torque for sample k from the measured state (q, q̇) and the desired (q_d, q̇_d, q̈_d)."""
        m = self.memory
        law.controller_step_from_python(self._gains, k, np.asarray(q, float), np.asarray(qd, float),
                                        np.asarray(q_des, float), np.asarray(qd_des, float),
                                        np.asarray(qdd_des, float), m.tau_o, m.d0_hat, m.theta_hat,
                                        m.ye_buffer, self._out)
        out = self._out.copy()
        return TorqueComponents(out[law.TAU_FB], out[law.TAU_CE], out[law.TAU_O], out[law.TAU_TOTAL], out[law.Z])

    def learning_state(self, j: int) -> tuple[float, np.ndarray, np.ndarray]:
        """Slot j's d̂0⁺, θ̂⁺ and τ_o⁺, as views: the log copies them into its row at once."""
        m = self.memory
        return m.d0_hat[j], m.theta_hat[j], m.tau_o[j]
