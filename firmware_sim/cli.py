"""firmware-sim CONFIG [--interface I --channel C] [--clock sync|realtime]: the emulated drives
as their own process, on any python-can bus (socketcan vcan0, local, udp_multicast, ...)."""
from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
from dataclasses import replace

import can

from scara_hil.config import ConfigError, load_plant
from scara_hil.config.fault_injection import KINDS, FaultSpec, FaultSpecError
from scara_hil.model.trajectory import TrajectoryError
from scara_hil.scheduling import TIMER_SLACK_NS, setup, timer_slack

from .arm import ArmEmulator


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="firmware-sim", description=__doc__)
    parser.add_argument("config")
    parser.add_argument("--interface", help="python-can interface (default: the configuration's)")
    parser.add_argument("--channel", help="python-can channel (default: the configuration's)")
    parser.add_argument("--clock", choices=("sync", "realtime"))
    parser.add_argument("--priority", type=int, metavar="P",
                        help="SCHED_FIFO priority of the drives' threads (default: the configuration's "
                             "safety.realtime.priority - 1; 0: none)")
    parser.add_argument("--period", type=float, metavar="S", help="sample period (default: the configuration's)")
    parser.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                        help="python-can Bus keyword argument, e.g. port=43113 (repeatable; replaces bus.options)")
    parser.add_argument("--until-stdin-closes", action="store_true",
                        help="also stop when stdin closes: the parent that started it has ended, however it ended")
    parser.add_argument("--inject", action="append", default=[], metavar="FAULT",
                        help="KIND[:key=value,...], e.g. drop:ids=0x182,rate=0.5,at=400 (repeatable; "
                             "kinds: " + ", ".join(KINDS) + ")")
    parser.add_argument("-v", "--verbose", action="store_true")
    return parser


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(asctime)s firmware-sim %(message)s")
    try:
        plant = load_plant(args.config)
        if args.period is not None:
            if not args.period > 0:
                raise TrajectoryError(f"must be positive, got {args.period:g}")
            plant.trajectory.samples_per_period(args.period)      # whole samples per period, or refused
            plant = replace(plant, sample_period=args.period)
        faults = list(plant.bus.emulator.faults) + [FaultSpec.parse(f) for f in args.inject]
    except ConfigError as exc:
        print(f"firmware-sim: configuration refused: {exc}", file=sys.stderr)
        return 2
    except TrajectoryError as exc:
        print(f"firmware-sim: --period refused: {exc}", file=sys.stderr)
        return 2
    except (FaultSpecError, ValueError) as exc:
        print(f"firmware-sim: --inject refused: {exc}", file=sys.stderr)
        return 2
    interface = args.interface or plant.bus.interface
    channel = args.channel or plant.bus.channel
    try:
        options = plant.bus.options if interface == plant.bus.interface else {}
        if args.option:
            options = dict(_option(o) for o in args.option)
        bus = can.Bus(interface=interface, channel=channel, **options)
    except (can.CanError, OSError, ValueError) as exc:
        print(f"firmware-sim: cannot open {interface}:{channel}: {exc}", file=sys.stderr)
        return 1
    done = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: done.set())
    if args.until_stdin_closes:
        threading.Thread(target=lambda: (sys.stdin.read(), done.set()), name="stdin", daemon=True).start()
    timer_slack(TIMER_SLACK_NS)       # inherited by the drives' threads: the realtime plant's ticks on time
    # SCHED_FIFO (inherited by every thread started from here: the bus's reader, the plant, the
    # watchdog): the host's cycle waits on this process's answer to each SYNC
    priority = max(plant.safety.rt_priority - 1, 0) if args.priority is None else args.priority
    granted = setup(priority, None, plant.safety.rt_lock_memory and priority > 0)
    emulator = ArmEmulator(plant, bus, clock=args.clock, faults=faults).start()
    fifo = granted.get("sched_fifo")
    rt = (f"SCHED_FIFO {priority}" + ("" if fifo["granted"] else f" not granted ({fifo['why']})")) if fifo else "no SCHED_FIFO"
    print(f"firmware-sim: drives {list(plant.bus.nodes)} on {interface}:{channel}, clock {emulator.clock}, {rt}",
          flush=True)
    done.wait()
    emulator.stop()
    bus.shutdown()
    return 0


def _option(text: str) -> tuple[str, object]:
    """KEY=VALUE, the value as an int where it reads as one (a port), else as given."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise ValueError(f"--option {text!r}: expected KEY=VALUE")
    return key, int(value) if value.lstrip("-").isdigit() else value


if __name__ == "__main__":
    sys.exit(main())
