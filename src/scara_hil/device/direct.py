"""The direct simulation as a Device: the plant stepped once per exchange, no bus, no delay."""
from __future__ import annotations

import numpy as np

from ..config import Plant
from ..model.plant import HeldTorquePlant
from .base import Device, JointState


class DirectDevice(Device):
    name = "direct"

    def __init__(self, plant: Plant):
        self.plant = plant

    def open(self) -> None:
        self.physics = HeldTorquePlant(self.plant)
        self.started = False

    def arm(self) -> None:
        pass

    def exchange(self, tau: np.ndarray) -> JointState:
        """Hold tau over the last period (the command computed from the previous state)."""
        if self.started:
            self.physics.step(tau)
        self.started = True
        state = self.physics.state
        return JointState(state[:2].copy(), state[2:].copy(), np.asarray(tau, float),
                          self.physics.k * self.physics.dt)

    def disarm(self) -> None:
        pass

    def close(self) -> None:
        pass
