"""`scara-hil bench`: what the loop costs and holds on this machine, against drives in-process
and in their own process, beside the machine's floor (README, "Timing")."""
from __future__ import annotations

import json
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..can.bus_load import cycle_load
from ..config import Experiment
from ..control import Controller
from ..trial.timing import TrialTiming
from ..loop import realtime
from ..loop.clock import ReleaseClock
from ..analysis.drawing import Drawing
from .arguments import experiment_from
from .host_cycle import host_phases


def controller_step_us(experiment: Experiment, calls: int = 4000) -> float:
    """Median cost of one adaptive-controller step through its Python API."""
    exp = experiment.with_controller("adaptive")
    ctrl = Controller(exp, input_delay=1)
    table = exp.trajectory.sampled(exp.sample_period)
    times = []
    for k in range(calls):
        q_d, qd_d, qdd_d = table[k % len(table)]
        start = time.perf_counter()
        ctrl.step(k, q_d + 1e-3, qd_d, q_d, qd_d, qdd_d)
        times.append(time.perf_counter() - start)
    return statistics.median(times) * 1e6


RATES = (400, 1000, 2000)      # Hz: the paper's, and what a lab rig would try next
LOG_PAIRS = 3                  # unlogged and logged runs side by side; the log's cost is their median ratio
OVERRUN_BUDGET = 0.001         # a rate is sustained with at most this share of overruns, and no fault
OWN_PROCESS_GROUP = "ff11::5ca:4112"   # the local bus's interface-local IPv6 multicast group


def on_rig(experiment: Experiment, where: str) -> Experiment:
    """The experiment with its drives `in_process` (python-can's virtual bus, the emulator in a
    thread) or in their `own_process` (firmware-sim as a child on the local bus, realtime clock),
    whichever the configuration names."""
    bus = experiment.bus
    if where == "own_process" and not bus.emulator.spawn:
        bus = replace(bus, interface="local", channel=OWN_PROCESS_GROUP, options={},
                      emulator=replace(bus.emulator, spawn=True, clock="realtime"))
    elif where == "in_process" and bus.interface != "virtual":
        bus = replace(bus, interface="virtual", channel="bench", options={},
                      emulator=replace(bus.emulator, spawn=False, clock="sync"))
    return experiment.with_plant(bus=bus)


def at_rate(experiment: Experiment, rate: float) -> Experiment:
    """The experiment sampled at `rate`; a cycle waits for its feedback at most 0.8 of its period
    (longer, it would overrun anyway)."""
    period = 1.0 / rate
    bus = replace(experiment.bus, feedback_timeout=min(experiment.bus.feedback_timeout, 0.8 * period))
    return experiment.with_plant(sample_period=period, bus=bus)


def paced_run(experiment: Experiment, seconds: int, *, log: bool = False) -> dict:
    """`scara-hil run` for `seconds` one-second trials (with or without its log): overruns,
    stale cycles, fault, and the wake-up latency's median over trials of each trial's p50 / p99,
    and its max."""
    from .run import run_and_report

    exp = replace(experiment, trials=seconds)
    with tempfile.TemporaryDirectory(prefix="scara-hil-bench-") as out:
        summary = run_and_report(exp, Path(out) / "run", log=log)
    trials = summary["trials"]
    latency = [t["timing"]["latency_us"] for t in trials]
    cycles = sum(t["timing"]["cycles"] for t in trials)
    return {"cycles": cycles, "overruns": sum(t["overruns"] for t in trials),
            "stale_cycles": sum(t["stale_cycles"] for t in trials), "fault": summary["stopped_by"],
            "latency_p50_us": _median(l["p50"] for l in latency), "latency_p99_us": _median(l["p99"] for l in latency),
            "latency_max_us": max((l["max"] for l in latency), default=float("nan")),
            "sustained": summary["stopped_by"] is None and cycles == exp.trials * exp.samples_per_trial
                         and sum(t["overruns"] for t in trials) <= OVERRUN_BUDGET * cycles,
            "realtime": summary["realtime"]}


