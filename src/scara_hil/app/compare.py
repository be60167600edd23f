"""`scara-hil compare`: learning controllers side by side on the same plant, disturbance and
seed — in simulation (the rig model: can or direct) or through the drives (--rig can: the
configuration's bus, unpaced) — each in its own folder (summary.json, its plots), and beside
them what a lab compares them by: comparison.csv (every trial of every controller),
comparison.md (against PD: improvement at trials 10, 25 and the last, trials to 100×, HF
torque, whether anything grows after trial 25), compare.json, and the figures.
"""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..analysis.claims import TARGET_IMPROVEMENT, trials_to
from ..analysis.drawing import Drawing
from ..config import Experiment
from ..config.names import CONTROLLERS
from ..errors import UsageError
from ..trial.columns import METRIC_COLUMNS
from .arguments import command_time, experiment_from
from .output import output_folder

AT_TRIALS = (10, 25)         # and the last: where the table reads each controller
GROWTH = 1.5                 # the last 10 trials' median this far above trials 21–30's: "grows"


def controllers_from(text: str) -> tuple[str, ...]:
    """--controllers pd,learning,ilc-q: known kinds, each once."""
    kinds = tuple(k.strip() for k in text.split(",") if k.strip())
    unknown = [k for k in kinds if k not in CONTROLLERS]
    if unknown or not kinds or len(set(kinds)) != len(kinds):
        raise UsageError(f"--controllers: give distinct kinds among {', '.join(CONTROLLERS)}, got {text!r}")
    return kinds


def compare(experiment: Experiment, kinds: tuple[str, ...], out: Path, *, rig_model: str | None = None,
            rig: str | None = None, progress: bool = False, drawing: Drawing) -> dict[str, dict]:
    """Each controller of `kinds` on the experiment, in out/KIND; then the comparison beside
    them. rig None: simulation with `rig_model` (default the configuration's); "can": through
    the drives. Returns each controller's headline figures (compare.json's "controllers")."""
    summaries, last_errors = {}, {}
    variants = {kind: experiment.with_controller(kind) for kind in kinds}     # every refusal before any run
    for kind in tqdm(kinds, desc="compare", unit="controller", disable=not progress):
        summaries[kind], last_errors[kind] = _one(variants[kind], out / kind, rig_model, rig, drawing)
    figures = _figures(experiment, summaries, last_errors)
    for name, args in figures.items():
        drawing.add(name, out / args[0], *args[1:])
    _write_table(out / "comparison.csv", summaries)
    headline, where = headlines(summaries), _rig_text(experiment, rig_model, rig)
    (out / "compare.json").write_text(json.dumps({"rig": where, "controllers": headline}, indent=1))
    (out / "comparison.md").write_text(report(experiment, headline, where))
    drawing.draw()
    return headline


def _one(experiment: Experiment, out: Path, rig_model: str | None, rig: str | None, drawing: Drawing):
    """(summary, the last trial's error (M, 2) or None) of one controller."""
    m = experiment.samples_per_trial
    if rig is not None:
        from ..log import read_trial, trial_files
        from .run import run_and_report
        summary = run_and_report(experiment, out, rig=rig, pace=False, log=True, figures=drawing)
        if (summary.get("stopped_by") or "").startswith(("interrupt:", "sigterm:")):
            raise KeyboardInterrupt         # the run stopped safely and is logged; the comparison stops too
        files = trial_files(out)
        return summary, (read_trial(files[-1]).values("/error", "e") if files else None)
    from .simulate import run_in_loop, run_one
    if not experiment.controller.compiled:
        return run_in_loop(experiment, out, progress=False, rig=rig_model, drawing=drawing)
    summary, log = run_one(experiment, out, progress=False, rig=rig_model, drawing=drawing)
    return summary, log.error[-m:]


def _figures(experiment: Experiment, summaries: dict, last_errors: dict) -> dict[str, tuple]:
    """The comparison's figures: plot name → (file, its arguments)."""
    t = np.arange(experiment.samples_per_trial) * experiment.sample_period
    errors = {kind: e for kind, e in last_errors.items() if e is not None and len(e) == len(t)}
    figures = {"plot_rms": ("rms_by_trial.png", summaries, "RMS error by trial, each controller"),
               "plot_hf_torque": ("hf_torque_by_trial.png", summaries, experiment.hf_cutoff_hz)}
    if errors:
        def labelled(form: str) -> dict:    # every controller, None where it has no whole trial: each
            return {form.format(kind=kind, trial=len(summaries[kind]["trials"])) if kind in errors else kind:
                    errors.get(kind) for kind in summaries}     # keeps the colour its place gives it
        figures["plot_error_spectrum"] = ("error_spectrum.png", experiment.sample_period,
                                          labelled("{kind} (trial {trial})"),
                                          "error spectrum of each controller's last trial")
        figures["plot_errors"] = ("error_last_trial.png", t, labelled("{kind}, trial {trial}"),
                                  "tracking error q_d − q over each controller's last trial")
    return figures


def _write_table(path: Path, summaries: dict) -> None:
    """Every trial of every controller, one row each, a column per joint."""
    columns = [(name, j) for name, width in METRIC_COLUMNS for j in range(width)]
    header = ["controller", "trial"] + [f"{name}_j{j + 1}" if dict(METRIC_COLUMNS)[name] == 2 else name
                                        for name, j in columns]
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(header)
        for kind, summary in summaries.items():
            for row in summary["trials"]:
                writer.writerow([kind, row["index"]] + [row[name][j] if isinstance(row[name], list) else row[name]
                                                        for name, j in columns])


