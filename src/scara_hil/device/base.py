"""One interface for every rig, after python-can's BusABC: a few verbs, the rest is the rig's.

    open()            connect and configure (nothing moves)
    read_state()      where the arm is, before anything is enabled
    arm()             enable: torque may flow from the next exchange on
    exchange(tau)     one cycle: send the commands, return the joint state of this cycle
    disarm()          zero torque, stop, disable
    close()           release the bus or the plant

`input_delay` is how many cycles the rig holds a command back before it acts on the plant
beyond the zero-order hold (CiA 402 CST drives apply a target at the next SYNC: 1).
`paced_by_bus`: exchange() itself waits for the rig's clock (a SYNC the bus sends every
period), so the loop must not sleep on a second clock of its own beside it.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from ..errors import DeviceFault


@dataclass
class JointState:
    q: np.ndarray          # rad
    qd: np.ndarray         # rad/s
    tau: np.ndarray        # N·m the actuators report
    timestamp: float       # s, when the state was sampled (rig's clock)
    stale: bool = False    # feedback missing or late: q, qd are the last good values


class Device(ABC):
    """A rig the loop runs trials through; it raises DeviceFault and nothing else."""
    input_delay = 0
    name = "device"
    paced_by_bus = False
    torque_limit: np.ndarray | None = None     # N·m per joint the rig holds, once open (None: the configuration's)

    @abstractmethod
    def open(self) -> None:
        """Connect and configure, nothing enabled (so a refusal here needs no safe stop)."""

    @abstractmethod
    def arm(self) -> None:
        """Enable the actuators: torque may flow from the next exchange on."""

    @abstractmethod
    def exchange(self, tau: np.ndarray) -> JointState:
        """One cycle: command `tau` (N·m per joint) and return the state sampled this cycle."""

    @abstractmethod
    def disarm(self) -> None:
        """Zero torque and disable: the one safe end, best effort, never raising."""

    @abstractmethod
    def close(self) -> None:
        """Release the bus or the plant; safe to call twice and after a refused open()."""

    def check(self) -> None:
        """Watchdogs between cycles (heartbeats, EMCY, bus errors); raise DeviceFault when one trips."""

    def record_frames(self, tap) -> None:
        """Hand `tap` (a can.Listener) every bus frame in both directions; no bus, no frames."""

    def counters(self) -> dict:
        """Running totals (frames sent and received, stale cycles, ...), for per-trial figures."""
        return {}

    def read_state(self) -> JointState:
        """Where the arm is now, without a cycle and with nothing enabled (after open())."""
        raise DeviceFault(f"the {self.name} rig cannot tell where the arm is")

    def recover(self, hold_torque: np.ndarray | None = None) -> JointState:
        """After a drive fault, enable again without a reset while the drives still enabled hold
        `hold_torque` (None: what they report now); returns the state they report then."""
        raise DeviceFault(f"the {self.name} rig has no drives to recover")

    def events(self) -> list[dict]:
        """What the rig reported so far, in order (EMCY, CiA 402 state changes, bus errors), each
        with a "description"; the list only grows, so a caller can log from where it stopped."""
        return []

    def identities(self) -> list[dict]:
        """Per drive, what it said it is (0x1018: vendor_id, product_code, revision, serial)."""
        return []

    def __enter__(self):
        self.open()
        return self

    def __exit__(self, *exc):
        self.close()