def floor(experiment: Experiment, rate: float, seconds: int) -> dict:
    """The machine's floor at `rate`: the loop's own release clock and process set-up with no
    work at all (wake-up latency, median over seconds of each second's p99), and cyclictest's
    figures where rt-tests is installed."""
    period, per_second = 1.0 / rate, int(rate)
    latency = np.zeros(per_second * seconds)
    with realtime.tuned_process(experiment.safety):
        clock = ReleaseClock(period, paced_by="clock")
        clock.start()
        for k in range(len(latency)):
            release = clock.wait()
            woke = time.perf_counter()
            latency[k] = woke - release
            clock.advance()
    # each second as the loop's trials are counted (trial/timing.py: wake-up latency of the
    # cycles that slept; an overrun is a wake-up a period late that is not catching up on one)
    summaries = []
    for chunk in latency.reshape(seconds, per_second):
        timing = TrialTiming(per_second, period)
        for late in chunk:
            timing.record(late, period, (0.0, 0.0, 0.0, 0.0), period - late)
        summaries.append(timing.summary())
    out = {"p50_us": _median(t["latency_us"]["p50"] for t in summaries),
           "p99_us": _median(t["latency_us"]["p99"] for t in summaries),
           "max_us": max(t["latency_us"]["max"] for t in summaries),
           "late_share": sum(t["overruns"] for t in summaries) / len(latency)}
    cyclic = cyclictest(rate, seconds, experiment.safety.rt_priority)
    if cyclic:
        out["cyclictest"] = cyclic
    return out


def cyclictest(rate: float, seconds: int, priority: int = 0) -> dict | None:
    """rt-tests' cyclictest at `rate` for `seconds` (one thread, clock_nanosleep, SCHED_FIFO only
    if the loop asks for it): p50 / p99 / max from its µs histogram; None if it is not installed."""
    exe = shutil.which("cyclictest")
    if exe is None:
        return None
    args = [exe, "-q", "-t", "1", "-i", str(int(round(1e6 / rate))), "-D", f"{seconds}s", "-h", "20000"]
    # as the loop runs: root's cyclictest would otherwise default to SCHED_FIFO
    args += ["--policy=fifo", "-p", str(priority)] if priority else ["--policy=other"]
    proc = subprocess.run(args, capture_output=True, text=True, timeout=seconds + 30)
    counts = {}
    for line in proc.stdout.splitlines():
        fields = line.split()
        if len(fields) == 2 and fields[0].isdigit() and int(fields[1]):
            counts[int(fields[0])] = int(fields[1])
    if not counts:
        return {"error": (proc.stderr or proc.stdout).strip()[-300:]}
    us = np.array(sorted(counts))
    cumulative = np.cumsum([counts[u] for u in us]) / sum(counts.values())
    at = lambda q: float(us[np.searchsorted(cumulative, q)])
    return {"p50_us": at(0.5), "p99_us": at(0.99), "p99.9_us": at(0.999), "max_us": float(us[-1]),
            "samples": int(sum(counts.values()))}


def bus_load(experiment: Experiment, rate: float) -> float:
    """Share of the configured bitrate one cycle's frames (RPDOs, SYNC, TPDOs) take at `rate`."""
    drives = [d.description for d in experiment.bus.drives]
    sizes = [p.layout.size for d in drives for p in d.rpdos] + [0] + [p.layout.size for d in drives for p in d.tpdos]
    return cycle_load(sizes, 1.0 / rate, experiment.bus.bitrate)


def bench(experiment: Experiment, seconds: int = 5, rates=RATES, progress=None) -> dict:
    """Every figure in one run on this machine (see README, "Timing"): the host's work per
    cycle, the loop against drives in-process and in their own process at each rate, the floor
    at each rate, their ratio, the highest sustained rate, the log's cost and the bus load."""
    say = progress or (lambda text: None)
    period_us = experiment.sample_period * 1e6
    say("host work per cycle, by phase, beside canopen's PDO path")
    out = {"period_us": period_us, "controller_step_us": controller_step_us(experiment)}
    out["host_phases"] = host_phases(experiment)
    out["host_cycle_us"] = out["host_phases"]["whole_us"]
    runs = {"in_process": {}, "own_process": {}, "floor": {}}
    for rate in rates:
        for where in ("in_process", "own_process"):
            say(f"{rate} Hz, drives {where.replace('_', ' ')}")
            runs[where][rate] = paced_run(at_rate(on_rig(experiment, where), rate), seconds)
        say(f"{rate} Hz, the floor")
        runs["floor"][rate] = floor(experiment, rate, seconds)
    out.update(runs)
    own = runs["own_process"]
    out["latency_p99_us"] = {rate: own[rate]["latency_p99_us"] for rate in rates}
    out["floor_p99_us"] = {rate: runs["floor"][rate]["p99_us"] for rate in rates}
    out["latency_over_floor"] = {rate: out["latency_p99_us"][rate] / out["floor_p99_us"][rate] for rate in rates}
    out["max_rate_hz"] = max((rate for rate in rates if own[rate]["sustained"]), default=0)
    rig = at_rate(on_rig(experiment, "own_process"), rates[0])
    pairs = []
    for i in range(LOG_PAIRS):      # side by side in time: a single pair moves ±50 % on a shared machine
        say(f"{rates[0]} Hz, drives in their own process, without and with the log ({i + 1}/{LOG_PAIRS})")
        pairs.append((paced_run(rig, seconds), paced_run(rig, seconds, log=True)))
    out["log_pairs"] = {rates[0]: [{"without": bare, "with": logged} for bare, logged in pairs]}
    out["log_overhead_p99"] = _median(logged["latency_p99_us"] / bare["latency_p99_us"] for bare, logged in pairs)
    out["bus_load"] = {rate: bus_load(experiment, rate) for rate in rates}
    out["ratios_to_period"] = {k: out[k] / period_us for k in ("controller_step_us", "host_cycle_us")}
    return out