def headlines(summaries: dict[str, dict]) -> dict[str, dict]:
    """Per controller what the comparison is read by; against PD where PD is among them."""
    pd = summaries.get("pd")
    out = {}
    for kind, summary in summaries.items():
        rows = summary["trials"]
        rms = np.array([r["rms_error_rad"] for r in rows])
        hf = np.array([r["torque_hf_rms_nm"] for r in rows])
        n = len(rows)
        if n == 0:          # stopped in its first trial: its stop is all there is to compare
            out[kind] = {"trials": 0, "stopped_by": summary.get("stopped_by"), "rms_error_rad": {},
                         "torque_hf_rms_nm": {}}
            continue
        at = sorted({t for t in AT_TRIALS if t <= n} | {n})
        entry = {"trials": n, "stopped_by": summary.get("stopped_by"),
                 "rms_error_rad": {t: rms[t - 1].tolist() for t in at},
                 "torque_hf_rms_nm": {t: hf[t - 1].tolist() for t in at},
                 "peak_torque_nm": rows[-1]["peak_torque_nm"], "saturated_samples": rows[-1]["saturated_samples"]}
        if n >= 40:         # medians of ten trials: the floor's trial-to-trial noise is not growth
            early, late = slice(20, 30), slice(n - 10, n)
            entry["grows_after_25"] = bool(np.any(np.median(rms[late], axis=0) > GROWTH * np.median(rms[early], axis=0))
                                           or np.any(np.median(hf[late], axis=0) > GROWTH * np.median(hf[early], axis=0)))
        if pd is not None and pd["trials"]:
            pd_rms = np.array([r["rms_error_rad"] for r in pd["trials"]])
            common = min(n, len(pd_rms))
            ratio = pd_rms[:common] / rms[:common]
            entry["improvement_over_pd"] = {t: ratio[t - 1].tolist() for t in at if t <= common}
            entry["trials_to_100x"] = trials_to(ratio)[1]      # as a sweep's table counts it
        out[kind] = entry
    return out


def report(experiment: Experiment, headline: dict[str, dict], rig: str) -> str:
    """comparison.md: one line per controller."""
    def pair(values, fmt=".3g"):
        return "–" if values is None else ", ".join(format(float(v), fmt) for v in values)

    def times(values):      # whole numbers from 10×; below, a worse-than-PD 0.4 is not "0"
        return "–" if values is None else ", ".join(format(v, ".0f" if v >= 10 else ".2g") for v in map(float, values))
    last = max(1, max(h["trials"] for h in headline.values()))
    at = [t for t in AT_TRIALS if t < last] + [last]
    lines = [f"# Controllers compared: {experiment.source}", "", f"{rig}; {last} trials; the same plant, "
             f"disturbance and seed for each. Improvement = PD's RMS error / the controller's (joint 1, joint 2).", "",
             "| controller | " + " | ".join(f"RMS e at {t} (rad)" for t in at) + " | "
             + " | ".join(f"× PD at {t}" for t in at) + f" | trials to {TARGET_IMPROVEMENT:g}× | HF τ at "
             + " / ".join(str(t) for t in at) + " (N·m) | grows after 25 | stopped by |",
             "|" + "---|" * (5 + 2 * len(at))]
    for kind, h in headline.items():
        better = h.get("improvement_over_pd", {})
        lines.append(f"| {kind} | " + " | ".join(pair(h["rms_error_rad"].get(t)) for t in at) + " | "
                     + " | ".join(times(better.get(t)) for t in at) + " | "
                     + f"{h.get('trials_to_100x') or '–'} | "
                     + " / ".join(pair(h["torque_hf_rms_nm"].get(t), ".2f") for t in at) + " | "
                     + {True: "yes", False: "no", None: "–"}[h.get("grows_after_25")] + " | "
                     + f"{h['stopped_by'] or ''} |")
    lines += ["", "Figures: rms_by_trial.png, hf_torque_by_trial.png, error_spectrum.png, error_last_trial.png; each "
              "controller's folder has its summary.json and plots; comparison.csv has every trial.", ""]
    return "\n".join(lines)


def _rig_text(experiment: Experiment, rig_model: str | None, rig: str | None) -> str:
    if rig is not None:
        return f"through the drives ({experiment.bus.interface}:{experiment.bus.channel}, unpaced)"
    return f"simulation ({rig_model or experiment.rig_model} rig model)"


def command(args, drawing: Drawing) -> int:
    """`scara-hil compare`."""
    experiment = experiment_from(args)
    kinds = controllers_from(args.controllers)
    out = output_folder(args.out, Path("logs/compare"), args.overwrite)
    if args.rig is None:
        headline = compare(experiment, kinds, out, rig_model=args.rig_model, progress=not args.no_progress,
                           drawing=drawing)
    else:
        emulated = experiment.bus.emulator
        if emulated.clock == "realtime" and (emulated.spawn or experiment.bus.interface == "virtual"):
            raise UsageError(f"--rig can runs unpaced: the emulated drives' plant keeps the wall clock "
                             f"(bus.emulator.clock: realtime in {args.config}); give the emulator clock: sync")
        from ..rig import drives_running
        with drives_running(experiment) as experiment:
            headline = compare(experiment, kinds, out, rig=args.rig, progress=not args.no_progress, drawing=drawing)
    print((out / "comparison.md").read_text())
    print(f"{len(headline)} controllers compared in {command_time(args)} -> {out}/")
    return 0
