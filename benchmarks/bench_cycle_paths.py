"""One CAN cycle's host cost against what a user would otherwise write, and the transport
between two processes.

    python benchmarks/bench_cycle_paths.py [--cycles N] [--repeats R]

1. Host cost per cycle, no waiting (the drives answer during the SYNC's send, as
   scara_hil.app.bench's loopback does), side by side in one run, median of R:
   - ours: CyclicExchange (precompiled layouts, roles from the drive description), decoded to
     SI units by the drives' scaling, over scara_hil.app.host_cycle's loopback_exchange;
   - canopen's PDO path: a RemoteNode per drive from the same EDS with the same PDO maps set on
     its `rpdo` / `tpdo` (no SDO: the maps are local), per cycle `rpdo[1]["..."].raw = ...`,
     `rpdo[1].transmit()`, `network.sync.transmit()`, TPDOs through canopen's own `on_message`
     into the maps' variables, read back with `.raw` and scaled the same way.
2. The whole cycle with the drives in lockstep (the emulator answering in the host's thread,
   as an unpaced run has it, the frame log's echo on), over scara-hil's InProcessBus and over
   python-can's VirtualBus, interleaved, median of R × N cycles, and their ratio.
3. Transport: the cycle's frame pattern (two RPDOs and SYNC out, four TPDOs back) between two
   processes, per cycle, median of R × N cycles, over scara-hil's `local` interface and over
   python-can's udp_multicast, and their ratio.
"""
from __future__ import annotations

import argparse
import os
import random
import statistics
import time

import can
import numpy as np

from scara_hil.app.host_cycle import canopen_cycles, loopback_exchange
from scara_hil.config import load_experiment
from scara_hil import rig
from scara_hil.rig import open_rig

def ours(device, cycles: int) -> float:
    """µs per cycle of the device's own exchange over drives that answer at once."""
    path, loopback = loopback_exchange(device.drives, 0.002)
    wire = [100, -100]
    times = []
    for _ in range(cycles):
        start = time.perf_counter()
        fb = path.cycle(wire)
        q = fb.q + fb.qd + fb.tau                  # the SI values a controller gets
        times.append(time.perf_counter() - start)
    assert not fb.stale and np.isfinite(q).all()
    loopback.shutdown()
    return statistics.median(times) * 1e6


def canopen_path(device, cycles: int) -> float:
    """µs per cycle of the same exchange written with canopen's RemoteNode PDO maps."""
    return statistics.median(canopen_cycles(device, cycles)) * 1e6


def transport(interface: str, cycles: int) -> float:
    """Median µs per cycle: three frames out, four back from a child process."""
    group = "ff11::5ca:4120" if interface == "local" else "ff15::5ca:4120"
    port = random.randint(40000, 60000)
    frame = lambda i, n=6: can.Message(arbitration_id=i, data=bytes(n), is_extended_id=False)   # noqa: E731
    child = os.fork()
    if child == 0:
        bus = can.Bus(interface=interface, channel=group, port=port)
        while True:
            msg = bus.recv(1.0)
            if msg is not None and msg.arbitration_id == 0x7FF:
                os._exit(0)
            if msg is not None and msg.arbitration_id == 0x80:
                for cob in (0x181, 0x281, 0x182, 0x282):
                    bus.send(frame(cob))
    bus = can.Bus(interface=interface, channel=group, port=port)
    time.sleep(0.3)              # the child joins the group
    times = []
    for _ in range(cycles):
        start = time.perf_counter()
        for cob, n in ((0x201, 4), (0x202, 4), (0x80, 0)):
            bus.send(frame(cob, n))
        back = 0
        while back < 4:
            msg = bus.recv(0.5)
            back += msg is not None and msg.arbitration_id in (0x181, 0x281, 0x182, 0x282)
        times.append(time.perf_counter() - start)
        time.sleep(0.001)
    bus.send(frame(0x7FF, 0))
    os.waitpid(child, 0)
    bus.shutdown()
    return statistics.median(times) * 1e6


def lockstep(paper, cycles: int, plain: bool) -> float:
    """µs per whole cycle, drives in lockstep: on InProcessBus, or on python-can's VirtualBus (plain)."""
    lean = rig.InProcessBus
    if plain:
        rig.InProcessBus = lambda channel, **kwargs: can.Bus(interface="virtual", channel=channel, **kwargs)
    try:
        with open_rig(paper, "can", 1, echo_own_frames=True) as (device, _):
            device.open()
            device.arm()
            times = []
            for _ in range(cycles):
                start = time.perf_counter()
                device.exchange(np.array([12.0, 1.5]))
                times.append(time.perf_counter() - start)
            device.disarm()
            device.close()
    finally:
        rig.InProcessBus = lean
    return statistics.median(times) * 1e6


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=4000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    paper = load_experiment("paper")
    with open_rig(paper, "can", 1) as (device, _):
        device.open()           # the drives' scalings come from their answers, as in a run
        mine, theirs = [], []
        for _ in range(args.repeats):
            mine.append(ours(device, args.cycles))
            theirs.append(canopen_path(device, args.cycles))
        device.close()
    a, b = statistics.median(mine), statistics.median(theirs)
    print(f"host cost of one cycle (2 RPDOs + SYNC out, 4 TPDOs decoded to SI), no waiting, median of "
          f"{args.repeats} × {args.cycles}: ours {a:.1f} µs, canopen's PDO path {b:.1f} µs: ratio {b / a:.2f}")
    lean, plain = [], []
    for _ in range(args.repeats):
        lean.append(lockstep(paper, args.cycles // 2, plain=False))
        plain.append(lockstep(paper, args.cycles // 2, plain=True))
    a, b = statistics.median(lean), statistics.median(plain)
    print(f"whole cycle, drives in lockstep in this thread, median of {args.repeats} × {args.cycles // 2}: "
          f"InProcessBus {a:.0f} µs, python-can's VirtualBus {b:.0f} µs: ratio {b / a:.2f}")
    local, multicast = [], []
    for _ in range(args.repeats):
        local.append(transport("local", args.cycles // 4))
        multicast.append(transport("udp_multicast", args.cycles // 4))
    a, b = statistics.median(local), statistics.median(multicast)
    print(f"one cycle's frames between two processes (3 out, 4 back), median of {args.repeats} × "
          f"{args.cycles // 4}: local {a:.0f} µs, udp_multicast {b:.0f} µs: ratio {b / a:.2f}")


if __name__ == "__main__":
    main()
