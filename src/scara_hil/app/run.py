"""`scara-hil run`: trials through the rig, each logged to its own MCAP file, then summary.json
and plots like simulate's.

Each finished trial's figures are appended to trials.jsonl as the trial ends, so a long run
holds nothing per trial in memory and a crash loses no finished trial's figures.
"""
from __future__ import annotations

import contextlib
import json
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from ..analysis.drawing import Drawing, lent
from ..analysis.summary import TRIAL_ROWS, decay_settings, make_summary, read_trial_rows, write_summary
from ..trial.columns import metrics_from_rows, trial_rows
from ..config import config_files
from ..control.controller import gains_for
from ..config import ConfigError, Experiment
from ..log import FrameTap, LogError, RunLog, run_metadata
from ..viz.urdf import experiment_urdf
from ..rig import drives_running, open_rig
from ..sim import simulate
from ..sim.rig_model import drives_model
from ..loop.cycles import run_trials
from ..loop.trials import TrialRecord
from ..errors import NOT_READY, UsageError
from .arguments import experiment_from
from .doctor import diagnose, dry_run
from .output import output_folder

if TYPE_CHECKING:
    from ..log.live import LiveServer

def run_and_report(experiment: Experiment, out: Path, *, rig: str = "can", pace: bool = True,
                   progress: bool = False, log: bool = True, doctor: dict | None = None, park: bool = False,
                   live: LiveServer | None = None, figures: Drawing | None = None) -> dict:
    with lent(figures) as figures:
        # Its workers import matplotlib while the drives start, where no drive outside this
        # process keeps time: unpaced, on the simulation or the drives in lockstep. Beside drives
        # in another process (or a VM's emulated CPUs) they took the CPU the drives' SYNC and
        # heartbeat watchdogs needed, and the drives stopped the run; there, as in a paced run,
        # they start after the trials.
        if not pace and (rig == "direct" or experiment.bus.interface == "virtual"):
            figures.start()
        return _run_and_report(experiment, out, figures, rig=rig, pace=pace, progress=progress, log=log,
                               doctor=doctor, park=park, live=live)


def _run_and_report(experiment: Experiment, out: Path, figures: Drawing, *, rig: str, pace: bool, progress: bool,
                    log: bool, doctor: dict | None, park: bool, live: LiveServer | None) -> dict:
    spec = experiment.controller
    out = Path(out)
    started = time.perf_counter()
    rig_name = _rig_name(experiment, rig)
    if not pace and experiment.bus.sync_source == "host":
        experiment = _unpaced(experiment)
    with contextlib.ExitStack() as stack:
        device, _emulator = stack.enter_context(open_rig(experiment, rig, experiment.trials, echo_own_frames=log))
        gains = gains_for(experiment, device.input_delay)
        run_log = stack.enter_context(_run_log(experiment, out, rig_name, gains, device, live, pace)) if log else None
        if run_log is not None:
            device.record_frames(FrameTap(run_log))
            if doctor and doctor["overridden"]:
                run_log.event("doctor_overridden", "armed although doctor failed", **doctor)
        rows_file = stack.enter_context(_rows_file(out / TRIAL_ROWS))

        kept = 0

        def keep_row(record: TrialRecord) -> None:
            nonlocal kept
            kept += 1
            rows_file.write(json.dumps(_trial_line(kept, record)) + "\n")
            rows_file.flush()
        result = run_trials(experiment, device, experiment.trials, pace=pace, progress=progress,
                            log=run_log, on_trial=keep_row, park=park,
                            say=lambda line: print(f"scara-hil run: {line}", file=sys.stderr, flush=True))
        identities = device.identities()
        events = list(device.events())
        units = [d.scaling for d in getattr(device, "drives", ())]     # as the drives reported them
    rows = read_trial_rows(out / TRIAL_ROWS)
    metrics = metrics_from_rows(rows)
    summary = make_summary(spec.name, spec.lam, experiment.trajectory.period, metrics,
                           config=experiment.source, rig=rig_name, boundary_layer=gains.epsilon,
                           rig_model="direct" if rig == "direct" else "can",     # what simulate models it by
                           learning_filter_hz=spec.learning_filter_hz,
                           learning_decay=decay_settings(gains.decay_after, gains.decay_floor),
                           hf_cutoff_hz=experiment.hf_cutoff_hz, wall_time_s=time.perf_counter() - started,
                           robot_time_s=len(metrics) * experiment.trajectory.period, paced=pace,
                           stopped_by=result.stopped_by, realtime=result.realtime, cycles=result.cycles,
                           events=events, approach=result.approach, park=result.park,
                           drives=[{k: hex(v) for k, v in ident.items()} for ident in identities], doctor=doctor,
                           logs=_log_counts(run_log))
    summary["trials"] = rows
    # what simulate predicts for this run: the same rig modelled between controller and plant (the
    # compiled engine runs the paper's controllers only: none for a user's or a classic law)
    reference = None if not spec.compiled else trial_rows(
        simulate(experiment, trials=max(1, len(metrics)), record=False, rig=_modelled(rig, units)).metrics)
    summary["simulation_reference"] = reference[-1] if reference else None
    summary["exit_code"] = result.fault.exit_status if result.fault else 0
    write_summary(out / "summary.json", summary)
    if len(metrics):
        runs = {f"{spec.name} ({rig})": summary}
        if reference:
            runs[f"simulate ({'direct' if rig == 'direct' else 'can'} model)"] = {"trials": reference}
        figures.add("plot_rms", out / "rms_by_trial.png", runs)
        figures.add("plot_hf_torque", out / "hf_torque_by_trial.png", runs, experiment.hf_cutoff_hz)
        figures.draw()
    return summary


