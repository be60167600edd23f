"""`scara-hil replay`: a run's figures recomputed from its trial logs alone.

The figures come from the logged cycles through the same functions the run used
(trial_metrics, TrialTiming), so a replay reproduces the run's summary.json exactly; a file cut
by a crash yields the cycles up to its last flush, reported as a partial trial with what was
lost, counted against the trial's samples (its metadata) and the cycles the run ran (the file's
own summary, else the run's summary.json). A trial without a cycle is no result: it is marked,
never given figures, and a replay with no cycle at all is a LogError. One trial is held in
memory at a time (the first and last are kept for their plots).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..log import LogError, TrialLog, read_trial, run_paths
from ..log.reader import segment_of
from ..log.files import MOVES
from ..trial.timing import TrialTiming
from .drawing import TRACKING_PLOT, Drawing, lent
from ..trial.metrics import trial_metrics
from ..trial.columns import N_METRICS, metrics_array, trial_rows
from ..trial.spectrum import first_hf_bin
from .summary import decay_settings, make_summary, write_summary

DEFAULT_HF_CUTOFF_HZ = 20.0      # logs written before the figure existed carry no cutoff


@dataclass
class TrialArrays:
    """What a trial plot needs: time within the trial, error, torque command and τ_o per cycle,
    and the reference and measured positions (rad)."""
    trial: int
    t: np.ndarray
    error: np.ndarray
    torque: np.ndarray
    tau_o: np.ndarray
    sample_period: float
    reference: np.ndarray
    position: np.ndarray


@dataclass
class Replay:
    summary: dict
    first: TrialArrays | None = None
    last: TrialArrays | None = None
    notes: list[str] = field(default_factory=list)      # recovered files, damage, partial trials


def move_of(path: Path) -> TrialLog | None:
    """The log of `path` when it is one move's file (approach.mcap, park.mcap): not a trial."""
    path = Path(path)
    return read_trial(path) if path.is_file() and segment_of(path) in MOVES else None


@dataclass
class _FileReplay:
    """What replay keeps of one trial file: its figures, not its log."""
    metadata: dict
    note: str | None = None
    complete: tuple | None = None       # (metrics, figures, TrialArrays)
    partial: dict | None = None         # the partial trial's row


def _replay_file(job: tuple[Path, dict | None]) -> _FileReplay:
    file, run = job
    log = read_trial(file)
    out = _FileReplay(log.metadata)
    if not log.finished:
        out.note = _recovery_note(log, _cycles_ran(log, run))
    elif not log.complete:
        out.note = _partial_note(log, run)
    if log.complete:
        out.complete = (*trial_figures(log), _arrays(log))
    elif log.cycles:
        metrics, figures = trial_figures(log)
        out.partial = {**trial_rows(metrics[None])[0], **figures, **_recovered(log)}
    else:                                # no cycle: no figures (zeros would read as a result)
        out.partial = {"index": log.trial, "cycles": 0, **_recovered(log)}
    return out


def replay(path: Path, *, progress: bool = False, workers: Drawing | None = None) -> Replay:
    """Figures of every trial under `path` (a trial file or a run folder). workers: the files
    are read by those processes, one each at a time (Drawing.map), in order."""
    paths = run_paths(path)
    run = _run_summary(path)
    complete_metrics, rows, partial, notes = [], [], [], []
    first = last = None
    metadata = None
    files = (workers or Drawing()).map(_replay_file, [(file, run) for file in paths])
    for done in tqdm(files, total=len(paths), desc=f"replay {Path(path).name}", unit="trial", disable=not progress,
                     leave=False):
        metadata = metadata or done.metadata
        if done.note:
            notes.append(done.note)
        if done.complete:
            metrics, figures, arrays = done.complete
            complete_metrics.append(metrics)
            rows.append(figures)
            first = arrays if first is None else first
            last = arrays
        else:
            partial.append(done.partial)
    if not rows and not any(t["cycles"] for t in partial):
        raise LogError(f"{path}: nothing to replay: not one cycle in its trial logs ("
                       + "; ".join(f"{t['file']}: {_why_empty(t)}" for t in partial) + ")")
    period = float(metadata["trajectory_period"])
    gains = json.loads(metadata.get("gains", "{}"))
    metrics = metrics_array(complete_metrics)
    summary = make_summary(metadata["controller"], float(metadata["lambda"]), period, metrics,
                           rig=metadata["rig"], config=metadata["config"], run_id=metadata["run_id"],
                           git_revision=metadata["git_revision"], replayed_from=str(path),
                           robot_time_s=len(metrics) * period, hf_cutoff_hz=hf_cutoff(metadata),
                           boundary_layer=gains.get("epsilon"), learning_filter_hz=float(metadata.get("learning_filter_hz", 0.0)),
                           learning_decay=decay_settings(gains.get("decay_after", 0), gains.get("decay_floor", 1.0)))
    for row, figures in zip(summary["trials"], rows):
        row.update(figures)
    summary["partial_trials"] = partial
    summary["notes"] = notes
    return Replay(summary, first, last, notes)


