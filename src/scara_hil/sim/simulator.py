"""Run an experiment in simulation: one plant (with logs and progress) or a batch of plants."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from ..control.controller import LearningMemory, gains_for
from ..config import Experiment
from . import engine
from ..trial.columns import N_METRICS, trial_rows
from ..model.simulated_plant import disturbance_table, random_disturbance
from .rig_model import rig_model
from ..trial.spectrum import first_hf_bin


@dataclass
class SimulationLog:
    """Per-sample record: t, q_d (n, 3, 2), state [q, q̇] (n, 4), z (n, 2),
    torques (n, 5, 2) rows τ_fb, τ_ce, τ_o, commanded total, applied; saturated (n,)."""
    t: np.ndarray
    desired: np.ndarray
    state: np.ndarray
    z: np.ndarray
    torques: np.ndarray
    saturated: np.ndarray

    @property
    def error(self) -> np.ndarray:
        return self.desired[:, 0] - self.state[:, :2]


@dataclass
class SimulationResult:
    metrics: np.ndarray        # (trials, N_METRICS), columns as in engine
    log: SimulationLog | None
    memory: LearningMemory     # the learned τ_o⁺, d̂0⁺, θ̂⁺ after the last trial
    rig_model: str             # what stood between controller and plant: can | direct
    boundary_layer: float      # the ε the controller ran with (auto: chosen for the rig's delay)

    @property
    def rows(self) -> list[dict]:
        """The per-trial figures named as in summary.json's "trials" (what the plots take)."""
        return trial_rows(self.metrics)

    @property
    def trials(self):
        """The per-trial figures as a pandas DataFrame with named columns (`rms_error_rad_j2`, …)."""
        from ..analysis.tables import trials_table
        return trials_table(self.rows)


class _Setup:
    """Arrays the compiled kernels need, built once from the experiment."""

    def __init__(self, experiment: Experiment, trials: int, rig: str | engine.RigModel | None):
        self.experiment = experiment
        if isinstance(rig, engine.RigModel):       # a study's own rig (e.g. delay without quantization)
            self.rig_name, self.rig = "custom", rig
        else:
            self.rig_name = rig or experiment.rig_model
            self.rig = rig_model(experiment, self.rig_name)
        self.gains = gains_for(experiment, self.rig.delay)
        self.table = experiment.trajectory.sampled(experiment.sample_period)
        self.m = len(self.table)
        self.n = trials * self.m
        dist = experiment.disturbance
        self.d1_table = disturbance_table(experiment.trajectory.period, dist.cos, dist.sin,
                                          experiment.sample_period, experiment.substeps)
        self.d2 = random_disturbance(dist.bound, self.n, dist.seed)
        self.state0 = experiment.initial_state()
        self.hf_bin = first_hf_bin(experiment.hf_cutoff_hz, self.m, experiment.sample_period)

    def kernel_args(self, theta):
        e = self.experiment
        return (self.gains, self.rig, theta, e.torque_limit, self.table, self.d1_table, self.d2,
                e.sample_period, e.substeps, self.hf_bin)

    def pending(self):
        """The commands on their way to the plant: none yet."""
        return np.zeros((self.rig.delay + 1, 2))


def simulate(experiment: Experiment, trials: int | None = None, *, record: bool = True,
             progress: bool = False, rig: str | engine.RigModel | None = None) -> SimulationResult:
    """Consecutive trials of one continuous repetitive motion (the robot is never reset).

    rig: can | direct, the rig modelled between controller and plant (default: the
    configuration's simulation.rig_model; see rig_model.py), or an engine.RigModel of one's own."""
    trials = experiment.trials if trials is None else trials
    s = _Setup(experiment, trials, rig)
    pending = s.pending()
    memory = LearningMemory(experiment, s.gains)
    state = s.state0.copy()
    metrics = np.zeros((trials, N_METRICS))
    n_log = s.n if record else 0
    log_state, log_z = np.zeros((n_log, 4)), np.zeros((n_log, 2))
    log_tau, log_sat = np.zeros((n_log, 5, 2)), np.zeros(n_log, dtype=np.bool_)
    args = s.kernel_args(experiment.robot.theta())
    for trial in tqdm(range(trials), desc=f"simulate {experiment.controller.kind}", unit="trial",
                      disable=not progress, leave=False):
        engine.run_samples(*args, trial * s.m, (trial + 1) * s.m, state, pending, memory.tau_o, memory.d0_hat,
                           memory.theta_hat, memory.ye_buffer, metrics, record, log_state, log_z, log_tau, log_sat)
    log = None
    if record:
        k = np.arange(s.n)
        log = SimulationLog(k * experiment.sample_period, s.table[k % s.m], log_state, log_z,
                            log_tau, log_sat)
    return SimulationResult(metrics, log, memory, s.rig_name, s.gains.epsilon)


def simulate_batch(experiment: Experiment, thetas: np.ndarray, trials: int | None = None, *,
                   rig: str | engine.RigModel | None = None) -> np.ndarray:
    """Per-trial metrics (B, trials, N_METRICS) for B true plants (rows of thetas) at once."""
    trials = experiment.trials if trials is None else trials
    thetas = np.ascontiguousarray(thetas, dtype=float)
    if thetas.ndim != 2 or thetas.shape[1] != 10:
        raise ValueError(f"thetas must have shape (B, 10), got {thetas.shape}")
    s = _Setup(experiment, trials, rig)
    b = len(thetas)
    memory = LearningMemory(experiment, s.gains)
    tau_o = np.repeat(memory.tau_o[None], b, axis=0)
    d0_hat = np.repeat(memory.d0_hat[None], b, axis=0)
    theta_hat = np.repeat(memory.theta_hat[None], b, axis=0)
    ye_buffer = np.repeat(memory.ye_buffer[None], b, axis=0)
    states = np.repeat(s.state0[None], b, axis=0)
    pending = np.repeat(s.pending()[None], b, axis=0)
    metrics = np.zeros((b, trials, N_METRICS))
    engine.run_batch(*s.kernel_args(thetas), s.n, states, pending, tau_o, d0_hat, theta_hat, ye_buffer, metrics)
    return metrics
