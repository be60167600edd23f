"""Approach and park on the geared rig: the arm is brought from where it rests to the
trajectory's start smoothly and within its limits, hands over to trial 1 without a torque
step, and every failure on the way takes the run's safe path."""
from dataclasses import replace

import numpy as np
import pytest
from scipy.interpolate import BPoly

from scara_hil.config import FaultSpec, load_experiment
from scara_hil.drive.cia402 import State
from scara_hil.control.controller import gains_for
from scara_hil.log import RunLog, run_metadata
from scara_hil.log.reader import read_trial
from scara_hil.device import JointState
from scara_hil.loop.moves import plan_approach, quintic, trajectory_start
from scara_hil.loop.cycles import run_trials
from tests.conftest import ROOT

GEARED = load_experiment(ROOT / "configs" / "rig-geared.yaml")


def geared(start_pose=None, trials=1, **approach):
    emulator = replace(GEARED.bus.emulator, start_pose=None if start_pose is None else np.array(start_pose, float))
    return replace(GEARED.with_plant(bus=replace(GEARED.bus, emulator=emulator)), trials=trials,
                   approach=replace(GEARED.approach, **approach))


def test_the_quintic_meets_its_six_boundary_conditions_as_scipy_does():
    start, goal = np.array([[0.3, -1.0], [0.0, 0.5], [0.0, 0.0]]), np.array([[0.0, 1.2], [3.29, -3.29], [1.0, 0.0]])
    t = np.linspace(0.0, 1.7, 200)
    path = quintic(start, goal, 1.7, t)
    for j in range(2):
        reference = BPoly.from_derivatives([0.0, 1.7], [start[:, j], goal[:, j]])
        for d in range(3):
            assert np.allclose(path[:, d, j], reference.derivative(d)(t), atol=1e-9)


@pytest.mark.parametrize("pose", [[0.3, -0.4], [-1.0, 1.2], [2.0, -2.4]])
def test_the_approach_stays_between_the_start_pose_and_the_trajectorys_range(pose):
    """No swing: every planned position lies between where the arm rests and the range the
    trajectory covers, and one cycle after the last the plan is at trial 1's start."""
    exp = geared(pose)
    move = plan_approach(exp, JointState(np.array(pose), np.zeros(2), np.zeros(2), 0.0))
    table = exp.trajectory.sampled(exp.sample_period)
    low = np.minimum(pose, table[:, 0].min(axis=0)) - 1e-9
    high = np.maximum(pose, table[:, 0].max(axis=0)) + 1e-9
    assert np.all(move.table[:, 0] >= low) and np.all(move.table[:, 0] <= high)
    next_sample = move.table[-1, 0] + move.table[-1, 1] * exp.sample_period + 0.5 * move.table[-1, 2] * exp.sample_period**2
    assert np.allclose(next_sample, table[0, 0], atol=1e-4)
    assert np.allclose(move.table[-1, 1], table[-1, 1], atol=0.05)        # moving as the trajectory does
    assert move.duration % exp.trajectory.period == pytest.approx(0.0, abs=1e-9)   # whole periods


@pytest.mark.parametrize("pose", [[0.3, -0.4], [-1.0, 1.2]])
def test_the_approach_reaches_trial_1s_start_within_limits_and_hands_over_without_a_step(rig, pose):
    exp = geared(pose)
    r = rig(exp)
    result = run_trials(r.experiment, r.device, 1, pace=False)
    assert result.fault is None, result.fault
    a = result.approach
    assert np.allclose(a["from_rad"], pose, atol=1e-4) and a["duration_s"] >= exp.approach.min_duration
    assert np.all(np.abs(a["final_error_rad"]) <= exp.approach.tolerance)
    assert np.all(np.array(a["peak_torque_nm"]) <= exp.torque_limit)
    peak_speed = np.abs(exp.trajectory.sampled(exp.sample_period)[:, 1]).max(axis=0)
    assert np.all(np.array(a["peak_velocity_rad_s"]) <= 1.15 * peak_speed)      # the limit: 1.1 × the trajectory's
    assert np.all(np.array(a["handover_step_nm"]) <= 0.1 * exp.torque_limit)
    assert len(result.trials) == 1
    # what doctor tells beforehand: the configured arm's torque (the nominal model's was 32 % short)
    peak, expected = np.array(a["peak_torque_nm"]), np.array(a["expected_torque_nm"])
    assert np.all(np.abs(peak - expected) <= 0.15 * peak)


def test_an_arm_already_at_the_start_gets_no_approach(rig):
    exp = geared(None)          # the emulated arm starts on the trajectory
    r = rig(exp)
    result = run_trials(r.experiment, r.device, 1, pace=False)
    assert result.fault is None and result.approach is None


CONVERGED = 15        # trials after which the learning ends on the trajectory, within the approach's tolerances


