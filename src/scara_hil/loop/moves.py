"""Approach and park: smooth, bounded moves in joint space under PD with the nominal model's
feedforward, from where the arm is to where the trials start (or to a park pose).

The approach has two parts. First a rest-to-rest quintic per joint from the measured state to
the trajectory's centre (its mean over a period): monotone, no overshoot. Then the trajectory
faded in around that centre, r(t) = c + s(τ) (q_d(t) − c) with s the quintic smoothstep (0 → 1,
its first two derivatives 0 at both ends) over whole periods: the arm never leaves the range the
trajectory itself covers, and it reaches trial 1's start with the trajectory's own velocity and
acceleration, so the hand-over needs no torque step. (One quintic straight into the moving start
swung the arm to ±1.2 rad for a trajectory of ±0.52.) Each part is the shortest whose velocity,
acceleration and predicted torque stay within the limits; with approach.whole_periods both last
whole trajectory periods, so that what repeats with the period on the arm's own clock (the
emulated d1) meets trial 1 in the phase `simulate` gives it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..config import Experiment
from ..control.controller import TorqueComponents
from ..control.sampled_loop import gain_limit, max_inverse_inertia
from ..model import ScaraModel
from ..errors import Fault, ScaraHilError

DURATION_STEP = 0.05          # s
MAX_DURATION = 60.0           # s: a move that needs longer is refused
PEAK_MARGIN = 1.1            # default limits: this much above the trajectory's own peak velocity, acceleration
GAIN_SHARE = 0.5              # of the delayed loop's stability limit, for the automatic damping


class ApproachError(ScaraHilError, ValueError):
    """No move within the limits reaches the goal; nothing was enabled for it."""


@dataclass(frozen=True)
class Move:
    name: str                  # approach | park
    start: np.ndarray          # (2, 2): measured q, q̇ at the start
    goal: np.ndarray           # (3, 2): q, q̇, q̈ the move ends at (reached one cycle after the last)
    table: np.ndarray          # (n, 3, 2): desired q, q̇, q̈ per cycle
    feedforward: np.ndarray    # (n, 2): the nominal model's torque along the table
    period: float
    expected: np.ndarray       # (2,): the peak torque it takes on the configured arm (expected_torque)

    @property
    def cycles(self) -> int:
        return len(self.table)

    @property
    def duration(self) -> float:
        return self.cycles * self.period

    def describe(self) -> str:
        return (f"{self.name} from {np.round(self.start[0], 3).tolist()} rad to {np.round(self.goal[0], 3).tolist()} "
                f"rad in {self.duration:.2f} s (peak {np.round(np.abs(self.table[:, 1]).max(axis=0), 2).tolist()} "
                f"rad/s, torque ≈ {np.round(self.expected, 1).tolist()} N·m on the configured arm, "
                f"{np.round(np.abs(self.feedforward).max(axis=0), 1).tolist()} of it the nominal feedforward)")


def quintic(start: np.ndarray, goal: np.ndarray, duration: float, t: np.ndarray) -> np.ndarray:
    """(len(t), 3, 2): q, q̇, q̈ of the quintic from start (3, 2) to goal (3, 2) over `duration`."""
    T = duration
    (p0, v0, a0), (p1, v1, a1) = start, goal
    c3 = (20 * (p1 - p0) - (8 * v1 + 12 * v0) * T - (3 * a0 - a1) * T**2) / (2 * T**3)
    c4 = (-30 * (p1 - p0) + (14 * v1 + 16 * v0) * T + (3 * a0 - 2 * a1) * T**2) / (2 * T**4)
    c5 = (12 * (p1 - p0) - 6 * (v1 + v0) * T - (a0 - a1) * T**2) / (2 * T**5)
    t = t[:, None]
    q = p0 + v0 * t + a0 / 2 * t**2 + c3 * t**3 + c4 * t**4 + c5 * t**5
    qd = v0 + a0 * t + 3 * c3 * t**2 + 4 * c4 * t**3 + 5 * c5 * t**4
    qdd = a0 + 6 * c3 * t + 12 * c4 * t**2 + 20 * c5 * t**3
    return np.stack([q, qd, qdd], axis=1)


def trajectory_start(experiment: Experiment) -> np.ndarray:
    """(3, 2): where trial 1 begins."""
    return experiment.trajectory.sampled(experiment.sample_period)[0]


def on_goal(experiment: Experiment, q: np.ndarray, qd: np.ndarray, goal: np.ndarray) -> bool:
    spec = experiment.approach
    return bool(np.all(np.abs(goal[0] - q) <= spec.tolerance) and np.all(np.abs(goal[1] - qd) <= spec.velocity_tolerance))


def plan_approach(experiment: Experiment, state) -> Move | None:
    """The move into trial 1's start from the measured state; None when the arm is there already
    (within approach.tolerance) or approach.enabled is false. ApproachError as a Fault: refused
    before anything is enabled."""
    goal = trajectory_start(experiment)
    if not experiment.approach.enabled or on_goal(experiment, state.q, state.qd, goal):
        return None
    center = experiment.trajectory.sampled(experiment.sample_period)[:, 0].mean(axis=0)
    rest = np.array([center, np.zeros(2), np.zeros(2)])
    try:
        fade = fade_in(experiment, center)
        if on_goal(experiment, state.q, state.qd, rest):
            return replace(fade, start=np.array([state.q, state.qd]))
        move = plan_move(experiment, "approach", np.array([state.q, state.qd, np.zeros(2)]), rest, _step(experiment))
    except ApproachError as exc:
        raise Fault("approach", str(exc)) from None
    return replace(move, goal=fade.goal, table=np.concatenate([move.table, fade.table]),
                   feedforward=np.concatenate([move.feedforward, fade.feedforward]),
                   expected=np.maximum(move.expected, fade.expected))


def fade_in(experiment: Experiment, center: np.ndarray) -> Move:
    """From rest at `center` into trial 1's start: the trajectory faded in over the shortest whole
    number of periods within the limits (module docstring)."""
    period, limits = experiment.sample_period, _Limits(experiment)
    trajectory, goal = experiment.trajectory, trajectory_start(experiment)
    for periods in range(1, int(MAX_DURATION / trajectory.period) + 1):
        duration = periods * trajectory.period
        cycles = int(round(duration / period))
        t = np.arange(cycles) * period - cycles * period          # ends one cycle before trial 1's t = 0
        q, qd, qdd = trajectory.evaluate(np.mod(t, trajectory.period))
        tau = (t - t[0]) / (cycles * period)
        s = (10 * tau**3 - 15 * tau**4 + 6 * tau**5)[:, None]
        ds = (30 * tau**2 - 60 * tau**3 + 30 * tau**4)[:, None] / duration
        dds = (60 * tau - 180 * tau**2 + 120 * tau**3)[:, None] / duration**2
        path = np.stack([center + s * (q - center), ds * (q - center) + s * qd,
                         dds * (q - center) + 2 * ds * qd + s * qdd], axis=1)
        feedforward = limits.admit(path)
        if feedforward is not None:
            return Move("approach", np.array([center, np.zeros(2)]), goal, path, feedforward, period,
                        limits.expected(path))
    raise ApproachError(f"no fade-in of the trajectory within {MAX_DURATION:g} s keeps {limits}")


def plan_park(experiment: Experiment) -> Move:
    """The move from the end of the last trial (the trajectory's start: it is periodic) to rest
    at approach.park, planned before the run so that nothing is computed between its cycles."""
    park = experiment.approach.park
    if park is None:
        raise Fault("approach", "parking needs approach.park, the pose to park at")
    start = trajectory_start(experiment)
    try:
        return plan_move(experiment, "park", start, np.array([park, np.zeros(2), np.zeros(2)]))
    except ApproachError as exc:
        raise Fault("approach", str(exc)) from None


def plan_move(experiment: Experiment, name: str, start: np.ndarray, goal: np.ndarray,
              step: float = DURATION_STEP) -> Move:
    """The shortest quintic (a multiple of `step`, from min_duration) from `start` to `goal`
    (each (3, 2): q, q̇, q̈) within the velocity, acceleration and torque limits."""
    spec, period, limits = experiment.approach, experiment.sample_period, _Limits(experiment)
    first = math.ceil(spec.min_duration / step - 1e-9) * step
    for duration in np.arange(first, MAX_DURATION + 1e-9, step):
        cycles = int(round(duration / period))
        path = quintic(start, goal, cycles * period, np.arange(cycles) * period)
        feedforward = limits.admit(path)
        if feedforward is not None:
            return Move(name, np.asarray(start[:2], float), np.asarray(goal, float), path, feedforward, period,
                        limits.expected(path))
    raise ApproachError(f"no {name} from {np.round(start[0], 3).tolist()} rad to "
                        f"{np.round(goal[0], 3).tolist()} rad within {MAX_DURATION:g} s keeps {limits}")


def _step(experiment: Experiment) -> float:
    return experiment.trajectory.period if experiment.approach.whole_periods else DURATION_STEP


class _Limits:
    """approach.max_velocity, max_acceleration (default: PEAK_MARGIN × the trajectory's own peaks,
    per joint: the fade-in reaches them, and a little more while it fades) and torque_share of
    the limits, for the nominal model."""

    def __init__(self, experiment: Experiment):
        spec, table = experiment.approach, experiment.trajectory.sampled(experiment.sample_period)
        peak = np.abs(table).max(axis=0)                 # (3, 2): the trajectory's own |q|, |q̇|, |q̈|
        self.v = spec.max_velocity if spec.max_velocity is not None else PEAK_MARGIN * peak[1]
        self.a = spec.max_acceleration if spec.max_acceleration is not None else PEAK_MARGIN * peak[2]
        self.torque = spec.torque_share * experiment.torque_limit
        self.model = ScaraModel(experiment.nominal.theta())
        self.arm = ScaraModel(experiment.robot.theta())

    def admit(self, path: np.ndarray) -> np.ndarray | None:
        """The path's feedforward, or None when it breaks a limit."""
        if np.any(np.abs(path[:, 1]) > self.v * (1 + 1e-9)) or np.any(np.abs(path[:, 2]) > self.a * (1 + 1e-9)):
            return None
        feedforward = np.array([self.model.inverse_dynamics(*row) for row in path])
        return feedforward if np.all(np.abs(feedforward) <= self.torque) else None

    def expected(self, path: np.ndarray) -> np.ndarray:
        """The peak torque the path takes on the configured arm (robot:, its load included, which
        the nominal feedforward leaves to the feedback): what the move's commands come to once
        the PD tracks (doctor said the nominal 39.8 N·m of a move that peaked at 61.6)."""
        return np.abs([self.arm.inverse_dynamics(*row) for row in path]).max(axis=0)

    def __str__(self) -> str:
        return (f"|q̇| ≤ {np.round(self.v, 2).tolist()} rad/s, |q̈| ≤ {np.round(self.a, 2).tolist()} rad/s² and "
                f"|τ| ≤ {np.round(self.torque, 1).tolist()} N·m; raise approach.max_velocity / max_acceleration / "
                f"torque_share")


def move_gains(experiment: Experiment, input_delay: int) -> tuple[np.ndarray, np.ndarray]:
    """(stiffness, damping): the configured ones, else damping at GAIN_SHARE of what the delayed
    sampled loop holds for the lightest nominal inertia (control/sampled_loop.py), and the
    stiffness that makes that inertia critically damped."""
    spec = experiment.approach
    inverse_inertia = max_inverse_inertia(experiment.nominal.theta())
    damping = spec.damping if spec.damping is not None else (
        GAIN_SHARE * gain_limit(input_delay) / (experiment.sample_period * inverse_inertia))
    stiffness = spec.stiffness if spec.stiffness is not None else damping**2 * inverse_inertia / 4
    return np.asarray(stiffness, float), np.asarray(damping, float)


class MoveController:
    """PD along a Move plus its feedforward; the same step signature as the learning controller."""

    def __init__(self, move: Move, stiffness: np.ndarray, damping: np.ndarray, a: float, first_cycle: int):
        self.move, self.kp, self.kd, self.a, self.first = move, stiffness, damping, a, first_cycle
        self.zero = np.zeros(2)

    def step(self, k: int, q, qd, q_des, qd_des, qdd_des) -> TorqueComponents:
        e, ed = q_des - q, qd_des - qd
        fb = self.kp * e + self.kd * ed
        ff = self.move.feedforward[k - self.first]
        return TorqueComponents(fb, ff, self.zero, fb + ff, ed + self.a * e)

    def learning_state(self, j: int):
        return 0.0, np.zeros(10), self.zero
