"""The direct simulation as a Device: the plant stepped once per exchange, no bus, no delay."""
from __future__ import annotations

import numpy as np

from ..config import Plant
from ..model.simulated_plant import HeldTorquePlant
from .base import Device, JointState


class DirectDevice(Device):
    """The plant in-process, no bus: what `simulate` computes, through the loop's own code."""
    name = "direct"

    def __init__(self, plant: Plant):
        self.plant = plant

    def open(self) -> None:
        """A fresh plant at the configuration's initial state."""
        self.physics = HeldTorquePlant(self.plant)
        self.started = False

    def arm(self) -> None:
        """Nothing to enable: the simulated actuators take torque at once."""

    def exchange(self, tau: np.ndarray) -> JointState:
        """Hold tau over the last period (the command computed from the previous state)."""
        if self.started:
            self.physics.step(tau)
        self.started = True
        state = self.physics.state
        return JointState(state[:2].copy(), state[2:].copy(), np.asarray(tau, float),
                          self.physics.k * self.physics.dt)

    def read_state(self) -> JointState:
        state = self.physics.state
        return JointState(state[:2].copy(), state[2:].copy(), np.zeros(2), self.physics.k * self.physics.dt)

    def disarm(self) -> None:
        """Nothing to disable: the next exchange's torque is the caller's."""

    def close(self) -> None:
        """Nothing held."""
