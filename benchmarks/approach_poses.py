"""The approach into trial 1 from several rest poses on the geared rig (configs/rig-geared.yaml).

    python benchmarks/approach_poses.py [--pose Q1,Q2 ...]

For each start pose: one trial over the in-process virtual bus (emulated GX-40 drives), and
the approach's duration, peak torque, largest velocity, arrival error and the torque step at
the hand-over to trial 1 (as a share of each joint's limit). "trajectory": the arm already on
the trajectory's start, which needs no approach.
"""
import argparse
import uuid
from dataclasses import replace
from pathlib import Path

import can
import numpy as np

from firmware_sim import ArmEmulator
from scara_hil.config import load_experiment
from scara_hil.device.can_device import CanDevice
from scara_hil.loop.cycles import run_trials

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "rig-geared.yaml"


def approach_from(experiment, pose, trials=1):
    channel = f"approach-{uuid.uuid4().hex[:8]}"
    emulator = replace(experiment.bus.emulator, start_pose=None if pose is None else np.array(pose, float))
    exp = experiment.with_plant(bus=replace(experiment.bus, channel=channel, emulator=emulator))
    buses = [can.Bus(interface="virtual", channel=channel) for _ in range(2)]
    emu = ArmEmulator(exp, buses[0]).start()
    try:
        result = run_trials(exp, CanDevice(exp.rig, buses[1]), trials)
    finally:
        emu.stop()
        for bus in buses:
            bus.shutdown()
    return result


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pose", action="append", help="Q1,Q2 in rad, or 'trajectory' (repeatable)")
    args = parser.parse_args()
    poses = args.pose or ["0.3,-0.4", "-1.0,1.2", "0,0", "trajectory"]
    experiment = load_experiment(CONFIG)
    limit = experiment.torque_limit
    print(f"{'from (rad)':>14s} {'duration':>8s} {'peak torque (N·m)':>18s} {'peak |q̇| (rad/s)':>17s} "
          f"{'arrival error (rad)':>20s} {'hand-over step (% of limit)':>27s} fault")
    for text in poses:
        pose = None if text == "trajectory" else [float(x) for x in text.split(",")]
        result = approach_from(experiment, pose)
        a = result.approach
        if a is None:
            print(f"{text:>14s} {'none':>8s} {'':>18s} {'':>17s} {'':>20s} {'':>27s} {result.stopped_by or ''}")
            continue
        step = 100 * np.array(a["handover_step_nm"]) / limit
        print(f"{text:>14s} {a['duration_s']:7.2f}s {np.round(a['peak_torque_nm'], 1)!s:>18s} "
              f"{np.round(a['peak_velocity_rad_s'], 2)!s:>17s} {', '.join(f'{x:.1e}' for x in a['final_error_rad']):>20s} "
              f"{np.round(step, 2)!s:>27s} {result.stopped_by or ''}")


if __name__ == "__main__":
    main()
