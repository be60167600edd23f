"""The direct simulation as a Device: the plant stepped once per exchange, no bus; between the
controller and the plant, what the compiled engine puts there for the same rig model
(sim/rig_model.py): the drives' command delay and the wire's quantization, or nothing."""
from __future__ import annotations

import numpy as np

from ..config import Plant
from ..model.simulated_plant import HeldTorquePlant
from .base import Device, JointState


class DirectDevice(Device):
    """The plant in-process, no bus: what `simulate` computes, through the loop's own code.
    rig: a sim.engine.RigModel (delay, torque, position and velocity steps); None: nothing."""
    name = "direct"

    def __init__(self, plant: Plant, rig=None):
        self.plant = plant
        self.input_delay = rig.delay if rig is not None else 0
        # per quantity, the joints' increments where any is nonzero (None: exact), as the engine rounds
        self._steps = {name: (steps if rig is not None and np.any((steps := getattr(rig, name)) > 0) else None)
                       for name in ("torque_step", "position_step", "velocity_step")}

    def open(self) -> None:
        """A fresh plant at the configuration's initial state."""
        self.physics = HeldTorquePlant(self.plant)
        self.started = False
        self.pending = [np.zeros(2)] * self.input_delay      # commands on their way, oldest first

    def arm(self) -> None:
        """Nothing to enable: the simulated actuators take torque at once."""

    def exchange(self, tau: np.ndarray) -> JointState:
        """Hold over the last period the command sent `input_delay` exchanges before this one
        (the command computed from the previous state, with no delay)."""
        if self.started:
            self.pending.append(np.asarray(tau, float))
            applied = self._quantized(self.pending.pop(0), "torque_step")
            self.physics.step(applied)
        self.started = True
        state = self.physics.state
        return JointState(self._quantized(state[:2], "position_step"), self._quantized(state[2:], "velocity_step"),
                          np.asarray(tau, float), self.physics.k * self.physics.dt)

    def _quantized(self, x: np.ndarray, step: str) -> np.ndarray:
        """x in whole increments of the rig's step (per joint; 0: exact)."""
        steps = self._steps[step]
        if steps is None:
            return x.copy()
        return np.where(steps > 0, np.round(x / np.where(steps > 0, steps, 1.0)) * steps, x)

    def read_state(self) -> JointState:
        state = self.physics.state
        return JointState(state[:2].copy(), state[2:].copy(), np.zeros(2), self.physics.k * self.physics.dt)

    def disarm(self) -> None:
        """Nothing to disable: the next exchange's torque is the caller's."""

    def close(self) -> None:
        """Nothing held."""
