"""The direct simulation as a Device: the plant stepped once per exchange, no bus, no delay."""
from __future__ import annotations

import numpy as np

from ..experiment import Plant
from ..model.plant import advance, disturbance_table, random_disturbance
from .base import Device, JointState


class DirectDevice(Device):
    name = "direct"

    def __init__(self, plant: Plant, samples: int):
        self.plant = plant
        self.theta = plant.robot.theta()
        self.dt = plant.sample_period
        self.m = plant.trajectory.samples_per_period(self.dt)
        dist = plant.disturbance
        self.d1 = disturbance_table(plant.trajectory.period, dist.cos, dist.sin, self.dt, plant.substeps)
        self.d2 = random_disturbance(dist.bound, samples + 1, dist.seed)
        self.k = -1

    def open(self) -> None:
        self.state = self.plant.initial_state()
        self.k = -1

    def arm(self) -> None:
        pass

    def exchange(self, tau: np.ndarray) -> JointState:
        """Hold tau over the last period (the command computed from the previous state)."""
        if self.k >= 0:
            q, qd = advance(self.theta, self.state[:2], self.state[2:], np.asarray(tau, float) - self.d2[self.k],
                            self.d1[self.k % self.m], self.dt, self.plant.substeps)
            self.state = np.concatenate([q, qd])
        self.k += 1
        return JointState(self.state[:2].copy(), self.state[2:].copy(), np.asarray(tau, float), self.k * self.dt)

    def disarm(self) -> None:
        pass

    def close(self) -> None:
        pass