def _median(values) -> float:
    values = list(values)
    return statistics.median(values) if values else float("nan")


def command(args, drawing: Drawing) -> int:
    """`scara-hil bench`: the table (or --json)."""
    progress = None if args.json else (lambda text: print(f"bench: {text} …", file=sys.stderr, flush=True))
    f = bench(experiment_from(args), args.seconds, tuple(args.rates), progress)
    if args.json:
        print(json.dumps(f, indent=1, default=str))
        return 0
    phases = f["host_phases"]
    print(f"host work per cycle {f['host_cycle_us']:.1f} µs ({f['ratios_to_period']['host_cycle_us']:.3f} of "
          f"{f['period_us']:.0f} µs): " + ", ".join(f"{name} {phases[name + '_us']:.1f}" for name in
                                                   ("wire", "state", "controller", "checks", "log"))
          + f"; canopen's PDO path for the wire alone {phases['canopen_pdo_path_us']:.1f} µs, whole / canopen "
          f"{phases['whole_over_canopen']:.2f}; controller step {f['controller_step_us']:.1f} µs; medians")
    print("wake-up latency, µs (p50 and p99: median over the 1-s trials); floor: the same clock with no work")
    print(f"{'rate':>7} {'drives':<12} {'overruns':>8} {'stale':>6} {'p50':>6} {'p99':>6} {'max':>7} "
          f"{'floor p99':>9} {'ratio':>6} {'cyclictest p99':>14} {'bus load':>8}")
    for rate in args.rates:
        floor = f["floor"][rate]
        cyclic = floor.get("cyclictest", {}).get("p99_us")
        for where in ("in_process", "own_process"):
            r = f[where][rate]
            if not r["cycles"]:
                print(f"{rate:>4} Hz {where.replace('_', ' '):<12} stopped before its first trial ended: {r['fault']}")
                continue
            print(f"{rate:>4} Hz {where.replace('_', ' '):<12} {r['overruns']:>8} {r['stale_cycles']:>6} "
                  f"{r['latency_p50_us']:>6.0f} {r['latency_p99_us']:>6.0f} {r['latency_max_us']:>7.0f} "
                  f"{floor['p99_us']:>9.0f} {r['latency_p99_us'] / floor['p99_us']:>6.2f} "
                  f"{'' if cyclic is None else f'{cyclic:.0f}':>14} {f['bus_load'][rate]:>8.1%}"
                  + (f"  stopped: {r['fault']}" if r["fault"] else "" if r["sustained"] else "  not sustained"))
    print(f"highest rate sustained with drives in their own process (≤ 0.1 % overruns, no fault): "
          f"{f['max_rate_hz']} Hz; the floor alone wakes a period late or more in "
          + ", ".join(f"{f['floor'][rate]['late_share']:.2%} of cycles at {rate} Hz" for rate in args.rates))
    print(f"logging: p99 {f['log_overhead_p99']:.2f}× at {args.rates[0]} Hz (drives in their own process; median of "
          f"{len(f['log_pairs'][args.rates[0]])} pairs of runs without and with the log)")
    print(f"real-time set-up: {realtime.describe_realtime(f['own_process'][args.rates[0]]['realtime'])}")
    return 0