def trial_figures(log: TrialLog) -> tuple[np.ndarray, dict]:
    """(metrics row, per-trial extras of run's summary.json) from one trial's log."""
    error = log.values("/error", "e").reshape(-1, 2)
    z = log.values("/error", "z").reshape(-1, 2)
    torque = log.values("/torque", "command").reshape(-1, 2)
    tau_o = log.values("/torque", "tau_o").reshape(-1, 2)
    saturated = log.values("/torque", "saturated").astype(bool)
    stale = log.values("/joint_state", "stale").astype(bool)
    hf_bin = first_hf_bin(hf_cutoff(log.metadata), log.samples_per_trial, float(log.metadata["sample_period"]))
    metrics = trial_metrics(error, z, torque, saturated, tau_o, hf_bin) if len(error) else np.zeros(N_METRICS)
    # an unpaced run's cycles had no deadline, and none was an overrun (a log from before the key: paced)
    timing = TrialTiming(max(1, len(log.messages["/timing"])), float(log.metadata["sample_period"]),
                         deadlines=log.metadata.get("paced", "true") == "true")
    for m in log.messages["/timing"]:
        timing.record(m["latency_us"] / 1e6, m["interval_us"] / 1e6,
                      (m["exchange_us"] / 1e6, m["control_us"] / 1e6, m["checks_us"] / 1e6, m["log_us"] / 1e6),
                      m["slack_us"] / 1e6)
    frames = log.messages.get("/can", [])
    summary = timing.summary()
    return metrics, {"index": log.trial, "cycles": log.cycles, "stale_cycles": int(stale.sum()),
                     "overruns": summary["overruns"],
                     "frames_sent": sum(f["direction"] == "tx" for f in frames),
                     "frames_received": sum(f["direction"] == "rx" for f in frames),
                     "events": [e for e in log.messages.get("/events", []) if e["kind"] not in ("armed", "disarmed")],
                     "timing": summary}


def hf_cutoff(metadata: dict) -> float:
    return float(metadata.get("hf_cutoff_hz", DEFAULT_HF_CUTOFF_HZ))


def write_report(result: Replay, out: Path, label: str, drawing: Drawing | None = None) -> None:
    """summary.json and the plots: reference against measured position over the first and last
    trial (position_tracking.png), error and torque over them, the last
    trial's torque spectrum, RMS error, max |z| and HF torque by trial, and the loop's latency
    tail by trial. drawing: one started early (its workers import matplotlib meanwhile)."""
    out.mkdir(parents=True, exist_ok=True)
    write_summary(out / "summary.json", result.summary)
    with lent(drawing) as figures:
        _report_figures(result, out, label, figures)
        figures.draw()


def _report_figures(result: Replay, out: Path, label: str, figures: Drawing) -> None:
    for arrays in {id(a): a for a in (result.first, result.last) if a is not None}.values():
        figures.add("plot_trial", out / f"trial_{arrays.trial:03d}.png", arrays.t, arrays.error, arrays.torque,
                    f"{label}: trial {arrays.trial} (replayed)")
    shown = {f"trial {a.trial}": (a.t, a.reference, a.position) for a in (result.first, result.last) if a is not None}
    if shown:
        figures.add("plot_tracking", out / TRACKING_PLOT, shown,
                    f"{label}: reference and measured position (replayed)")
    last = result.last
    if last is not None:
        figures.add("plot_spectrum", out / f"spectrum_trial_{last.trial:03d}.png", last.sample_period,
                    last.torque, last.tau_o, result.summary["hf_cutoff_hz"],
                    f"{label}: torque spectrum, trial {last.trial}")
    if result.summary["trials"]:
        figures.add("plot_rms", out / "rms_by_trial.png", {label: result.summary})
        figures.add("plot_hf_torque", out / "hf_torque_by_trial.png", {label: result.summary},
                    result.summary["hf_cutoff_hz"])
        figures.add("plot_envelope", out / "max_z_by_trial.png", {label: result.summary}, 1.0)
        figures.add("plot_timing", out / "timing_by_trial.png", {label: result.summary})