def _run_log(experiment: Experiment, out: Path, rig_name: str, gains, device, live: LiveServer | None,
             paced: bool) -> RunLog:
    """The run's trial logs, each file carrying the run's metadata, configuration files and URDF."""
    metadata = run_metadata(experiment, out.name, rig_name, gains, device.input_delay, paced)
    configs = {path.name: path.read_bytes() for path in config_files(experiment.source)}
    arm = experiment.robot
    return RunLog(out, experiment.samples_per_trial, metadata, configs, planned_trials=experiment.trials,
                  link_lengths=(arm.link1.length, arm.link2.length), robot_description=experiment_urdf(experiment),
                  live=live)


def _log_counts(run_log: RunLog | None) -> dict | None:
    """summary.json's `logs`: what the writer wrote, dropped, and its error if it failed."""
    if run_log is None:
        return None
    return {"trial_files": run_log.trials, "moves": run_log.moves, "messages": run_log.messages,
            "dropped_records": run_log.dropped, "error": run_log.error}


def _trial_line(index: int, record: TrialRecord) -> dict:
    """The trial's row of summary.json, named the same: what a crash leaves in trials.jsonl."""
    counters = record.counters
    [row] = trial_rows(record.metrics[None])
    return {**row, "index": index,
            "frames_sent": counters.get("frames_sent", 0), "frames_received": counters.get("frames_received", 0),
            "stale_cycles": record.stale_cycles, "overruns": record.overruns, "timing": record.timing,
            "rss_kib": counters.get("rss_kib"),
            "bus_events": {k: v for k, v in counters.items()
                           if k not in ("frames_sent", "frames_received", "stale_cycles", "rss_kib") and v}}


def _rows_file(path: Path):
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        return open(path, "w")
    except OSError as exc:
        raise LogError(f"cannot write the run's figures in {path.parent}: {exc.strerror or exc}") from None


def _unpaced(experiment: Experiment) -> Experiment:
    """Unpaced there is no deadline: a cycle waits for its feedback up to half the drives' SYNC
    timeout (the next SYNC still reaches them in time), so the scheduler never turns a slow answer
    into a stale cycle and the same command gives the same figures (emulator on its sync clock)."""
    bus = experiment.bus
    timeout = max(bus.feedback_timeout, experiment.safety.drive_sync_timeout / 2)
    return experiment.with_plant(bus=replace(bus, feedback_timeout=timeout))


def _modelled(rig: str, units: list | None = None):
    """What simulate puts between controller and plant to predict this run: nothing for the
    direct rig; for drives, the units the host read from them where it did (a lab's drives, not
    the emulator values its configuration inherited), else the configuration's."""
    if rig == "direct":
        return "direct"
    return drives_model(units) if units and all(s is not None for s in units) else "can"


def _rig_name(experiment: Experiment, rig: str) -> str:
    bus = experiment.bus
    if rig != "can":
        return rig
    child = f", drives in process {bus.emulator.process_id}" if bus.emulator.process_id else ""
    return f"can ({bus.interface}:{bus.channel}{child})"


