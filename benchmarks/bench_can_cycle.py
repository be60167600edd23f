"""Host cost of the CAN path per cycle (no waiting), and the bus load of one cycle's frames.

    python benchmarks/bench_can_cycle.py [--cycles N]

Host cost: encode both RPDOs and the SYNC, decode four TPDOs (as the dispatch thread does),
and turn them into joint states with the CiA 402 state check, against a bus that only
swallows frames. Then, for reference, whole cycles through the emulated drives on the virtual
bus (which include thread hand-offs and the emulator's work). Medians and ratios to the period.
"""
import argparse
import statistics
import time
import uuid
from dataclasses import replace
from pathlib import Path

import can
import numpy as np

from firmware_sim import ArmEmulator
from scara_hil.can.bus_load import cycle_load, frame_bits
from scara_hil.device.can_device import CanDevice
from scara_hil.experiment import load_experiment

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "paper.yaml"


class LoopbackDrives(can.BusABC):
    """Swallows the commands and, on SYNC, hands the host its four TPDOs at once, in the
    calling thread: the host's own cost, without the bus or another thread."""
    def __init__(self, on_sync):
        super().__init__(channel="loopback")
        self.on_sync = on_sync

    def send(self, msg, timeout=None):
        if msg.arbitration_id == 0x80:
            self.on_sync()

    def _recv_internal(self, timeout):
        time.sleep(timeout or 0.01)
        return None, False


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=4000)
    args = parser.parse_args()
    paper = load_experiment(CONFIG)
    period = paper.sample_period

    # Host work alone: a configured CanDevice whose feedback is fed in directly.
    channel = f"bench-{uuid.uuid4().hex[:6]}"
    exp = replace(paper, bus=replace(paper.bus, channel=channel))
    buses = [can.Bus(interface="virtual", channel=channel) for _ in range(2)]
    emulator = ArmEmulator(exp, buses[0]).start()
    device = CanDevice(exp, buses[1])
    device.open()
    device.arm()
    path = device.exchange_path
    tpdos = [(cob, layout, layout.pack(*([0x27] + [1000] * (len(layout.objects) - 1))))
             for cob, (_, layout) in path._slots.items()]
    def deliver():
        for cob, _, data in tpdos:
            path._on_tpdo(cob, data, 0.0)
    path.bus = LoopbackDrives(deliver)
    samples = []
    for _ in range(args.cycles):
        start = time.perf_counter()
        state = device.exchange(np.array([12.0, 1.5]))
        samples.append(time.perf_counter() - start)
    assert not state.stale
    host_us = statistics.median(samples) * 1e6

    # Whole cycles through the emulated drives on the virtual bus.
    path.bus, path.timeout = buses[1], exp.bus.feedback_timeout
    whole = []
    for _ in range(min(args.cycles, 2000)):
        start = time.perf_counter()
        device.exchange(np.array([12.0, 1.5]))
        whole.append(time.perf_counter() - start)
    device.disarm()
    device.close()
    path.bus = buses[1]
    emulator.stop()
    for bus in buses:
        bus.shutdown()

    sizes = [r.layout.size for r in device.description.rpdos] * 2 + [0] + \
        [t.layout.size for t in device.description.tpdos] * 2
    load = cycle_load(sizes, period, exp.bus.bitrate)
    print(f"host CAN path per cycle (encode 2 RPDOs + SYNC, decode 4 TPDOs, CiA 402 check): "
          f"median {host_us:.1f} µs = {host_us / (period * 1e6):.3f} of the {period * 1e3:g} ms period")
    print(f"whole cycle over the virtual bus with the emulator: median "
          f"{statistics.median(whole) * 1e6:.0f} µs, p99 {np.percentile(whole, 99) * 1e6:.0f} µs "
          f"({statistics.median(whole) / period:.2f} of the period)")
    print(f"frames per cycle: {len(sizes)} with data bytes {sizes}; worst-case bits "
          f"{[frame_bits(n) for n in sizes]} = {sum(frame_bits(n) for n in sizes)} bits")
    print(f"bus load at {exp.bus.bitrate / 1e6:g} Mbit/s and {1 / period:g} Hz: {100 * load:.1f} % "
          f"(limit 50 %: ratio {load / 0.5:.2f})")


if __name__ == "__main__":
    main()
