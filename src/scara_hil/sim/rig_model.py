"""What simulate puts between the controller and the plant, so that it predicts a rig.

`direct`: nothing (the torque computed from sample k is held over [k, k+1)). `can`: what the
CiA 402 drives add, as firmware_sim does it: the cyclic-synchronous command delay, the torque
in 0.1 % steps of each drive's rated torque (0x6076), position and velocity in encoder
increments (0x608F), both through the joint's gear (0x6091).
"""
from __future__ import annotations

import numpy as np

from ..config import RIG_DELAY, Experiment
from ..drive.description import Scaling
from .engine import RigModel


def rig_model(experiment: Experiment, kind: str | None = None) -> RigModel:
    """The rig `kind` (default: the configuration's simulation.rig_model) as the engine models it."""
    kind = kind or experiment.rig_model
    if kind == "direct":
        return RigModel(0, np.zeros(2), np.zeros(2), np.zeros(2))
    if kind not in RIG_DELAY:
        raise ValueError(f"rig model must be one of {', '.join(RIG_DELAY)}, got {kind!r}")
    drives = experiment.bus.emulator
    return drives_model([Scaling(rated, counts, gear) for rated, counts, gear in
                         zip(drives.rated_torque, drives.encoder_counts, drives.gear_ratio)], kind)


def drives_model(scalings: list[Scaling], kind: str = "can") -> RigModel:
    """The rig as its drives' units make it: each joint's Scaling as the host read it from the
    drives (0x6076, 0x608F, 0x6091), so a real rig's run is compared with its own drives, not
    with the emulator values its configuration inherited."""
    resolution = np.array([s.joint_resolution() for s in scalings], float)   # (rad per increment, N·m per ‰)
    increment = resolution[:, 0].copy()
    return RigModel(RIG_DELAY[kind], resolution[:, 1].copy(), increment, increment.copy())
