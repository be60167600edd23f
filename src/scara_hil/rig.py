"""Build the Device a configuration names: the CAN drives (with the emulator on a virtual bus,
or in a child process when bus.emulator.spawn asks for it) or the direct simulation."""
from __future__ import annotations

import contextlib
import os
import socket
import uuid
from collections.abc import Iterator
from dataclasses import replace
from typing import TYPE_CHECKING

import can

from .can.in_process import InProcessBus
from .can.lockstep import LockstepBus
from .device.can_device import CanDevice
from .device.direct import DirectDevice
from .config import Experiment
from .errors import DeviceFault
from .log.frame_tap import ECHOING_INTERFACES

if TYPE_CHECKING:
    from firmware_sim import ArmEmulator


@contextlib.contextmanager
def drives_running(experiment: Experiment) -> Iterator[Experiment]:
    """With bus.emulator.spawn: firmware-sim started as a child process for the block, on a
    private port (local or udp_multicast: two runs never share a bus), and stopped after it; the child reads
    the configuration file, and takes the bus, period and clock from here. Yields the
    experiment whose bus reaches those drives (spawn off: they are running); else unchanged.
    A child that does not come up is a DeviceFault with its reason."""
    spec = experiment.bus
    if not spec.emulator.spawn:
        yield experiment
        return
    from firmware_sim.process import EmulatorProcess, EmulatorProcessError

    options = dict(spec.options)
    if spec.interface in ("local", "udp_multicast"):
        options["port"] = _free_udp_port()
    child = EmulatorProcess(experiment.source, interface=spec.interface, channel=spec.channel, options=options,
                            period=experiment.sample_period, clock=spec.emulator.clock)
    try:
        child.start()
    except EmulatorProcessError as exc:
        raise DeviceFault(f"the emulated drives did not start: {exc}", "drive") from None
    with child:
        emulator = replace(spec.emulator, spawn=False, process_id=child.pid)
        yield experiment.with_plant(bus=replace(spec, options=options, emulator=emulator))


@contextlib.contextmanager
def drives_in_lockstep(plant: Experiment, *, echo_own_frames: bool = False, boot: bool = True, **emulator_options) -> Iterator[tuple[can.BusABC, ArmEmulator]]:
    """The emulated drives in this process on plant.bus.channel (virtual), answering every frame
    in the sender's thread (can/lockstep.py): yields (the host's bus, the emulator), both shut
    after the block. boot=False: the caller starts the emulator (e.g. once its frame tap listens)."""
    from firmware_sim import ArmEmulator

    emulator_bus = InProcessBus(plant.bus.channel)
    emulator = ArmEmulator(plant, emulator_bus, faults=plant.bus.emulator.faults, lockstep=True, **emulator_options)
    host_bus = LockstepBus(InProcessBus(plant.bus.channel, receive_own_messages=echo_own_frames), emulator.answer)
    try:
        if boot:
            emulator.start()
        yield host_bus, emulator
    finally:
        emulator.stop()
        host_bus.shutdown()
        emulator_bus.shutdown()


@contextlib.contextmanager
def _closed(device: CanDevice) -> Iterator[CanDevice]:
    """The device closed (its bus reader joined) before its bus is shut, whatever ended the
    block: a run refused before its trials (a log that cannot start) left the reader running,
    and it printed a traceback reading the shut bus."""
    try:
        yield device
    finally:
        device.close()


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET6 if socket.has_ipv6 else socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("", 0))
        return s.getsockname()[1]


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
        channel = f"{spec.channel}-{os.getpid()}-{uuid.uuid4().hex[:8]}"
        plant = experiment.with_plant(bus=replace(spec, channel=channel))
        with drives_in_lockstep(plant, echo_own_frames=echo_own_frames) as (host_bus, emulator), \
                _closed(CanDevice(plant.rig, host_bus, echoes_own_frames=echo_own_frames)) as device:
            yield device, emulator
    elif spec.emulator.spawn:
        with drives_running(experiment) as running, open_rig(running, rig, trials, echo_own_frames=echo_own_frames) as opened:
            yield opened
    else:
        kwargs = {} if spec.interface in ("socketcan", "udp_multicast", "local") else {"bitrate": spec.bitrate}
        echo = echo_own_frames and spec.interface in ECHOING_INTERFACES
        if echo:
            kwargs["receive_own_messages"] = True
        bus = can.Bus(interface=spec.interface, channel=spec.channel, **kwargs, **spec.options)
        try:
            with _closed(CanDevice(experiment.rig, bus, echoes_own_frames=echo)) as device:
                yield device, None
        finally:
            bus.shutdown()
