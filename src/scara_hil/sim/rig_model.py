"""What simulate puts between the controller and the plant, so that it predicts a rig.

`direct`: nothing (the torque computed from sample k is held over [k, k+1)). `can`: what the
CiA 402 drives add, as firmware_sim does it: the cyclic-synchronous command delay, the torque
in 0.1 % steps of each drive's rated torque (0x6076), position and velocity in encoder
increments (0x608F), both through the joint's gear (0x6091).
"""
from __future__ import annotations

import math

import numpy as np

from ..config import RIG_DELAY, Experiment
from .engine import RigModel


def rig_model(experiment: Experiment, kind: str | None = None) -> RigModel:
    """The rig `kind` (default: the configuration's simulation.rig_model) as the engine models it."""
    kind = kind or experiment.rig_model
    if kind == "direct":
        return RigModel(0, np.zeros(2), np.zeros(2), np.zeros(2))
    if kind not in RIG_DELAY:
        raise ValueError(f"rig model must be one of {', '.join(RIG_DELAY)}, got {kind!r}")
    drives = experiment.bus.emulator
    gear = np.asarray(drives.gear_ratio, float)
    increment = 2 * math.pi / (np.asarray(drives.encoder_counts, float) * gear)       # at the joint
    return RigModel(RIG_DELAY[kind], np.asarray(drives.rated_torque, float) * gear / 1000.0, increment,
                    increment.copy())