def command(args, drawing: Drawing) -> int:
    """`scara-hil run`: on a rig not virtual, doctor's checks first."""
    experiment = experiment_from(args).with_controller(args.controller, args.lam)
    if args.park and experiment.approach.park is None:      # refused before any drive starts
        raise ConfigError(experiment.source, "approach.park", "--park needs the pose to park at (approach: "
                                                              "{park: [q1, q2]}, rad)")
    if args.rig == "direct":
        return _run(args, experiment, drawing)
    emulated = experiment.bus.emulator
    if args.no_pacing and emulated.clock == "realtime" and (emulated.spawn or experiment.bus.interface == "virtual"):
        raise UsageError(f"--no-pacing: the emulated drives' plant keeps the wall clock (bus.emulator.clock: realtime "
                         f"in {args.config}), so an unpaced loop would run the reference ahead of the arm until "
                         f"the tracking limit stops it; run paced, or give the emulator clock: sync")
    with drives_running(experiment) as experiment:     # one child process for doctor and run alike
        bus = experiment.bus
        if bus.emulator.process_id:
            print(f"drives: firmware-sim process {bus.emulator.process_id} on {bus.interface}:{bus.channel} "
                  f"{bus.options}", flush=True)
        return _run(args, experiment, drawing)


def _run(args, experiment: Experiment, drawing: Drawing) -> int:
    out = None if args.dry_run else output_folder(
        args.out, Path("logs") / f"{time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())}-{experiment.controller.kind}",
        args.overwrite)
    doctor = None
    if args.rig == "can" and experiment.bus.interface != "virtual":
        checks = diagnose(experiment)
        failed = [c for c in checks if not c.ok]
        doctor = {"passed": not failed, "overridden": bool(failed and args.override_doctor),
                  "checks": [c.__dict__ for c in checks]}
        if failed and not args.override_doctor:     # one line, the failed check last
            print(f"scara-hil: not arming (`scara-hil doctor {args.config}` explains every check; --override-doctor "
                  f"arms anyway): {len(failed)} of {len(checks)} checks failed, the first {failed[0].name}: "
                  f"{failed[0].detail}", file=sys.stderr)
            return NOT_READY
        if failed:
            print("scara-hil doctor:\n" + "\n".join(c.line() for c in checks), file=sys.stderr)
            print("scara-hil: WARNING: arming although doctor failed (--override-doctor)", file=sys.stderr)
    if args.live is not None and args.no_log:
        raise UsageError("--live serves the log's channels: drop --no-log")
    if args.dry_run:
        changes = dry_run(experiment)
        print("dry run: start-up, units, the approach (planned, not made), Operation Enabled at zero torque "
              "for 1 s, disabled:\n  " + "\n  ".join(changes))
        return 0
    with contextlib.ExitStack() as stack:
        live = None
        if args.live is not None:
            from ..log.live import LiveServer
            from ..viz.layout import LAYOUT_FILE
            live = stack.enter_context(LiveServer(args.live))
            print(f"live: {live.url} (Foxglove: {live.server.app_url()}; layout {LAYOUT_FILE})", flush=True)
        summary = run_and_report(experiment, out, rig=args.rig, pace=not args.no_pacing,
                                 progress=not args.no_progress, log=not args.no_log, doctor=doctor, park=args.park,
                                 live=live, figures=drawing)
    trials = summary["trials"]
    if trials:
        last, ref = trials[-1], summary["simulation_reference"]
        predicted = f"{ref['rms_error_rad'][0]:.3g}, {ref['rms_error_rad'][1]:.3g}" if ref else "none for this controller"
        done = (f"{len(trials)} trials" if not summary["stopped_by"] else
                f"only {len(trials)} of {experiment.trials} trials before the stop below")
        print(f"{summary['controller']} over {summary['rig']}: {done}; last trial RMS error "
              f"{last['rms_error_rad'][0]:.3g}, {last['rms_error_rad'][1]:.3g} rad (simulation: {predicted}); frames sent "
              f"{sum(t['frames_sent'] for t in trials)}, received {sum(t['frames_received'] for t in trials)}, "
              f"stale cycles {sum(t['stale_cycles'] for t in trials)} -> {out}/summary.json")
    if (summary.get("park") or {}).get("skipped"):
        print(f"scara-hil run: no park: {summary['park']['skipped']}", file=sys.stderr)
    if summary["stopped_by"]:
        print(f"scara-hil: run stopped safely (zero torque, quick stop, drives disabled) after "
              f"{summary['cycles']} cycles: {summary['stopped_by']}", file=sys.stderr)
        return summary["exit_code"]
    return 0
