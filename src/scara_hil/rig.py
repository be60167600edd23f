"""Build the Device a configuration names: the CAN drives (with the emulator on a virtual bus)
or the direct simulation."""
from __future__ import annotations

import contextlib
import os
import uuid
from dataclasses import replace

import can

from .device.can_device import CanDevice
from .device.direct import DirectDevice
from .config import Experiment
from .log.frame_tap import ECHOING_INTERFACES


@contextlib.contextmanager
def open_rig(experiment: Experiment, rig: str, trials: int, *, echo_own_frames: bool = False):
    """Yield (device, emulator or None). `virtual` starts firmware_sim in-process on a private
    channel; any other interface talks to whatever drives are on it. echo_own_frames: the host
    bus also delivers the host's own frames (for the frame log), where the interface can."""
    if rig == "direct":
        yield DirectDevice(experiment), None
        return
    spec = experiment.bus
    if spec.interface == "virtual":
        from firmware_sim import ArmEmulator

        channel = f"{spec.channel}-{os.getpid()}-{uuid.uuid4().hex[:8]}"
        plant = replace(experiment, bus=replace(spec, channel=channel))
        emulator_bus = can.Bus(interface="virtual", channel=channel)
        host_bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=echo_own_frames)
        emulator = ArmEmulator(plant, emulator_bus, faults=spec.emulator.faults).start()
        try:
            yield CanDevice(plant, host_bus, echoes_own_frames=echo_own_frames), emulator
        finally:
            emulator.stop()
            emulator_bus.shutdown()
            host_bus.shutdown()
    else:
        kwargs = {} if spec.interface in ("socketcan", "udp_multicast") else {"bitrate": spec.bitrate}
        echo = echo_own_frames and spec.interface in ECHOING_INTERFACES
        if echo:
            kwargs["receive_own_messages"] = True
        bus = can.Bus(interface=spec.interface, channel=spec.channel, **kwargs, **spec.options)
        try:
            yield CanDevice(experiment, bus, echoes_own_frames=echo), None
        finally:
            bus.shutdown()
