"""The classic learning laws' trial-to-trial contraction: predicted from the PD loop's linear
model (control/loop_model.py) against measured on the nonlinear arm, through the loop on the
CAN rig model (the drives' delay and quantization), harmonic by harmonic of the period.

    python benchmarks/study_ilc_theory.py [--trials 8] [--out logs/ilc_theory.png]

Predicted, per harmonic ω: the spectral radius of the 2×2 map e_k(ω) → e_{k+1}(ω) of the law on
the loop linearised with the plant's own arm (the laws themselves use the nominal one):
    ilc-p   I − e^{jωλ} P Γp          ilc-pd  I − e^{jωλ} (P Γp + Pv Γd)
    ilc-q   I − e^{jωλ} (Pv + a P) γ in Q's band, I above      noilc   I − P (P̂ᴴP̂ + R)⁻¹ P̂ᴴ   (P̂: nominal)
Measured: the median over trials 3..N of ‖e_{k+1}(ω)‖ / ‖e_k(ω)‖ (both joints), from each trial's
error. The exact closed-form checks on a linear plant are tests/test_ilc.py; this is how far
the linear model carries on the arm: its coupling, Coulomb friction, the drives' quantization.
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from scara_hil.config import load_experiment  # noqa: E402
from scara_hil.control.ilc import make_ilc  # noqa: E402
from scara_hil.control.loop_model import loop_model  # noqa: E402
from scara_hil.sim.through_loop import through_loop  # noqa: E402

KINDS = ("ilc-p", "ilc-pd", "ilc-q", "noilc")
HARMONICS = (1, 2, 3, 5)


def predicted(experiment, kind: str) -> np.ndarray:
    """(harmonics,): the spectral radius of the law's trial-to-trial map on the plant's loop."""
    delay = experiment.rig_delay
    law = make_ilc(experiment.with_controller(kind), input_delay=delay)
    plant = loop_model(experiment, delay, experiment.robot)
    p, pv = plant.frequency_response(), plant.velocity_response()
    n = np.arange(len(p))
    shift = np.exp(2j * np.pi * n * law.lead / plant.samples)[:, None, None]
    identity = np.eye(2)
    if kind == "ilc-p":
        maps = identity - shift * p * law.gain_p
    elif kind == "ilc-pd":
        maps = identity - shift * (p * law.gain_p + pv * law.gain_d)
    elif kind == "ilc-q":
        learned = identity - shift * (pv + experiment.controller.a * p) * law.gain
        maps = np.where(law.keep[:, None, None] > 0, learned, identity)     # above Q's band e is left as it is
    else:
        nominal = loop_model(experiment, delay).frequency_response()
        r = np.diag(law.weight_change)
        maps = np.array([identity - p[k] @ np.linalg.solve(nominal[k].conj().T @ nominal[k] + r, nominal[k].conj().T)
                         for k in n])
    return np.abs(np.linalg.eigvals(maps)).max(axis=1)


def measured(experiment, kind: str, trials: int) -> tuple[np.ndarray, int]:
    """(harmonics,): median ‖e_{k+1}(ω)‖ / ‖e_k(ω)‖ over trials 3..N; and the trials run."""
    simulation = through_loop(replace(experiment, trials=trials).with_controller(kind), "can")
    spectra = np.linalg.norm(np.fft.rfft(np.array(simulation.errors), axis=1), axis=2)   # (trials, harmonics)
    ratios = spectra[3:] / spectra[2:-1]
    return np.median(ratios, axis=0), len(simulation.errors)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", default="configs/paper.yaml")
    parser.add_argument("--trials", type=int, default=8)
    parser.add_argument("--out", type=Path, default=Path("logs/ilc_theory.png"))
    args = parser.parse_args()
    experiment = load_experiment(args.config)
    hz = np.arange(experiment.samples_per_trial // 2 + 1) / experiment.trajectory.period
    results = {}
    print(f"{'law':7s} " + " ".join(f"{h:>4d} Hz: model / arm" for h in HARMONICS))
    for kind in KINDS:
        model, (arm, ran) = predicted(experiment, kind), measured(experiment, kind, args.trials)
        results[kind] = (model, arm)
        cells = " ".join(f"     {model[h]:6.3f} / {arm[h]:6.3f}" for h in HARMONICS)
        print(f"{kind:7s} {cells}" + (f"   ({ran} trials: stopped early)" if ran < args.trials else ""))
    from matplotlib.figure import Figure
    fig = Figure(figsize=(11, 7))
    axes = fig.subplots(2, 2, sharex=True)
    for ax, kind in zip(axes.flat, KINDS):
        model, arm = results[kind]
        ax.plot(hz[1:61], model[1:61], color="C0", lw=1, label="linear model (plant's arm)")
        ax.plot(hz[1:11], arm[1:11], "o", color="C1", label="the arm, CAN rig model")
        ax.axhline(1.0, color="k", lw=0.8, ls="--")
        ax.set_title(kind)
        ax.set_ylabel("‖e_{k+1}(ω)‖ / ‖e_k(ω)‖")
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("harmonic of the period (Hz)")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("trial-to-trial contraction: the PD loop's linear model against the arm (CAN rig model)")
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"-> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
