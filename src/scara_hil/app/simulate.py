"""`scara-hil experiment`: every run of the configuration, the paper's figures, and a report."""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..config import Experiment
from ..control.controller import learning_decay
from ..sim import simulate
from ..analysis import claims
from ..analysis.drawing import TRACKING_PLOT, Drawing, lent
from ..config import ConfigError
from ..errors import RIG
from ..analysis.summary import decay_settings, make_summary, write_summary
from .arguments import command_time, experiment_from
from .output import output_folder


def run_in_loop(experiment: Experiment, out: Path, *, progress: bool, rig: str | None = None,
                drawing: Drawing | None = None, label: str | None = None) -> tuple[dict, np.ndarray | None]:
    """A controller with no compiled form (a user's class, a classic learning law) runs through
    the loop on the direct device, unpaced, with the same rig model between it and the plant as
    the engine would put there (rig: default the configuration's), and gets simulate's
    summary.json and by-trial plots; returns the summary and the last trial's error (M, 2)."""
    from ..sim.through_loop import through_loop      # the loop: only for these controllers
    spec = experiment.controller
    started = time.perf_counter()
    simulation = through_loop(experiment, rig, progress=progress)
    elapsed = time.perf_counter() - started
    metrics, rig = simulation.metrics, simulation.rig_model
    summary = make_summary(spec.name, spec.lam, experiment.trajectory.period, metrics, config=experiment.source,
                           rig=f"simulation ({rig} model, through the loop)", rig_model=rig,
                           hf_cutoff_hz=experiment.hf_cutoff_hz, wall_time_s=elapsed,
                           robot_time_s=len(metrics) * experiment.trajectory.period,
                           stopped_by=simulation.fault.stopped_by if simulation.fault else None)
    write_summary(out / "summary.json", summary)
    name = label or spec.name
    with lent(drawing) as figures:
        figures.add("plot_rms", out / "rms_by_trial.png", {name: summary})
        figures.add("plot_hf_torque", out / "hf_torque_by_trial.png", {name: summary}, experiment.hf_cutoff_hz)
        if drawing is None:
            figures.draw()
    return summary, simulation.errors[-1] if simulation.errors else None


def run_one(experiment: Experiment, out: Path, *, progress: bool, label: str | None = None,
            plot_trials: tuple[int, ...] = (), rig: str | None = None, drawing: Drawing | None = None):
    """Simulate one controller, write DIR/summary.json and its plots; return (summary, log).

    Error-over-time plots are drawn for plot_trials, and always for the first and last trial.
    rig: the rig modelled between controller and plant (default: the configuration's).
    drawing: the figures join it (the caller draws them with others); else drawn here.
    """
    spec = experiment.controller
    if not spec.compiled:
        return run_in_loop(experiment, out, progress=progress, rig=rig, drawing=drawing, label=label)[0], None
    simulate(experiment, 1, rig=rig)         # compiles (or loads) the kernels: not the run's wall time
    started = time.perf_counter()
    result = simulate(experiment, progress=progress, rig=rig)
    elapsed = time.perf_counter() - started
    trials = len(result.metrics)
    summary = make_summary(spec.kind, spec.lam, experiment.trajectory.period, result.metrics,
                           boundary_layer=result.boundary_layer, learning_filter_hz=spec.learning_filter_hz,
                           learning_decay=decay_settings(*learning_decay(spec)),
                           config=experiment.source,
                           rig=f"simulation ({result.rig_model} model)", rig_model=result.rig_model,
                           hf_cutoff_hz=experiment.hf_cutoff_hz, wall_time_s=elapsed,
                           robot_time_s=trials * experiment.trajectory.period)
    write_summary(out / "summary.json", summary)
    m = experiment.samples_per_trial
    figures = drawing or Drawing()
    for trial in sorted({1, trials, *plot_trials}):
        s = slice((trial - 1) * m, trial * m)
        figures.add("plot_trial", out / f"trial_{trial:03d}.png", result.log.t[s], result.log.error[s],
                    result.log.torques[s, 4], f"{label or spec.kind}: trial {trial}")
    within = np.arange(m) * experiment.sample_period        # the plant's true q: simulation has no encoder
    figures.add("plot_tracking", out / TRACKING_PLOT,
                {f"trial {k}": (within, result.log.desired[(k - 1) * m:k * m, 0],
                                result.log.state[(k - 1) * m:k * m, :2]) for k in sorted({1, trials})},
                f"{label or spec.kind}: reference and measured position")
    figures.add("plot_rms", out / "rms_by_trial.png", {label or spec.kind: summary})
    figures.add("plot_hf_torque", out / "hf_torque_by_trial.png", {label or spec.kind: summary},
                experiment.hf_cutoff_hz)
    if drawing is None:
        with figures:
            figures.draw()
    return summary, result.log


