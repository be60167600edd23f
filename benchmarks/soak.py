"""A long paced run with the drives in their own process, logged, as a lab run would be:
overruns, wake-up latency, the longest run of overruns, stale cycles and memory, over time.

    python benchmarks/soak.py [--minutes 10] [--rate 1000] [--out DIR]

The overrun and stale policies are off (a soak counts overruns and stale cycles, it does not
stop on them); every other safety policy is the configuration's. One trial is one second (the
paper's period).
"""
from __future__ import annotations

import argparse
import statistics
from dataclasses import replace
from pathlib import Path

from scara_hil.app.bench import at_rate, floor, on_rig
from scara_hil.app.run import run_and_report
from scara_hil.config import load_experiment


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10)
    parser.add_argument("--rate", type=int, default=1000)
    parser.add_argument("--out", type=Path, default=Path("logs/soak"))
    args = parser.parse_args()
    paper = load_experiment("paper")
    exp = at_rate(on_rig(paper, "own_process"), args.rate)
    no_policy = replace(exp.safety, overrun_consecutive=0, overrun_max=0, stale_consecutive=0, stale_max=0)
    exp = replace(exp.with_plant(safety=no_policy), trials=int(args.minutes * 60))
    summary = run_and_report(exp, args.out, progress=True)
    trials = summary["trials"]
    cycles = sum(t["timing"]["cycles"] for t in trials)
    overruns = sum(t["overruns"] for t in trials)
    p99 = [t["timing"]["latency_us"]["p99"] for t in trials]
    rss = [t["rss_kib"] for t in trials]
    print(f"{len(trials)} trials at {args.rate} Hz ({cycles} cycles), drives in their own process, logged; "
          f"stopped by: {summary['stopped_by'] or 'nothing'}")
    print(f"overruns {overruns} ({overruns / max(cycles, 1):.3%}); longest run of overruns "
          f"{max(t['timing']['longest_overrun_run'] for t in trials)}; stale cycles "
          f"{sum(t['stale_cycles'] for t in trials)}; trials without an overrun "
          f"{sum(t['overruns'] == 0 for t in trials)} of {len(trials)}")
    print(f"wake-up latency p99 per trial: median {statistics.median(p99):.0f} µs, worst {max(p99):.0f} µs; "
          f"max {max(t['timing']['latency_us']['max'] for t in trials):.0f} µs")
    print(f"resident memory: {rss[0] / 1024:.1f} MiB after trial 1, {rss[-1] / 1024:.1f} MiB after trial "
          f"{len(trials)} ({(rss[-1] - rss[0]) / 1024:+.1f} MiB); log {args.out}")
    rms = [t["rms_error_rad"] for t in trials]
    late = rms[-min(60, len(rms)):]
    print(f"learning: RMS error at trial {min(25, len(rms))} {rms[min(25, len(rms)) - 1][0]:.2g}, "
          f"{rms[min(25, len(rms)) - 1][1]:.2g} rad; median of the last {len(late)} trials "
          f"{statistics.median(r[0] for r in late):.2g}, {statistics.median(r[1] for r in late):.2g} rad; "
          f"HF torque of the last {statistics.median(t['torque_hf_rms_nm'][0] for t in trials[-len(late):]):.2f}, "
          f"{statistics.median(t['torque_hf_rms_nm'][1] for t in trials[-len(late):]):.2f} N·m (median)")
    base = floor(exp, args.rate, 30)
    print(f"the floor at {args.rate} Hz just after (30 s, no work): p99 {base['p99_us']:.0f} µs, max "
          f"{base['max_us']:.0f} µs; cyclictest p99 {base.get('cyclictest', {}).get('p99_us', 'n/a')} µs")


if __name__ == "__main__":
    main()