def compare(a: Replay, b: Replay, labels: tuple[str, str], out: Path | None) -> list[str]:
    """Two runs side by side: the last trial's figures, their ratio, and overlaid plots."""
    lines = [f"{'':28s}{labels[0]:>18s}{labels[1]:>18s}{'B/A':>8s}"]

    def row(name, va, vb, fmt="{:.3g}"):
        ratio = f"{vb / va:.2f}" if va else "-"
        lines.append(f"{name:28s}{fmt.format(va):>18s}{fmt.format(vb):>18s}{ratio:>8s}")
    sa, sb = a.summary, b.summary
    row("trials", len(sa["trials"]), len(sb["trials"]), "{:d}")
    if sa["trials"] and sb["trials"]:
        la, lb = sa["trials"][-1], sb["trials"][-1]
        for j in range(2):
            row(f"last trial RMS e{j + 1} (rad)", la["rms_error_rad"][j], lb["rms_error_rad"][j])
            row(f"last trial max |z{j + 1}| (rad/s)", la["max_abs_z"][j], lb["max_abs_z"][j])
            row(f"last trial peak τ{j + 1} (N·m)", la["peak_torque_nm"][j], lb["peak_torque_nm"][j])
        row("overruns (all trials)", sum(t["overruns"] for t in sa["trials"]),
            sum(t["overruns"] for t in sb["trials"]), "{:d}")
        row("stale cycles (all trials)", sum(t["stale_cycles"] for t in sa["trials"]),
            sum(t["stale_cycles"] for t in sb["trials"]), "{:d}")
    if out is not None and sa["trials"] and sb["trials"]:
        out.mkdir(parents=True, exist_ok=True)
        runs = {labels[0]: sa, labels[1]: sb}
        with Drawing() as figures:
            figures.add("plot_rms", out / "compare_rms_by_trial.png", runs, "RMS error by trial: A vs B")
            figures.add("plot_timing", out / "compare_timing_by_trial.png", runs)
            figures.draw()
        (out / "compare.txt").write_text("\n".join(lines) + "\n")
    return lines


# the table's columns: heading, width, unit (the row under the headings)
TABLE_COLUMNS = (("trial", 5, ""), ("cycles", 6, ""), ("RMS e1", 9, "rad"), ("RMS e2", 9, "rad"),
                 ("max|e|", 9, "rad"), ("max|z|", 9, "rad/s"), ("peak τ1", 8, "N·m"), ("peak τ2", 8, "N·m"),
                 ("sat", 6, "cycles"), ("overrun", 7, "cycles"), ("stale", 6, "cycles"))


