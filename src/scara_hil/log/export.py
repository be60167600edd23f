"""Trial logs out to other tools: one CSV per channel, and the CAN frames in candump's log format."""
from __future__ import annotations

import csv
import json
from collections.abc import Iterator
from pathlib import Path

import can
from tqdm import tqdm

from .reader import TrialLog, read_trial
from .schemas import CHANNELS


def iter_trials(paths: list[Path], *, progress: bool = False, desc: str = "read") -> Iterator[TrialLog]:
    for path in tqdm(paths, desc=desc, unit="trial", disable=not progress, leave=False):
        yield read_trial(path)


def write_csv(paths: list[Path], folder: Path, *, progress: bool = False) -> list[Path]:
    """folder/joint_state.csv, error.csv, … : a row per message (trial, log time, cycle, fields;
    a pair q becomes columns q_0, q_1). Channels without messages get no file."""
    folder.mkdir(parents=True, exist_ok=True)
    writers, files = {}, {}
    try:
        for log in iter_trials(paths, progress=progress, desc="csv"):
            for topic in CHANNELS:
                for log_time, message in zip(log.log_times.get(topic, []), log.messages.get(topic, [])):
                    row = {"trial": log.trial, "log_time_ns": log_time, **_flat(message)}
                    if topic not in writers:
                        files[topic] = open(folder / f"{topic.strip('/')}.csv", "w", newline="")
                        writers[topic] = csv.DictWriter(files[topic], fieldnames=list(row))
                        writers[topic].writeheader()
                    writers[topic].writerow(row)
    finally:
        for f in files.values():
            f.close()
    return [folder / f"{topic.strip('/')}.csv" for topic in files]


def write_candump(paths: list[Path], path: Path, channel: str = "can0", *, progress: bool = False) -> int:
    """The logged frames, both directions, as `candump -L` writes them (python-can's writer)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    count = 0
    with can.CanutilsLogWriter(path, channel=channel) as writer:
        for log in iter_trials(paths, progress=progress, desc="candump"):
            for frame in log.messages.get("/can", []):
                writer.on_message_received(to_message(frame))
                count += 1
    return count


def to_message(frame: dict) -> can.Message:
    return can.Message(timestamp=frame["timestamp"], arbitration_id=frame["id"], data=bytes.fromhex(frame["data"]),
                       is_extended_id=frame["extended"], is_error_frame=frame["error_frame"],
                       is_rx=frame["direction"] == "rx")


def _flat(message: dict) -> dict:
    out = {}
    for key, value in message.items():
        if isinstance(value, list):
            out.update({f"{key}_{i}": v for i, v in enumerate(value)})
        elif isinstance(value, dict):
            out[key] = json.dumps(value)
        else:
            out[key] = value
    return out