def test_the_approach_and_the_park_are_logged_in_their_own_files(rig, tmp_path):
    """After learned trials the park starts where the arm is: no torque step at the handover
    and nowhere near the torque limit (with the arm off the trajectory it asked for twice it)."""
    exp = geared([0.3, -0.4], park=np.array([0.2, 0.4]))
    r = rig(exp)
    metadata = run_metadata(r.experiment, "approach-test", "can", gains_for(r.experiment, 1))
    with RunLog(tmp_path, exp.samples_per_trial, metadata, planned_trials=CONVERGED) as log:
        result = run_trials(r.experiment, r.device, CONVERGED, pace=False, log=log, park=True)
    assert result.fault is None
    assert np.all(np.abs(result.park["final_error_rad"]) <= exp.approach.tolerance)
    assert np.allclose(r.emulator.physics.state[:2], [0.2, 0.4], atol=exp.approach.tolerance)
    approach, trial, last, park = (read_trial(tmp_path / name) for name in
                                   ("approach.mcap", "trial_0001.mcap", f"trial_{CONVERGED:04d}.mcap", "park.mcap"))
    m = exp.samples_per_trial
    assert len(approach.messages["/joint_state"]) == round(result.approach["duration_s"] / exp.sample_period)
    assert [msg["cycle"] for msg in trial.messages["/joint_state"]] == list(range(m))
    assert park.messages["/joint_state"][0]["cycle"] == CONVERGED * m and park.metadata["segment"] == "park"
    kinds = [e["kind"] for e in approach.messages["/events"]]
    assert "approach" in kinds
    handed_over = last.values("/torque", "command").reshape(-1, 2)[-1]
    parking = park.values("/torque", "command").reshape(-1, 2)
    assert np.all(np.abs(parking[0] - handed_over) <= 0.1 * exp.torque_limit)
    assert np.all(np.abs(parking).max(axis=0) < 0.25 * exp.torque_limit)


def test_no_park_after_a_trial_that_ended_off_the_trajectory(rig, tmp_path):
    """One unlearned trial ends 0.05 rad off the trajectory, and the park is planned from the
    trajectory: its PD would meet that error at full stiffness (twice the torque limit asked, the
    limit sent for five cycles). No park, then: the run ends as one without a park does, and the
    result and the log say why."""
    exp = geared([0.3, -0.4], park=np.array([0.2, 0.4]))
    r = rig(exp)
    metadata = run_metadata(r.experiment, "approach-test", "can", gains_for(r.experiment, 1))
    with RunLog(tmp_path, exp.samples_per_trial, metadata, planned_trials=1) as log:
        result = run_trials(r.experiment, r.device, 1, pace=False, log=log, park=True)
    assert result.fault is None and "off the trajectory" in result.park["skipped"]
    assert not (tmp_path / "park.mcap").exists()
    events = [e for e in read_trial(tmp_path / "trial_0001.mcap").messages["/events"] if e["kind"] == "park"]
    assert events and events[0]["message"].startswith("no park:")
    assert all(d.applied_torque == 0 for d in r.emulator.drives)          # disarmed, as at any run's end


def test_a_move_the_limits_forbid_is_refused_before_anything_is_enabled(rig):
    exp = geared([0.3, -0.4], max_acceleration=np.array([1e-3, 1e-3]))
    r = rig(exp)
    result = run_trials(r.experiment, r.device, 1, pace=False)
    assert result.fault.kind == "approach" and "raise approach.max_velocity" in result.fault.reason
    assert result.cycles == 0 and all(d.counters["rpdo"] == 0 for d in r.emulator.drives)
    assert [d.state for d in r.emulator.drives] == [State.SWITCH_ON_DISABLED] * 2


def test_a_drive_fault_during_the_approach_takes_the_safe_path(rig):
    exp = geared([0.3, -0.4])
    r = rig(exp, faults=[FaultSpec("drive_fault", at=100, node=6, code=0x2310)])
    result = run_trials(r.experiment, r.device, 1, pace=False)
    assert result.fault.kind == "drive" and "0x2310" in result.fault.reason
    assert result.approach is None and result.trials == []          # stopped inside the approach
    assert all(d.applied_torque == 0 for d in r.emulator.drives)
    assert all(d.state is not State.OPERATION_ENABLED for d in r.emulator.drives)


def test_a_joint_that_does_not_arrive_stops_the_run_before_trial_1(rig):
    exp = geared([0.3, -0.4])
    r = rig(exp, faults=[FaultSpec("stuck_joint", at=30, joint=2)])
    result = run_trials(r.experiment, r.device, 1, pace=False)
    assert result.fault.kind in ("approach", "limit") and result.trials == []
    start = trajectory_start(exp)
    assert not np.allclose(r.emulator.physics.state[:2], start[0], atol=exp.approach.tolerance)
