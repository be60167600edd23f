"""Is "no growth after trial 25" a property of the bus or of the disturbance? Across d2 seeds.

    python benchmarks/long_run_scatter.py [--seeds N] [--trials T] [--set KEY=VALUE ...]

For each rig model (direct: the simulation the bus is compared with; can: what `run` over CAN
reproduces to 1e-6), each seed of the non-repeating disturbance d2 and the configured
learning gains against the paper's constant ones (learning_decay_after 0), prints the mean of
the last 20 trials and its ratio to trials 21-40's, of the RMS error and of the torque above
20 Hz, per joint, then min / median / max over seeds. A ratio above 1 on one seed and below
on the next is the floor's scatter; a build-up shows as every seed above 1.
--set changes a configuration key (as `scara-hil sweep` does), e.g. --set controller.L=[30,15].
"""
import argparse
from pathlib import Path

import numpy as np
import yaml

from scara_hil.analysis.claims import long_run_growth
from scara_hil.config import load_experiment
from scara_hil.sim import simulate

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "paper.yaml"
COLUMNS = ("error j1", "error j2", "HF j1", "HF j2")


def late_and_ratio(exp, trials, rig):
    """(last 20 trials' mean, its ratio to trials 21-40's), each error j1, j2, HF j1, j2."""
    late, ratio = long_run_growth(simulate(exp, trials, record=False, rig=rig).metrics)
    return late.ravel(), ratio.ravel()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--trials", type=int, default=200)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a configuration key")
    args = parser.parse_args()
    overrides = {key: yaml.safe_load(value) for key, value in (item.split("=", 1) for item in args.set)}
    configured = load_experiment(CONFIG, overrides).controller
    print(f"{args.seeds} seeds of d2, {args.trials} trials: mean of the last 20 and its ratio to trials 21-40")
    print(f"{'rig':6s} {'gains':9s} {'seed':>6s}  " + " ".join(f"{c:>9s}" for c in COLUMNS) + "   ratios: "
          + " ".join(f"{c:>8s}" for c in COLUMNS))
    for rig in ("direct", "can"):
        for gains, decay in (("falling", configured.learning_decay_after), ("constant", 0)):
            lates, ratios = [], []
            for seed in range(1, args.seeds + 1):
                exp = load_experiment(CONFIG, {**overrides, "disturbance.seed": seed,
                                               "controller.learning_decay_after": decay})
                late, ratio = late_and_ratio(exp, args.trials, rig)
                lates.append(late), ratios.append(ratio)
                print(f"{rig:6s} {gains:9s} {seed:6d}  " + " ".join(f"{x:9.3g}" for x in late) + "           "
                      + " ".join(f"{x:8.3f}" for x in ratio), flush=True)
            for name, stat in (("min", np.min), ("median", np.median), ("max", np.max)):
                print(f"{rig:6s} {gains:9s} {name:>6s}  " + " ".join(f"{x:9.3g}" for x in stat(lates, axis=0))
                      + "           " + " ".join(f"{x:8.3f}" for x in stat(ratios, axis=0)))


if __name__ == "__main__":
    main()