def table(summary: dict, limit: int = 12) -> list[str]:
    """The per-trial figures as text under their headings and units; long runs show their first
    and last trials. A partial trial says so and how many cycles it has; a trial without a cycle
    has no figures, only why."""
    lines = [" ".join(f"{name:>{width}s}" for name, width, _ in TABLE_COLUMNS),
             " ".join(f"{unit:>{width}s}" for _, width, unit in TABLE_COLUMNS).rstrip()]
    partial = {id(t) for t in summary.get("partial_trials", [])}
    trials = summary["trials"] + summary.get("partial_trials", [])
    shown = trials if len(trials) <= limit else trials[:limit // 2] + [None] + trials[-limit // 2:]
    for t in shown:
        if t is None:
            lines.append(f"{'…':>5s} ({len(trials) - limit} more in summary.json)")
        elif not t["cycles"]:
            lines.append(f"{t['index']:5d} {0:6d}  no cycle ({t.get('file', 'its log')}: {_why_empty(t)}): "
                         f"not a result")
        else:
            mark = (f"  partial: {t['cycles']} of {t['expected_cycles']} cycles" if "expected_cycles" in t
                    else "  partial") if id(t) in partial else ""
            lines.append(f"{t['index']:5d} {t['cycles']:6d} {t['rms_error_rad'][0]:9.3g} {t['rms_error_rad'][1]:9.3g} "
                         f"{max(t['max_error_rad']):9.3g} {max(t['max_abs_z']):9.3g} {t['peak_torque_nm'][0]:8.3g} "
                         f"{t['peak_torque_nm'][1]:8.3g} {t['saturated_samples']:6d} {t['overruns']:7d} "
                         f"{t['stale_cycles']:6d}{mark}")
    complete = summary["trials"]
    if len(complete) >= 2:
        r0, r1 = np.array(complete[0]["rms_error_rad"]), np.array(complete[-1]["rms_error_rad"])
        lines.append(f"convergence: RMS error {_change(r0[0], r1[0])} (joint 1) and {_change(r0[1], r1[1])} "
                     f"(joint 2) from trial {complete[0]['index']} to trial {complete[-1]['index']}")
    return lines


def _change(before: float, after: float) -> str:
    """'fell 1.4×', 'fell 2709×', 'rose 2.0×': two significant digits below 10, whole numbers above."""
    ratio = before / after if after else float("inf")
    word, factor = ("fell", ratio) if ratio >= 1 else ("rose", 1 / ratio)
    return f"{word} {factor:.2g}×" if factor < 10 else f"{word} {factor:.0f}×"


def _arrays(log: TrialLog) -> TrialArrays:
    m, period = log.samples_per_trial, float(log.metadata["sample_period"])
    cycles = log.values("/error", "cycle")
    return TrialArrays(log.trial, (cycles % m) * period, log.values("/error", "e").reshape(-1, 2),
                       log.values("/torque", "command").reshape(-1, 2), log.values("/torque", "tau_o").reshape(-1, 2),
                       period, log.values("/reference", "q_d").reshape(-1, 2),
                       log.values("/joint_state", "q").reshape(-1, 2))


def _run_summary(path: Path) -> dict | None:
    """The run's own summary.json beside the logs (not a replay's): how many cycles it ran, why it stopped."""
    folder = Path(path) if Path(path).is_dir() else Path(path).parent
    try:
        summary = json.loads((folder / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    return summary if isinstance(summary, dict) and "cycles" in summary and "replayed_from" not in summary else None


def _cycles_ran(log: TrialLog, run: dict | None) -> int | None:
    """The cycles of this trial the run ran: the damaged file's own count, else the run's
    summary.json; None when neither survives (a crash leaves no summary)."""
    if log.written is not None:
        return log.written
    if run is None:
        return None
    m = log.samples_per_trial
    return max(0, min(m, int(run["cycles"]) - (log.trial - 1) * m))


def _recovered(log: TrialLog) -> dict:
    """What a partial trial's row says of its file, beside its figures."""
    return {"expected_cycles": log.samples_per_trial, "file": log.path.name, "damage": log.damage}


def _cycles(n: int, period: float) -> str:
    return f"{n} cycle{'' if n == 1 else 's'} ({n * period:.2f} s)"


def _verdict(log: TrialLog) -> str:
    if not log.cycles:
        return "no cycle: not a result"
    return "" if log.complete else "a partial trial: not among the trials' figures"


def _recovery_note(log: TrialLog, ran: int | None) -> str:
    """What an unfinished or damaged file gave and what it lost, counted against the trial's
    samples and, when known, the cycles the run ran (the rest never ran: not lost)."""
    m, period, cycles = log.samples_per_trial, log.sample_period, log.cycles
    frames = len(log.messages.get("/can", []))
    unfinished = log.path.name.endswith(".part")
    why = "; ".join(filter(None, (log.damage, "the run ended while writing it" if unfinished else None)))
    kind = "an unfinished file" if unfinished else "a damaged file"
    text = f"{log.path.name}: recovered {cycles} of {m} cycles and {frames} CAN frames from {kind} ({why}); "
    if ran is not None:
        lost = max(0, ran - cycles)
        text += f"{_cycles(lost, period)} lost" if lost else "nothing lost"
        if ran < m:
            text += f" (the run stopped after {ran} cycles of this trial: the other {m - ran} never ran)"
    elif unfinished:
        text += (f"{_cycles(m - cycles, period)} of the trial not in it "
                 f"(lost after its last flush, or never run)") if cycles < m else "nothing lost"
    else:
        text += f"{_cycles(m - cycles, period)} lost" if cycles < m else "nothing lost"
    verdict = _verdict(log)
    return text + (f"; {verdict}" if verdict else "")


def _partial_note(log: TrialLog, run: dict | None) -> str:
    """A finished file with fewer cycles than a trial: the run stopped in it."""
    stopped = f"; the run stopped: {run['stopped_by']}" if run and run.get("stopped_by") else ""
    return f"trial {log.trial}: {log.cycles} of {log.samples_per_trial} cycles ({_verdict(log)}{stopped})"


def _why_empty(row: dict) -> str:
    if row.get("damage"):
        return f"damaged before its first cycle, {row['damage']}"
    return "the run stopped before its first cycle"
