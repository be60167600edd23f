"""The MCAP writer's throughput, and whether logging disturbs the 400 Hz loop.

    python benchmarks/bench_log.py [--seconds S] [--repeats R]

1. Throughput: one run's worth of records (per cycle: the cycle, its timing and 7 CAN frames,
   as the loop and the frame tap hand them over) written as fast as the writer can:
   messages per second, bytes per message with zstd, the compression ratio. Median of R.
2. Disturbance: paced runs over the virtual bus with the emulator, in turn without logging,
   logged (the writer process), logged by a writer thread in the host (as before the writer
   process, and as --live does), and logged with the live view (`run --live`: foxglove-sdk's
   server, a Foxglove client in its own process on loopback subscribed to the layout's
   topics), R each: median over the runs of per-trial medians of latency p99, the phases,
   overruns, stale cycles and the host process's CPU time per cycle (all its threads: what
   logging takes from the loop's interpreter), and the ratios to the run without a log.
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from scara_hil.app.bench import on_rig
from scara_hil.control.controller import gains_for
from scara_hil.config import load_experiment
from scara_hil.log import FrameTap, RunLog, run_metadata, schemas
from scara_hil.log.live import LiveServer
from scara_hil.viz.layout import TOPICS
from scara_hil.loop.cycles import run_trials
from scara_hil.rig import open_rig

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "paper.yaml"
LENGTHS = (0.45, 0.45)          # the paper's links: the /tf frames as a run writes them
FRAMES = [(0x201, 4, False), (0x202, 4, False), (0x80, 0, False), (0x181, 6, True), (0x281, 8, True),
          (0x182, 6, True), (0x282, 8, True)]


def records(cycles: int):
    rng = np.random.default_rng(0)
    pair = lambda: rng.normal(size=2)        # noqa: E731
    for k in range(cycles):
        t = 1_800_000_000_000_000_000 + k * 2_500_000
        yield schemas.CycleRecord(k, t, pair(), pair(), pair(), False, pair(), pair(), pair(), pair(), pair(), pair(),
                                  pair(), pair(), pair(), False, 0.01, rng.normal(size=10), pair())
        yield schemas.TimingRecord(k, t, 1e-4, 2.5e-3, (5e-4, 7e-6, 2e-5, 3e-6), 1.9e-3, False)
        for can_id, size, rx in FRAMES:
            yield schemas.FrameRecord(k, t, can_id, rng.bytes(size), rx, False, False)


def throughput(experiment, cycles: int) -> dict:
    items = list(records(cycles))
    raw = sum(len(data) for item in items for _, _, data in schemas.Encoder(LENGTHS).encode(item))
    with tempfile.TemporaryDirectory() as folder:
        log = RunLog(Path(folder), experiment.samples_per_trial, _metadata(experiment), queue_size=len(items) + 1,
                     link_lengths=LENGTHS)
        log.open(min_free_bytes=0)  # the writer process started: its own pace is measured
        started = time.perf_counter()
        for item in items:
            log.put(item)
        log.close()
        elapsed = time.perf_counter() - started
        size = sum(p.stat().st_size for p in Path(folder).glob("*.mcap"))
    return {"messages_per_s": log.messages / elapsed, "cycles_per_s": cycles / elapsed,
            "bytes_per_message": size / log.messages, "compression_ratio": raw / size,
            "messages_per_cycle": log.messages / cycles}


def paced(experiment, seconds: int, mode: str, rig: str = "can") -> dict:
    """mode: "no log", "logged", "in thread" (the writer a thread of the host) or "live" (logged, and served to a Foxglove client in its own
    process subscribed to what the shipped layout's panels show, as the app would be)."""
    exp = replace(experiment, trials=seconds)
    logged = mode != "no log"
    with (tempfile.TemporaryDirectory() as folder, open_rig(exp, rig, seconds, echo_own_frames=logged) as (device, _),
          LiveServer(0) if mode == "live" else _Nothing() as live):
        log, client = None, None
        if live is not None:
            client = subprocess.Popen([sys.executable, "-m", "tests.foxglove_client", live.url, *TOPICS], cwd=ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                      text=True)
            assert client.stdout.readline().strip() == "subscribed"
        if logged:
            log = RunLog(Path(folder), exp.samples_per_trial, _metadata(exp, device.input_delay),
                         link_lengths=LENGTHS, live=live, in_thread=mode == "in thread").open()
            if rig == "can":
                device.record_frames(FrameTap(log))
        cpu = time.process_time()
        try:
            result = run_trials(exp, device, seconds, log=log)
        finally:
            cpu = time.process_time() - cpu
            if log:
                log.close()
            received = json.loads(client.communicate("", timeout=30)[0]) if client else {}
    trials = result.trials[1:] or result.trials          # the first trial includes warm-up
    if not trials:
        raise SystemExit(f"the {mode} run stopped before its first trial ended: {result.stopped_by}")
    med = lambda f: statistics.median(f(t) for t in trials)    # noqa: E731
    return {"latency_p99_us": med(lambda t: t.timing["latency_us"]["p99"]),
            "exchange_us": med(lambda t: t.timing["phases_us"]["exchange"]["p50"]),
            "control_us": med(lambda t: t.timing["phases_us"]["control"]["p50"]),
            "log_us": med(lambda t: t.timing["phases_us"]["log"]["p50"]),
            "overruns": sum(t.overruns for t in result.trials), "stale": sum(t.stale_cycles for t in result.trials),
            "host_cpu_us": cpu / max(1, result.cycles) * 1e6,
            "cycles": result.cycles, "fault": result.stopped_by, "dropped": log.dropped if log else 0,
            "received": sum(received.values()), "written": log.messages if log else 0}


class _Nothing:
    def __enter__(self):
        return None

    def __exit__(self, *exc):
        return None


def _metadata(experiment, input_delay: int = 1) -> dict:
    return run_metadata(experiment, "bench", "bench", gains_for(experiment, input_delay))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=int, default=20, help="length of each paced run")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--rig", choices=("can", "own-process", "direct"), default="can",
                        help="can: the emulated drives in-process on the virtual bus; own-process: firmware-sim "
                             "as a child process (the local bus, realtime clock); direct: the plant stepped "
                             "in the loop (no emulator threads sharing the interpreter)")
    parser.add_argument("--realtime", type=int, default=0, metavar="PRIORITY",
                        help="the loop under SCHED_FIFO at this priority (safety.realtime; needs root or rtprio)")
    args = parser.parse_args()
    paper = load_experiment(CONFIG)
    if args.rig == "own-process":
        paper, args.rig = on_rig(paper, "own_process"), "can"
    if args.realtime:
        paper = paper.with_plant(safety=replace(paper.safety, rt_priority=args.realtime))
    rates = [throughput(paper, 4000) for _ in range(args.repeats)]
    best = {k: statistics.median(r[k] for r in rates) for k in rates[0]}
    cycle_rate = best["cycles_per_s"] * paper.sample_period
    print(f"writer: {best['messages_per_s']:,.0f} messages/s ({best['messages_per_cycle']:.0f} per cycle: "
          f"{best['cycles_per_s']:,.0f} cycles/s = {cycle_rate:.1f}× the 400 Hz loop), "
          f"{best['bytes_per_message']:.1f} bytes/message with zstd (compression {best['compression_ratio']:.1f}×); "
          f"median of {args.repeats}")
    modes = ("no log", "logged", "in thread", "live")
    runs = {mode: [] for mode in modes}
    for _ in range(args.repeats):
        for mode in modes:
            runs[mode].append(paced(paper, args.seconds, mode, args.rig))
    where = ("on the direct rig" if args.rig == "direct" else f"over {paper.bus.interface} with the emulated drives "
             f"{'in their own process' if paper.bus.emulator.spawn else 'in-process'}")
    print(f"paced {args.seconds} s at 400 Hz {where}, {args.repeats} runs each, "
          f"{f'SCHED_FIFO {args.realtime}' if args.realtime else 'no real-time priority'} "
          f"(medians over runs of per-trial medians):")
    print(f"  {'':16s}{'no log':>10s}{'logged':>10s}{'in thread':>10s}{'live':>10s}{'logged/no':>11s}"
          f"{'thread/no':>11s}{'live/no':>9s}")
    for key in ("latency_p99_us", "exchange_us", "control_us", "log_us", "host_cpu_us", "overruns", "stale"):
        a, b, c, d = (statistics.median(r[key] for r in runs[mode]) for mode in modes)
        print(f"  {key:16s}{a:10.1f}{b:10.1f}{c:10.1f}{d:10.1f}{_ratio(b, a):11.2f}{_ratio(c, a):11.2f}"
              f"{_ratio(d, a):9.2f}")
    faults = [r["fault"] for rs in runs.values() for r in rs if r["fault"]]
    received = sum(r["received"] for r in runs["live"]) / max(1, sum(r["cycles"] for r in runs["live"]))
    print(f"  faults: {faults or 'none'}; records dropped: {sum(r['dropped'] for rs in runs.values() for r in rs)}; "
          f"live client received {received:.2f} messages per cycle of {', '.join(TOPICS)} "
          f"(4 per cycle, plus events and a URDF per trial)")


def _ratio(a: float, b: float) -> float:
    return a / b if b else float("nan")


if __name__ == "__main__":
    main()