def run_experiment(experiment: Experiment, out: Path, *, progress: bool = True,
                   drawing: Drawing | None = None) -> dict[str, dict]:
    with lent(drawing) as figures:
        figures.start()                     # its workers import matplotlib while the runs compute
        return _experiment(experiment, out, figures, progress)


def _experiment(experiment: Experiment, out: Path, drawing: Drawing, progress: bool) -> dict[str, dict]:
    summaries, logs = {}, {}
    for run in tqdm(experiment.runs, desc="experiment", unit="run", disable=not progress):
        variant = experiment.for_run(run)
        summaries[run.name], logs[run.name] = run_one(variant, out / run.name, progress=progress,
                                                      label=run.name, drawing=drawing)
    _paper_figures(experiment, out, summaries, logs, drawing)
    drawing.draw()
    (out / "report.md").write_text(report_text(experiment, summaries))
    return summaries


def _paper_figures(experiment: Experiment, out: Path, summaries: dict, logs: dict, drawing: Drawing) -> None:
    m, trials = experiment.samples_per_trial, experiment.trials
    by_kind = {s["controller"]: name for name, s in summaries.items() if s["lambda"] == 0}

    def trial_figure(filename, name, trial, title):
        log = logs[name]
        s = slice((trial - 1) * m, trial * m)
        drawing.add("plot_trial", out / filename, log.t[s], log.error[s], log.torques[s, 4], title)

    if "pd" in by_kind:
        trial_figure("figure4_pd.png", by_kind["pd"], trials, f"Figure 4: PD controller, trial {trials}")
    if "learning" in by_kind:
        trial_figure("figure5_learning_trial1.png", by_kind["learning"], 1,
                     "Figure 5: learning controller, trial 1 (β = 0.6, λ = 0)")
        trial_figure(f"figure6_learning_trial{trials}.png", by_kind["learning"], trials,
                     f"Figure 6: learning controller, trial {trials}")
    drawing.add("plot_rms", out / "rms_by_trial.png", summaries, "RMS error by trial, every run")
    lam_runs = {n: s for n, s in summaries.items() if s["controller"] == "learning"}
    if any(s["lambda"] > 0 for s in lam_runs.values()):
        drawing.add("plot_envelope", out / "figure7_lambda.png",
                            {f"{n} (λ = {s['lambda']:.4f})": s for n, s in lam_runs.items()},
                            experiment.trajectory.period)


def _gains_text(decay: dict | None) -> str:
    if decay is None:
        return "constant"
    after = decay["after_trials"]
    return f"{after}/n after trial {after}, ≥ {decay['floor']:.0%}"


