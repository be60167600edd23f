"""`scara-hil run`: trials through the rig, then summary.json and plots like simulate's."""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ..analysis import plots
from ..analysis.summary import make_summary, trial_rows, write_summary
from ..experiment import Experiment
from ..rig import open_rig
from ..sim import simulate
from .run import run_trials


def run_and_report(experiment: Experiment, out: Path, *, rig: str = "can", pace: bool = True,
                   progress: bool = False) -> dict:
    spec = experiment.controller
    started = time.perf_counter()
    with open_rig(experiment, rig, experiment.trials) as (device, _emulator):
        result = run_trials(experiment, device, experiment.trials, pace=pace, progress=progress)
        identities = getattr(device, "identities", [])
        events = list(getattr(device, "events", []))
    elapsed = time.perf_counter() - started
    metrics = np.array([t.metrics for t in result.trials]).reshape(-1, 9)
    summary = make_summary(spec.kind, spec.lam, experiment.trajectory.period, metrics,
                           config=experiment.source, rig=_rig_name(experiment, rig),
                           wall_time_s=elapsed, robot_time_s=len(metrics) * experiment.trajectory.period,
                           paced=pace, stopped_by=result.stopped_by, realtime=result.realtime,
                           cycles=result.cycles, events=events,
                           drives=[{k: hex(v) for k, v in ident.items()} for ident in identities])
    for row, record in zip(summary["trials"], result.trials):
        row.update(frames_sent=record.counters.get("frames_sent", 0),
                   frames_received=record.counters.get("frames_received", 0),
                   stale_cycles=record.stale_cycles, overruns=record.overruns, timing=record.timing,
                   rss_kib=record.counters.get("rss_kib"),
                   bus_events={k: v for k, v in record.counters.items()
                               if k not in ("frames_sent", "frames_received", "stale_cycles", "rss_kib") and v})
    reference = simulate(experiment, trials=max(1, len(metrics)), record=False).metrics
    summary["simulation_reference"] = trial_rows(reference)[-1]
    summary["exit_code"] = result.fault.exit_code if result.fault else 0
    write_summary(out / "summary.json", summary)
    if len(metrics):
        plots.plot_rms(out / "rms_by_trial.png", {f"{spec.kind} ({rig})": summary,
                                                  "simulation": {"trials": trial_rows(reference)}})
    return summary


def _rig_name(experiment: Experiment, rig: str) -> str:
    bus = experiment.bus
    return f"can ({bus.interface}:{bus.channel})" if rig == "can" else rig
