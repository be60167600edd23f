"""A cycle without fresh feedback never commands what a fresh one would not (issue 22).

The drives answer in lockstep (rig.drives_in_lockstep) and drop their TPDOs at chosen SYNCs
(fault `drop`), so exactly those cycles are stale, on any machine under any load. A third bus
hears the wire: each RPDO1 the host sends is read back per exchange (the SYNC it precedes),
in N·m, and the plant's joint velocities are recorded at every step it integrates.
"""
import subprocess
import sys
import uuid
from dataclasses import replace

import can
import numpy as np
import pytest

from scara_hil.config import FaultSpec
from scara_hil.device.can_device import CanDevice
from scara_hil.drive import cia402, cob_id
from scara_hil.loop.cycles import run_trials
from scara_hil.rig import drives_in_lockstep, open_rig
from tests.conftest import fifo_granted

TPDOS = [cob_id.pdo("tpdo", n, node) for n in (1, 2) for node in (1, 2)]
OFF_THE_TRAJECTORY = [0.3, -0.4]       # rad: where the arm rests; the trajectory starts at (0, 0)


def run_dropping(paper, syncs, *, start_pose=OFF_THE_TRAJECTORY, approach=True, trials=1):
    """Run with every TPDO of SYNCs [first, last) dropped; returns (result, commands, plant
    peak |q̇|): commands[n - 1] is the torque (N·m per joint) sent before SYNC n."""
    first, last = syncs
    channel = f"stale-{uuid.uuid4().hex[:8]}"
    faults = (FaultSpec.from_dict({"kind": "drop", "ids": TPDOS, "at": first, "until": last}),)
    bus = replace(paper.bus, channel=channel, boot_timeout=0.3,
                  emulator=replace(paper.bus.emulator, start_pose=np.array(start_pose), faults=faults))
    exp = replace(paper.with_plant(bus=bus), trials=trials, approach=replace(paper.approach, enabled=approach))
    wire = can.Bus(interface="virtual", channel=channel)
    peak = np.zeros(2)
    with drives_in_lockstep(exp) as (host_bus, emulator):
        step = emulator.physics.step

        def step_and_record(torque):
            step(torque)
            np.maximum(peak, np.abs(emulator.physics.state[2:]), out=peak)
        emulator.physics.step = step_and_record
        device = CanDevice(exp.rig, host_bus)
        result = run_trials(exp, device, trials, pace=False)
    commands, pending, words = [], {}, []
    while (msg := wire.recv(0)) is not None:
        if msg.arbitration_id in (0x201, 0x202):
            word, torque = int.from_bytes(msg.data[:2], "little"), int.from_bytes(msg.data[2:4], "little", signed=True)
            node = msg.arbitration_id - 0x200
            pending[node] = device.drives[node - 1].scaling.torque_from_wire(torque)
            words.append(word)
        elif msg.arbitration_id == cob_id.SYNC:
            commands.append([pending.get(1, np.nan), pending.get(2, np.nan)])
    wire.shutdown()
    return result, np.array(commands), peak, words


def test_stale_first_approach_cycles_send_zero_torque_not_the_limits(paper):
    """The issue's case: the arm rests at (0.3, −0.4) rad and the first two approach cycles get
    no feedback. Before the fix the predictor started from q = (0, 0) and the approach's
    feedback commanded [400, −200] N·m (the limits) for two cycles; joint 2 reached 7.9 rad/s."""
    calm, calm_commands, calm_peak, _ = run_dropping(paper, (0, 0))
    result, commands, peak, _ = run_dropping(paper, (1, 3))
    assert result.fault is None and result.approach is not None
    np.testing.assert_array_equal(commands[:3], np.zeros((3, 2)))   # the first, then held twice
    assert np.all(np.abs(commands) <= np.abs(calm_commands).max(axis=0) + 0.5)
    assert np.all(peak <= calm_peak + 0.05)
    assert calm.fault is None


def test_stale_first_trial_cycles_without_an_approach_hold_zero(paper):
    """No approach, the arm 0.05 rad off the trajectory's start, three stale first cycles: the
    drives get zero torque until the first fresh feedback, then the controller's command."""
    result, commands, _, _ = run_dropping(paper, (1, 4), start_pose=[0.05, -0.05], approach=False)
    assert result.fault is None and result.trials[0].stale_cycles == 3
    np.testing.assert_array_equal(commands[:4], np.zeros((4, 2)))
    assert np.all(commands[4] != 0)


def test_a_run_of_stale_cycles_mid_trial_repeats_the_last_fresh_command(paper):
    """Three cycles without feedback in trial 1, where the arm is still far off the trajectory
    (the learning has not converged): the wire carries the last fresh command three times more,
    then the fresh cycle's own."""
    k = 200                                # SYNC 200: mid-trial 1 (no approach: cycle k − 1)
    result, commands, _, _ = run_dropping(paper, (k, k + 3), start_pose=[0.0, 0.0], approach=False)
    assert result.fault is None and result.trials[0].stale_cycles == 3
    assert result.trials[0].metrics[2] > 0.01          # max |e1|: off the trajectory, not at rest
    last_fresh = commands[k - 1]           # from SYNC k − 1's feedback, sent before SYNC k
    for n in (k, k + 1, k + 2):            # from the stale SYNCs k, k + 1, k + 2: held
        np.testing.assert_array_equal(commands[n], last_fresh)
    assert np.all(commands[k + 3] != last_fresh)     # from SYNC k + 3's fresh feedback


def test_more_stale_cycles_than_the_policy_allows_stop_the_approach_safely(paper):
    """Feedback lost from the first cycle on: the stale policy (4 consecutive) ends the
    approach; until then the wire carries zero torque, then quick stop, and the arm barely moves
    (only the disturbance acts on it)."""
    result, commands, peak, words = run_dropping(paper, (1, 40))
    assert result.fault is not None and result.fault.kind == "stale"
    assert "4 consecutive" in str(result.fault)
    np.testing.assert_array_equal(commands, np.zeros_like(commands))
    assert words[-2:] == [cia402.QUICK_STOP] * 2                      # then quick stop, both drives
    assert np.all(peak < 0.1)


@pytest.mark.skipif(not fifo_granted(), reason="SCHED_FIFO not granted to this user (CI runs as root)")
def test_a_paced_run_beside_two_cpu_hogs_holds_its_period(paper):
    """The paper's paced run through the emulated drives while two busy processes take both
    CPUs: with the real-time set-up it completes with no stale cycle (the drives answer in
    lockstep) and overruns well inside the policy (40 a trial), the figures of an idle run."""
    exp = replace(paper, trials=3)
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    try:
        with open_rig(exp, "can", exp.trials) as (device, _):
            result = run_trials(exp, device, exp.trials, pace=True)
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()
    assert result.fault is None, result.fault
    assert result.realtime["sched_fifo"]["granted"]
    assert [t.stale_cycles for t in result.trials] == [0, 0, 0]
    assert max(t.overruns for t in result.trials) <= exp.safety.overrun_max // 4
