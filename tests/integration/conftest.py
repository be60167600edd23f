"""What the bus tests share: an emulator and a host device on a private virtual channel."""
import uuid
from dataclasses import replace

import can
import pytest

from firmware_sim import ArmEmulator
from scara_hil.device.can_device import CanDevice


class Rig:
    """An emulator and a host device on a private virtual channel, plus a third bus to inject on."""

    def __init__(self, experiment, host_bus=None, **emulator_options):
        channel = f"test-{uuid.uuid4().hex[:8]}"
        # Generous feedback timeout: these tests check behaviour, not timing, on a shared machine.
        self.experiment = experiment.with_plant(bus=replace(experiment.bus, channel=channel, boot_timeout=0.3,
                                                          feedback_timeout=0.1))
        self.buses = [can.Bus(interface="virtual", channel=channel) for _ in range(3)]
        if host_bus is not None:
            self.buses[1].shutdown()
            self.buses[1] = host_bus(channel)
        self.emulator = ArmEmulator(self.experiment, self.buses[0], **emulator_options).start()
        self.device = CanDevice(self.experiment.rig, self.buses[1])
        self.injector = self.buses[2]

    def close(self):
        self.device.close()
        self.emulator.stop()
        for bus in self.buses:
            bus.shutdown()


@pytest.fixture
def rig(paper):
    """rig(experiment=paper, host_bus=None, **emulator options) -> Rig, closed after the test."""
    made = []

    def make(experiment=paper, **options):
        made.append(Rig(experiment, **options))
        return made[-1]
    yield make
    for r in made:
        r.close()
