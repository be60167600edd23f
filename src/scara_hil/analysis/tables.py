"""A run as pandas tables, for notebooks: a DataFrame per log channel with named columns, and
the trials table with named figures.

Columns are named for what they hold, as `scara-hil replay --csv` names them (log/export.py:
one naming): a joint pair `q` becomes `q_j1`, `q_j2`; the paper's θ̂ becomes `theta_hat_1` …
`theta_hat_10`. Every channel table starts with `segment` ("approach", "trial", "park"), `trial`
(<NA> outside the trials), `cycle` (samples since the run's start), `time_s` (cycle × sample
period: the robot's time, negative during the approach) and `log_time` (the wall clock, UTC).
Each table's `attrs["units"]` gives its columns' units (rad, rad/s, N·m, µs, …); the trials
table's names carry theirs (`rms_error_rad_j1`, `peak_torque_nm_j2`, `latency_us_p99`).

A run folder without a finished trial (a run stopped in its first trial) is refused with
NoFinishedTrial, which says why the run stopped and what the folder holds; `partial=True`
reads it anyway. A channel or trial the run does not have is a KeyError that names those it
has and the nearest to what was asked.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ..config.yaml_reader import did_you_mean
from ..log.export import column_names, units
from ..log.reader import TrialLog, read_trial, trial_files
from ..log.files import MOVES, LogError
from ..errors import ScaraHilError
from ..trial.columns import METRIC_COLUMNS
from .summary import TRIAL_ROWS, read_trial_rows

PAIRS = {name for name, width in METRIC_COLUMNS if width == 2}
# the trials table's columns when it has no row (a partial run): selecting them still works
EMPTY_TRIAL_COLUMNS = [*(c for name, width in METRIC_COLUMNS for c in ([f"{name}_j1", f"{name}_j2"] if width == 2
                                                                         else [name])),
                       "frames_sent", "frames_received", "stale_cycles", "overruns"]


class NoFinishedTrial(LogError):
    """A run folder without one finished trial: no trials table to give, only a partial log."""


class NotInRun(ScaraHilError, KeyError):
    """A trial or a channel the run does not have, said in plain words (KeyError's str quotes)."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


class NoSuchChannel(NotInRun, AttributeError):
    """`run.torq` and `run.trial(1, "torq")`: an AttributeError and a KeyError both."""


@dataclass
class Run:
    """What load_run found in a run folder; `run.torque` is `run.channels["torque"]`."""
    path: Path
    trials: pd.DataFrame                     # one row per trial, indexed by trial number
    channels: dict[str, pd.DataFrame] = field(default_factory=dict)    # "joint_state", "torque", …
    summary: dict | None = None              # summary.json, when the run finished
    metadata: dict[str, str] = field(default_factory=dict)             # the first log's metadata

    def __getattr__(self, name: str) -> pd.DataFrame:
        if name.startswith("__"):                # copy, pickle and friends probe for these
            raise AttributeError(name)
        return self.channel(name)

    def __dir__(self) -> list[str]:
        """The channels too, so that a notebook's completion offers run.torque, run.error, …"""
        return sorted({*super().__dir__(), *self.__dict__.get("channels", {})})

    @property
    def sample_period(self) -> float:
        return float(self.metadata["sample_period"])

    def channel(self, name: str) -> pd.DataFrame:
        """A channel's table by name ("torque" or "/torque"); a name it has not is NoSuchChannel."""
        channels = self.__dict__.get("channels", {})
        name = name.strip("/") if isinstance(name, str) else name
        if name in channels:
            return channels[name]
        raise NoSuchChannel(f"{name!r}: not a channel of this run{did_you_mean(name, channels)}; it has "
                            f"{', '.join(channels) or 'none (no trial logs: a simulate folder or a --no-log run)'}")

    def trial(self, number: int, channel: str) -> pd.DataFrame:
        """One trial's rows of a channel, its time restarting at 0."""
        table = self.channel(channel)
        rows = table[table["trial"] == number]
        if rows.empty:
            logged = sorted(int(t) for t in table["trial"].dropna().unique())
            finished = list(self.trials.index)
            raise NotInRun(f"trial {number}: not in this run's {channel} channel (it holds trials: {_spans(logged)}; "
                           f"finished trials: {_spans(finished)})")
        return rows.assign(time_s=rows["time_s"] - rows["time_s"].iloc[0])


def load_run(path: str | Path, *, partial: bool = False) -> Run:
    """A run folder of `scara-hil run` (its MCAP logs, summary.json or, after a crash,
    trials.jsonl), a folder of `scara-hil simulate` (summary.json only), or one trial's .mcap.

    A folder without a finished trial raises NoFinishedTrial (a LogError) saying why the run
    stopped and what the folder holds; partial=True reads it anyway: an empty trials table (its
    columns named) and the channels of what the logs hold."""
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
    if not rows and path.is_dir() and not partial:
        raise NoFinishedTrial(f"{folder}: no finished trial: {_why_unfinished(summary, logs)}; the folder has "
                              f"{_contents(folder, logs)}. load_run(..., partial=True) reads what it has")
    return Run(folder, trials_table(rows), channel_tables(logs), summary, logs[0].metadata if logs else {})


def trials_table(rows: list[dict]) -> pd.DataFrame:
    """The trials as rows, their figures as columns (`rms_error_rad_j1`, `latency_us_p99`, …)."""
    table = pd.DataFrame([_flat_row(row) for row in rows])
    if table.empty:
        return pd.DataFrame(columns=EMPTY_TRIAL_COLUMNS, index=pd.Index([], name="trial", dtype="int64"))
    return table.rename(columns={"index": "trial"}).set_index("trial")


def channel_tables(logs: list[TrialLog]) -> dict[str, pd.DataFrame]:
    """One DataFrame per channel over the given logs, in the order given; attrs["units"] per column."""
    topics = dict.fromkeys(topic for log in logs for topic in log.messages)
    tables = {}
    for topic in topics:
        table = _channel(logs, topic)
        table.attrs["units"] = units(topic, table.columns)
        tables[topic.strip("/")] = table
    return tables


def _channel(logs: list[TrialLog], topic: str) -> pd.DataFrame:
    messages = [m for log in logs for m in log.messages.get(topic, [])]
    segment = np.concatenate([np.full(len(log.messages.get(topic, [])), log.segment) for log in logs])
    trial = pd.array([log.trial if log.segment == "trial" else pd.NA
                      for log in logs for _ in log.messages.get(topic, [])], dtype="Int64")
    log_time = np.concatenate([np.asarray(log.log_times.get(topic, []), dtype=np.int64) for log in logs])
    cycle = np.array([m["cycle"] for m in messages], dtype=np.int64)
    columns = {"segment": pd.Categorical(segment, categories=[*MOVES[:1], "trial", *MOVES[1:]]),
               "trial": trial, "cycle": cycle, "time_s": cycle * float(logs[0].metadata["sample_period"]),
               "log_time": pd.to_datetime(log_time, unit="ns", utc=True)}
    for name in (messages[0] if messages else {}):
        if name != "cycle":
            columns.update(_columns(topic, name, [m[name] for m in messages]))
    return pd.DataFrame(columns)


def _columns(topic: str, name: str, values: list) -> dict:
    """A field's column(s): a pair per joint, a vector per element (export.column_names: the
    CSV's names), anything else as it is."""
    first = values[0]
    if isinstance(first, list) and all(isinstance(v, (int, float)) for v in first):
        array = np.asarray(values, dtype=float)
        return dict(zip(column_names(topic, name, array.shape[1]), array.T))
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


def _why_unfinished(summary: dict | None, logs: list[TrialLog]) -> str:
    if summary is None:
        cycles = sum(log.cycles for log in logs if log.segment == "trial")
        return f"the run left no summary.json (it did not finish: crashed or killed); its logs hold {cycles} cycles"
    if summary.get("stopped_by"):
        return f"the run stopped after {summary.get('cycles', 0)} cycles: {summary['stopped_by']}"
    return f"the run ended after {summary.get('cycles', 0)} cycles without finishing a trial"


def _contents(folder: Path, logs: list[TrialLog]) -> str:
    """What a run folder holds: each log with its cycles, then the summaries."""
    found = []
    for log in logs:
        trial = log.segment == "trial"
        cycles = f"{log.cycles} of {log.samples_per_trial} cycles" if trial else f"{log.cycles} cycles"
        state = "" if log.finished else ", unfinished" if log.path.name.endswith(".part") else ", damaged"
        found.append(f"{log.path.name} ({cycles}{state})")
    if (folder / "summary.json").is_file():
        found.append("summary.json (no trial in it)")
    if (folder / TRIAL_ROWS).is_file():
        found.append(f"{TRIAL_ROWS} ({len(read_trial_rows(folder / TRIAL_ROWS))} rows)")
    return ", ".join(found) if found else "nothing else"


def _spans(numbers: list[int]) -> str:
    """[1, 2, 3, 5] → '1–3, 5'; [] → 'none'."""
    spans = []
    for n in numbers:
        if spans and n == spans[-1][1] + 1:
            spans[-1][1] = n
        else:
            spans.append([n, n])
    return ", ".join(f"{a}–{b}" if b > a else f"{a}" for a, b in spans) or "none"
