"""The paper's claims across disturbance seeds (d2 is random): improvement over PD and trends.

    python benchmarks/seed_sweep.py [--seeds N] [--bound D0]

One seed is one realization of d2; the claims in report.md are for the configured seed. This
prints, per controller, the min / median / max over seeds of: RMS improvement over PD at the
last trial, "trend" (last 5 trials / previous 5) and "rise" (last 5 / first 5 of the last 15).
"""
import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np

from scara_hil.analysis import claims
from scara_hil.analysis.summary import make_summary
from scara_hil.config import load_experiment
from scara_hil.sim import simulate

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "paper.yaml"


def summary(exp):
    return make_summary(exp.controller.kind, exp.controller.lam, exp.trajectory.period,
                        simulate(exp, record=False).metrics)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--bound", type=float, help="override d0, the bound of d2 (N·m)")
    args = parser.parse_args()
    paper = load_experiment(CONFIG)
    rows = {"learning": [], "adaptive": []}
    for seed in range(1, args.seeds + 1):
        dist = replace(paper.disturbance, seed=seed,
                       bound=paper.disturbance.bound if args.bound is None else args.bound)
        exp = paper.with_plant(disturbance=dist)
        pd = summary(exp.with_controller("pd"))
        for kind in rows:
            s = summary(exp.with_controller(kind))
            rows[kind].append(np.concatenate([claims.improvement(pd, s), claims.trend(s), claims.rise_over(s)]))
    bound = paper.disturbance.bound if args.bound is None else args.bound
    print(f"{args.seeds} seeds, |d2| ≤ {bound:g} N·m; joint 1 / joint 2; min  median  max")
    names = ["improvement ×", "trend", "rise"]
    for kind, values in rows.items():
        v = np.array(values)
        for i, name in enumerate(names):
            cols = v[:, 2 * i:2 * i + 2]
            cells = "   ".join(f"{np.min(cols[:, j]):7.2f} {np.median(cols[:, j]):7.2f} {np.max(cols[:, j]):7.2f}"
                               for j in range(2))
            print(f"{kind:9s} {name:14s} {cells}")


if __name__ == "__main__":
    main()
