"""The recovery path: fault reset → re-enable → hold the position the arm is at, without a
torque jump: the command starts at the torque the drives report and blends into the PD
baseline aimed at where the arm stands over `ramp` cycles."""
from __future__ import annotations

import numpy as np

from ..control import Controller
from ..config import Experiment
from ..device import Device
from ..safety.limits import TorqueGuard


def recover_and_hold(experiment: Experiment, device: Device, cycles: int, ramp: int = 40) -> dict:
    """Recover the device and hold for `cycles`; returns the torques commanded and the drift."""
    state = device.recover()                         # enabled drives keep the torque they had
    start_torque = state.tau.copy()                  # what every drive reports now: no step from it
    hold = Controller(experiment.with_controller("pd"), input_delay=device.input_delay)
    guard = TorqueGuard(experiment.torque_limit)
    state = device.exchange(start_torque)
    target = state.q.copy()
    tau = start_torque
    torques, positions = [tau.copy()], [state.q.copy()]
    for k in range(cycles):
        state = device.exchange(tau)
        blend = min(1.0, (k + 1) / ramp)
        pd = hold.step(k, state.q, state.qd, target, np.zeros(2), np.zeros(2)).total
        tau, _ = guard((1 - blend) * start_torque + blend * pd)
        torques.append(tau.copy())
        positions.append(state.q.copy())
    torques, positions = np.array(torques), np.array(positions)
    return {"target": target, "start_torque": start_torque, "first_torque": torques[0], "max_step": np.abs(np.diff(torques, axis=0)).max(axis=0),
            "max_drift": np.abs(positions - target).max(axis=0)}
