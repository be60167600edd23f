"""A run as pandas tables, for notebooks: a DataFrame per log channel with named columns, and
the trials table with named figures.

Columns are named for what they hold: a joint pair `q` becomes `q_j1`, `q_j2`; the paper's
θ̂ becomes `theta_hat_1` … `theta_hat_10`. Every channel table starts with `segment`
("approach", "trial", "park"), `trial` (<NA> outside the trials), `cycle` (samples since the
run's start), `time_s` (cycle × sample period: the robot's time, negative during the approach)
and `log_time` (the wall clock, UTC).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ..log.reader import TrialLog, read_trial, trial_files
from ..log.writer import LogError
from ..sim.engine import METRIC_COLUMNS
from .summary import TRIAL_ROWS, read_trial_rows

PAIRS = {name for name, width in METRIC_COLUMNS if width == 2}
MOVES = ("approach", "park")


@dataclass
class Run:
    """What load_run found in a run folder; `run.torque` is `run.channels["torque"]`."""
    path: Path
    trials: pd.DataFrame                     # one row per trial, indexed by trial number
    channels: dict[str, pd.DataFrame] = field(default_factory=dict)    # "joint_state", "torque", …
    summary: dict | None = None              # summary.json, when the run finished
    metadata: dict[str, str] = field(default_factory=dict)             # the first log's metadata

    def __getattr__(self, name: str) -> pd.DataFrame:
        channels = self.__dict__.get("channels", {})
        if name in channels:
            return channels[name]
        raise AttributeError(f"{name!r}: not a channel of this run (it has {', '.join(channels) or 'none'})")

    @property
    def sample_period(self) -> float:
        return float(self.metadata["sample_period"])

    def trial(self, number: int, channel: str) -> pd.DataFrame:
        """One trial's rows of a channel, its time restarting at 0."""
        table = self.channels[channel]
        rows = table[table["trial"] == number]
        if rows.empty:
            raise KeyError(f"trial {number}: not in this run (trials {self.trials.index.min()}–{self.trials.index.max()})")
        return rows.assign(time_s=rows["time_s"] - rows["time_s"].iloc[0])


def load_run(path: str | Path) -> Run:
    """A run folder of `scara-hil run` (its MCAP logs, summary.json or, after a crash,
    trials.jsonl), a folder of `scara-hil simulate` (summary.json only), or one trial's .mcap."""
    path = Path(path)
    if not path.exists():
        raise LogError(f"{path}: no such file or folder")
    folder = path.parent if path.is_file() else path
    logs = [read_trial(p) for p in _log_files(path)]
    summary = _read_json(folder / "summary.json")
    if summary is not None:
        rows = summary["trials"]
    elif (folder / TRIAL_ROWS).is_file():
        rows = read_trial_rows(folder / TRIAL_ROWS)
    else:
        rows = []
    if not logs and summary is None and not rows:
        raise LogError(f"{folder}: neither trial logs nor summary.json nor {TRIAL_ROWS}: not a run folder")
    return Run(folder, trials_table(rows), channel_tables(logs), summary, logs[0].metadata if logs else {})


def trials_table(rows: list[dict]) -> pd.DataFrame:
    """The trials as rows, their figures as columns (`rms_error_rad_j1`, `latency_us_p99`, …)."""
    table = pd.DataFrame([_flat_row(row) for row in rows])
    if table.empty:
        return pd.DataFrame(index=pd.Index([], name="trial"))
    return table.rename(columns={"index": "trial"}).set_index("trial")


def channel_tables(logs: list[TrialLog]) -> dict[str, pd.DataFrame]:
    """One DataFrame per channel over the given logs, in the order given."""
    topics = dict.fromkeys(topic for log in logs for topic in log.messages)
    return {topic.strip("/"): _channel(logs, topic) for topic in topics}


def _channel(logs: list[TrialLog], topic: str) -> pd.DataFrame:
    messages = [m for log in logs for m in log.messages.get(topic, [])]
    segment = np.concatenate([np.full(len(log.messages.get(topic, [])), _segment(log)) for log in logs])
    trial = pd.array([log.trial if _segment(log) == "trial" else pd.NA
                      for log in logs for _ in log.messages.get(topic, [])], dtype="Int64")
    log_time = np.concatenate([np.asarray(log.log_times.get(topic, []), dtype=np.int64) for log in logs])
    cycle = np.array([m["cycle"] for m in messages], dtype=np.int64)
    columns = {"segment": pd.Categorical(segment, categories=[*MOVES[:1], "trial", *MOVES[1:]]),
               "trial": trial, "cycle": cycle, "time_s": cycle * float(logs[0].metadata["sample_period"]),
               "log_time": pd.to_datetime(log_time, unit="ns", utc=True)}
    for name in (messages[0] if messages else {}):
        if name != "cycle":
            columns.update(_columns(name, [m[name] for m in messages]))
    return pd.DataFrame(columns)


def _columns(name: str, values: list) -> dict:
    """A field's column(s): a pair per joint, a vector per element, anything else as it is."""
    first = values[0]
    if isinstance(first, list) and all(isinstance(v, (int, float)) for v in first):
        array = np.asarray(values, dtype=float)
        if array.shape[1] == 2:
            return {f"{name}_j1": array[:, 0], f"{name}_j2": array[:, 1]}
        return {f"{name}_{i + 1}": array[:, i] for i in range(array.shape[1])}
    return {name: values}


def _flat_row(row: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in row.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            if "edges_us" not in value:          # histograms stay in summary.json
                out.update(_flat_row(value, f"{name}_"))
        elif isinstance(value, list):
            if key in PAIRS:
                out[f"{name}_j1"], out[f"{name}_j2"] = value
        else:
            out[name] = value
    return out


def _segment(log: TrialLog) -> str:
    return log.metadata.get("segment", "trial")


def _log_files(path: Path) -> list[Path]:
    """approach, the trials, park: in the order the arm moved."""
    if path.is_file():
        return [path]
    trials = trial_files(path) if any(path.glob("trial_*.mcap*")) else []
    moves = {name: _move_file(path, name) for name in MOVES}
    return [p for p in (moves["approach"], *trials, moves["park"]) if p is not None]


def _move_file(folder: Path, name: str) -> Path | None:
    for candidate in (folder / f"{name}.mcap", folder / f"{name}.mcap.part"):
        if candidate.is_file():
            return candidate
    return None


def _read_json(path: Path) -> dict | None:
    return json.loads(path.read_text()) if path.is_file() else None
