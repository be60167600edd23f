"""Approach and park: a smooth, bounded move in joint space under PD with the nominal model's
feedforward, from where the arm is to where the trials start (or to a park pose).

The move is a quintic per joint from the measured state (q, q̇, q̈ = 0) to the goal's (q, q̇, q̈):
into the trajectory's start it ends at the trajectory's own velocity and acceleration, so the
hand-over to trial 1 needs no torque step. Its duration is the shortest (from min_duration, in
steps of 50 ms) whose velocity, acceleration and predicted torque stay within the limits; for
the approach, a whole number of trajectory periods (approach.whole_periods), so that whatever
repeats with the period on the arm's own clock (the disturbance d1) meets trial 1 in the phase
it has in `simulate`: 1.45 s instead of 2 s left the emulated d1 0.45 periods out of phase and
joint 2's PD error at 0.0137 rad instead of 0.0090 (configs/rig-geared.yaml).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config import Experiment
from ..control.controller import TorqueComponents
from ..control.sampled_loop import gain_limit, max_inverse_inertia
from ..model import ScaraModel
from ..safety.faults import Fault

DURATION_STEP = 0.05          # s
MAX_DURATION = 60.0           # s: a move that needs longer is refused
GAIN_SHARE = 0.5              # of the delayed loop's stability limit, for the automatic damping


class ApproachError(ValueError):
    """No move within the limits reaches the goal; nothing was enabled for it."""


@dataclass(frozen=True)
class Move:
    name: str                  # approach | park
    start: np.ndarray          # (2, 2): measured q, q̇ at the start
    goal: np.ndarray           # (3, 2): q, q̇, q̈ the move ends at (reached one cycle after the last)
    table: np.ndarray          # (n, 3, 2): desired q, q̇, q̈ per cycle
    feedforward: np.ndarray    # (n, 2): the nominal model's torque along the table
    period: float

    @property
    def cycles(self) -> int:
        return len(self.table)

    @property
    def duration(self) -> float:
        return self.cycles * self.period

    def describe(self) -> str:
        return (f"{self.name} from {np.round(self.start[0], 3).tolist()} rad to {np.round(self.goal[0], 3).tolist()} "
                f"rad in {self.duration:.2f} s (peak {np.round(np.abs(self.table[:, 1]).max(axis=0), 2).tolist()} "
                f"rad/s, predicted torque ≤ {np.round(np.abs(self.feedforward).max(axis=0), 1).tolist()} N·m)")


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
    try:
        return plan_move(experiment, "approach", np.array([state.q, state.qd, np.zeros(2)]), goal)
    except ApproachError as exc:
        raise Fault("approach", str(exc)) from None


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


def plan_move(experiment: Experiment, name: str, start: np.ndarray, goal: np.ndarray) -> Move:
    """The shortest quintic from `start` to `goal` (each (3, 2): q, q̇, q̈) within the velocity,
    acceleration and torque limits."""
    spec, period = experiment.approach, experiment.sample_period
    table = experiment.trajectory.sampled(period)
    v_max = spec.max_velocity if spec.max_velocity is not None else np.abs(table[:, 1]).max(axis=0)
    a_max = spec.max_acceleration if spec.max_acceleration is not None else 0.5 * np.abs(table[:, 2]).max(axis=0)
    v_max = np.maximum(v_max, np.abs(goal[1]))          # the goal's own velocity is always allowed
    torque_max = spec.torque_share * experiment.torque_limit
    model = ScaraModel(experiment.nominal.theta())
    q = start[0]
    step = experiment.trajectory.period if name == "approach" and spec.whole_periods else DURATION_STEP
    first = math.ceil(spec.min_duration / step - 1e-9) * step
    for duration in np.arange(first, MAX_DURATION + 1e-9, step):
        cycles = int(round(duration / period))
        path = quintic(start, goal, cycles * period, np.arange(cycles) * period)
        if np.any(np.abs(path[:, 1]) > v_max * (1 + 1e-9)) or np.any(np.abs(path[:, 2]) > a_max * (1 + 1e-9)):
            continue
        feedforward = np.array([model.inverse_dynamics(*row) for row in path])
        if np.all(np.abs(feedforward) <= torque_max):
            return Move(name, np.asarray(start[:2], float), np.asarray(goal, float), path, feedforward, period)
    raise ApproachError(f"{name}: no move from {np.round(q, 3).tolist()} rad to {np.round(goal[0], 3).tolist()} rad "
                        f"within {MAX_DURATION:g} s keeps |q̇| ≤ {np.round(v_max, 2).tolist()} rad/s, |q̈| ≤ "
                        f"{np.round(a_max, 2).tolist()} rad/s² and |τ| ≤ {np.round(torque_max, 1).tolist()} N·m; "
                        f"raise approach.max_velocity / max_acceleration / torque_share")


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
