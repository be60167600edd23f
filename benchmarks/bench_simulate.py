"""Simulation speed: one 25-trial run and a batch of plants, as medians and ratios to real time.

    python benchmarks/bench_simulate.py [--repeats N] [--batch B ...]

Goals (issue 2): one 25-trial run ≥ 100× real time; a batch ≥ 2,000× real time in aggregate.
Compilation happens once, before timing (numba caches it on disk; the first run prints its cost).
"""
import argparse
import json
import statistics
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from scara_hil.config import load_experiment
from scara_hil.sim import simulate, simulate_batch

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "paper.yaml"


def median_time(fn, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), min(times), max(times)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--batch", type=int, nargs="+", default=[64, 256])
    parser.add_argument("--json", action="store_true", help="one JSON object instead of the table")
    args = parser.parse_args()

    paper = load_experiment(CONFIG)
    robot_time = paper.trials * paper.trajectory.period
    start = time.perf_counter()
    simulate(replace(paper, trials=1))
    simulate_batch(replace(paper, trials=1), paper.robot.theta()[None])
    first_call = time.perf_counter() - start

    results = {"first_call_s (compile or load cache)": first_call}
    rows = []
    for kind in ("pd", "learning", "adaptive"):
        exp = paper.with_controller(kind)
        for record in (False, True):
            med, lo, hi = median_time(lambda: simulate(exp, record=record), args.repeats)
            rows.append((f"single {kind}{' + per-sample log' if record else ''}", med, lo, hi, robot_time / med, 100))
    rng = np.random.default_rng(0)
    exp = paper.with_controller("adaptive")
    for b in args.batch:
        thetas = paper.robot.theta() * rng.uniform(0.7, 1.3, (b, 10))
        med, lo, hi = median_time(lambda: simulate_batch(exp, thetas), max(3, args.repeats // 5))
        rows.append((f"batch of {b} plants (adaptive)", med, lo, hi, b * robot_time / med, 2000))

    if args.json:
        results.update({r[0]: {"median_s": r[1], "x_real_time": r[4], "goal_x": r[5]} for r in rows})
        print(json.dumps(results, indent=1))
        return
    print(f"{paper.trials} trials = {robot_time:g} s of robot time at {1 / paper.sample_period:g} Hz; "
          f"first call {first_call:.2f} s; medians of {args.repeats} repeats")
    print(f"{'case':40s} {'median s':>9s} {'min':>8s} {'max':>8s} {'× real time':>12s} {'goal':>6s} {'ratio':>6s}")
    for name, med, lo, hi, factor, goal in rows:
        print(f"{name:40s} {med:9.4f} {lo:8.4f} {hi:8.4f} {factor:12.0f} {goal:6d} {factor / goal:6.1f}")


if __name__ == "__main__":
    main()
