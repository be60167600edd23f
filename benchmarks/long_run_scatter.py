"""Is "no growth after trial 25" a property of the bus or of the disturbance? Across d2 seeds.

    python benchmarks/long_run_scatter.py [--seeds N] [--trials T] [--bound D0]

For each rig model (direct: the simulation the bus is compared with; can: what `run` over CAN
reproduces to 1e-6) and each seed of the non-repeating disturbance d2, prints the ratio
mean(last 20 trials) / mean(trials 21-40) of the RMS error and of the torque above 20 Hz, per
joint, then min / median / max over seeds. A ratio above 1 on one seed and below on the next
is the floor's scatter, not a build-up; a build-up shows as every seed above 1.
"""
import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np

from scara_hil.analysis.summary import make_summary
from scara_hil.config import load_experiment
from scara_hil.sim import simulate

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "paper.yaml"
FIGURES = ("rms_error_rad", "torque_hf_rms_nm")


def ratios(exp, trials):
    """(figure, joint) ratio of the last 20 trials' mean to trials 21-40's."""
    s = make_summary(exp.controller.kind, exp.controller.lam, exp.trajectory.period,
                     simulate(exp, trials, record=False).metrics)
    values = {key: np.array([t[key] for t in s["trials"]]) for key in FIGURES}
    return np.array([v[-20:].mean(axis=0) / v[20:40].mean(axis=0) for v in values.values()])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--trials", type=int, default=200)
    parser.add_argument("--bound", type=float, help="override d0, the bound of d2 (N·m)")
    args = parser.parse_args()
    paper = load_experiment(CONFIG)
    bound = paper.disturbance.bound if args.bound is None else args.bound
    print(f"{args.seeds} seeds, |d2| ≤ {bound:g} N·m, {paper.controller.kind}: "
          f"mean(trials {args.trials - 19}-{args.trials}) / mean(trials 21-40)")
    print(f"{'rig':7s} {'seed':>4s}  {'error j1':>8s} {'error j2':>8s} {'HF j1':>8s} {'HF j2':>8s}")
    for rig in ("direct", "can"):
        rows = []
        for seed in range(1, args.seeds + 1):
            exp = replace(paper, rig_model=rig, disturbance=replace(paper.disturbance, seed=seed, bound=bound))
            rows.append(ratios(exp, args.trials).ravel())
            print(f"{rig:7s} {seed:4d}  " + " ".join(f"{x:8.3f}" for x in rows[-1]), flush=True)
        v = np.array(rows)
        for name, stat in (("min", np.min), ("median", np.median), ("max", np.max)):
            print(f"{rig:7s} {name:>6s}" + " ".join(f"{x:8.3f}" for x in stat(v, axis=0)))


if __name__ == "__main__":
    main()