def report_text(experiment: Experiment, summaries: dict[str, dict]) -> str:
    period = experiment.trajectory.period
    lines = [f"# Paper experiment: {experiment.source}", "",
             f"{experiment.trials} trials of {period:g} s at {1 / experiment.sample_period:g} Hz, "
             f"{experiment.trajectory.description}.", "",
             f"simulate models the {experiment.rig_model} rig; HF τ = RMS of the commanded torque above "
             f"{experiment.hf_cutoff_hz:g} Hz (τ_o: the learned feedforward's part).", "",
             "| run | controller | λ | α | ε | learning gains | RMS e trial 1 (rad) | RMS e last (rad) | "
             "max abs z last | peak τ last (N·m) | HF τ last (N·m) | HF τ_o last (N·m) | wall time (s) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, s in summaries.items():
        first, last = s["trials"][0], s["trials"][-1]
        lines.append(f"| {name} | {s['controller']} | {s['lambda']:.4f} | {s['alpha']:.3f} | "
                     f"{_number(s.get('boundary_layer'))} | {_gains_text(s.get('learning_decay'))} | "
                     f"{_pair(first['rms_error_rad'])} | {_pair(last['rms_error_rad'])} | "
                     f"{_pair(last['max_abs_z'])} | {_pair(last['peak_torque_nm'], '.1f')} | "
                     f"{_pair(last['torque_hf_rms_nm'])} | {_pair(last['tau_o_hf_rms_nm'])} | "
                     f"{s['wall_time_s']:.3f} |")
    pd = next((s for s in summaries.values() if s["controller"] == "pd"), None)
    lines += ["", "## Claims", ""]
    if pd is not None:
        f = claims.flatness(pd)
        lines.append(f"- PD error flat across trials 2..{experiment.trials}: spread {_pair(100 * f, '.2f')} % of the mean")
        for name, s in summaries.items():
            if s["controller"] != "pd" and s["lambda"] == 0:
                line = (f"- {name}: RMS error at trial {experiment.trials} is "
                        f"{_pair(claims.improvement(pd, s), '.0f')}× below PD (joint 1, joint 2)")
                if experiment.trials >= 15:
                    line += (f"; last 5 trials / previous 5: {_pair(claims.trend(s), '.2f')}; last 5 of "
                             f"the last 15 / first 5 of them: {_pair(claims.rise_over(s), '.2f')}")
                lines.append(line)
    for name, s in summaries.items():
        if s["lambda"] > 0:
            margin = claims.envelope_margin(s, period)
            lines.append(f"- {name} (α = {s['alpha']:.2f}): max |z| {'inside' if margin >= 1 else 'OUTSIDE'} "
                         f"the e^(−λt) envelope (smallest envelope / max|z| = {margin:.2f})")
    lines += ["", "Figures: figure4_pd.png, figure5_learning_trial1.png, "
              f"figure6_learning_trial{experiment.trials}.png, figure7_lambda.png, rms_by_trial.png; "
              "each run's folder has its summary.json and plots.", ""]
    return "\n".join(lines)


def _number(value) -> str:
    """A figure a run may not have (a classic learning law has no boundary layer): "–" then."""
    return "–" if value is None else f"{value:.3g}"


def _pair(values, fmt: str = ".3g") -> str:
    return ", ".join(format(float(v), fmt) for v in np.asarray(values))


def simulate_command(args, drawing: Drawing) -> int:
    """`scara-hil simulate`."""
    experiment = experiment_from(args).with_controller(args.controller, args.lam, args.boundary_layer)
    spec = experiment.controller
    bad = [k for k in args.plot_trial if not 1 <= k <= experiment.trials]
    if bad:
        raise ConfigError(str(args.config), "trials", f"--plot-trial {bad[0]} is outside 1..{experiment.trials}")
    out = output_folder(args.out, Path("logs/simulate") / spec.name.rpartition(":")[2], args.overwrite)
    summary, _ = run_one(experiment, out, progress=not args.no_progress, plot_trials=tuple(args.plot_trial),
                         rig=args.rig_model, drawing=drawing)
    drawing.draw()
    trials = summary["trials"]
    if trials:
        last = trials[-1]
        print(f"{spec.name}, λ = {spec.lam:g}, {summary['rig_model']} rig model: {len(trials)} trials "
              f"({summary['robot_time_s']:g} s of robot time) simulated in {summary['wall_time_s']:.3f} s "
              f"({summary['robot_time_s'] / summary['wall_time_s']:.0f}× real time), {command_time(args)} for the "
              f"command; last trial RMS error {last['rms_error_rad'][0]:.3g}, {last['rms_error_rad'][1]:.3g} rad, "
              f"torque above {experiment.hf_cutoff_hz:g} Hz {last['torque_hf_rms_nm'][0]:.3g}, "
              f"{last['torque_hf_rms_nm'][1]:.3g} N·m -> {out}/summary.json")
    if summary.get("stopped_by"):       # through the loop, its limits stop a simulation as they stop a run
        print(f"scara-hil: {spec.name} stopped after {len(trials)} whole trials: {summary['stopped_by']} "
              f"-> {out}/summary.json", file=sys.stderr)
        return RIG
    return 0


def experiment_command(args, drawing: Drawing) -> int:
    """`scara-hil experiment`."""
    experiment = experiment_from(args)
    out = output_folder(args.out, Path("logs/paper"), args.overwrite)
    run_experiment(experiment, out, progress=not args.no_progress, drawing=drawing)
    print((out / "report.md").read_text())
    print(f"wrote {out}/")
    return 0
