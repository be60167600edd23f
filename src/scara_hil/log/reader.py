"""Read trial logs back: finished files, and the .part a crash left behind.

Records are read in file order with mcap's stream reader, so a file cut anywhere yields every
chunk before the cut; what could not be read is reported, never raised as a traceback. A damaged
file whose summary section survived (its end is intact) also says how many cycles it held, so
a reader can tell what the damage cost from what the run never ran. Input that is not a
scara-hil trial log is refused with a LogError that says what it is instead.
"""
from __future__ import annotations

import re
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import orjson
import zstandard
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Header, Message, Metadata
from mcap.stream_reader import CRCValidationError, StreamReader

from .schemas import CHANNELS
from .files import PROFILE, LogError

REQUIRED_METADATA = ("run_id", "rig", "controller", "lambda", "trial", "samples_per_trial", "sample_period",
                     "trajectory_period", "config", "git_revision")
# what every cycle writes together; the writer puts a channel in the file with its first message,
# so a file of ours holds all of these or, with no cycle in it, none
REQUIRED_CHANNELS = ("/joint_state", "/error", "/torque")
TRIAL_FILE = re.compile(r"trial_(\d{4,})\.mcap(\.part)?$")
_READ_ERRORS = (McapError, orjson.JSONDecodeError, struct.error, zstandard.ZstdError, CRCValidationError, ValueError,
                EOFError,
                UnicodeDecodeError)


@dataclass
class TrialLog:
    path: Path
    metadata: dict[str, str]
    messages: dict[str, list[dict]]          # topic -> decoded messages in file order
    finished: bool                           # False: a .part or a cut file, read up to its damage
    damage: str | None = None                # what stopped the reading early, if anything
    log_times: dict[str, list[int]] = field(default_factory=dict)
    written: int | None = None               # damaged: the cycles its summary says it held (None: unreadable)

    @property
    def segment(self) -> str:
        """"trial", or the move the file holds ("approach", "park": writer.MOVES)."""
        return self.metadata.get("segment", "trial")

    @property
    def trial(self) -> int | None:
        """The trial's number (None for a move's file)."""
        return int(self.metadata["trial"]) if "trial" in self.metadata else None

    @property
    def samples_per_trial(self) -> int:
        return int(self.metadata["samples_per_trial"])

    @property
    def cycles(self) -> int:
        return len(self.messages["/error"])

    @property
    def complete(self) -> bool:
        """Every cycle of the trial is here."""
        return self.cycles == self.samples_per_trial

    @property
    def sample_period(self) -> float:
        return float(self.metadata["sample_period"])

    def values(self, topic: str, name: str) -> np.ndarray:
        return np.array([m[name] for m in self.messages[topic]])


def read_trial(path: Path) -> TrialLog:
    """One trial's log, finished or cut short by a crash (a .part is read up to its last chunk)."""
    path = Path(path)
    if not path.is_file():
        raise LogError(f"{path}: no such file")
    if path.stat().st_size == 0:
        raise LogError(f"{path}: empty file (the run ended before its first flush)")
    topics: dict[int, str] = {}
    messages: dict[str, list[dict]] = {}
    log_times: dict[str, list[int]] = {}
    metadata, header, damage = None, None, None
    with open(path, "rb") as stream:
        records = StreamReader(stream, validate_crcs=True).records
        try:
            for record in records:
                if isinstance(record, Message):
                    topic = topics.get(record.channel_id)
                    if topic is not None:
                        messages[topic].append(orjson.loads(record.data))
                        log_times[topic].append(record.log_time)
                elif isinstance(record, Channel):
                    if record.topic in CHANNELS:
                        topics[record.id] = record.topic
                        messages.setdefault(record.topic, [])
                        log_times.setdefault(record.topic, [])
                elif isinstance(record, Metadata) and record.name == "scara_hil.trial":
                    metadata = dict(record.metadata)
                elif isinstance(record, Header):
                    header = record
        except _READ_ERRORS as exc:
            if header is None:
                raise LogError(f"{path}: not an MCAP file ({_describe(exc)})") from None
            damage = _describe(exc)
    if header.profile == PROFILE and metadata is None:
        raise LogError(f"{path}: cut before its metadata was written: nothing to recover")
    if header.profile != PROFILE or metadata is None:
        raise LogError(f"{path}: an MCAP file from another program (library {header.library!r}, "
                       f"profile {header.profile!r}), not a scara-hil trial log")
    lacking = [key for key in REQUIRED_METADATA if key not in metadata
               and not (key == "trial" and "segment" in metadata)]      # approach.mcap, park.mcap
    if lacking:
        raise LogError(f"{path}: its metadata lacks {', '.join(lacking)}; not a complete scara-hil trial log")
    finished = damage is None and not path.name.endswith(".part")
    missing = [t for t in REQUIRED_CHANNELS if t not in messages]
    if missing and len(missing) < len(REQUIRED_CHANNELS):
        raise LogError(f"{path}: no {', '.join(missing)} channel{'s' if len(missing) > 1 else ''}; "
                       f"a trial log needs them to compute its figures")
    for topic in CHANNELS:          # not in the file: no message of it (none: a trial with no cycle)
        messages.setdefault(topic, [])
        log_times.setdefault(topic, [])
    written = _cycles_written(path) if damage is not None else None
    return TrialLog(path, metadata, messages, finished, damage, log_times, written)


def _cycles_written(path: Path) -> int | None:
    """The /error messages (one a cycle) a damaged file's summary section counts: it is written
    last, so it survives damage before the end of the file; None when it is gone too (a cut)."""
    try:
        with open(path, "rb") as stream:
            summary = make_reader(stream).get_summary()
    except _READ_ERRORS:
        return None
    if summary is None or summary.statistics is None:
        return None
    ids = [c.id for c in summary.channels.values() if c.topic == "/error"]
    return summary.statistics.channel_message_counts.get(ids[0], 0) if ids else None


def segment_of(path: Path) -> str | None:
    """"trial", "approach" or "park" from a file's metadata, read up to it and no further (its
    messages are not decoded); None when it cannot be read (read_trial says why)."""
    try:
        with open(path, "rb") as stream:
            for record in StreamReader(stream, validate_crcs=True).records:
                if isinstance(record, Metadata) and record.name == "scara_hil.trial":
                    return record.metadata.get("segment", "trial")
    except (OSError, *_READ_ERRORS):
        return None
    return None


def trial_files(folder: Path) -> list[Path]:
    """The trial logs of a run folder in trial order; a finished file wins over its .part."""
    folder = Path(folder)
    if not folder.is_dir():
        raise LogError(f"{folder}: no such file or folder")
    found: dict[int, Path] = {}
    for path in sorted(folder.iterdir()):
        match = TRIAL_FILE.match(path.name)
        if match and (int(match[1]) not in found or not match[2]):
            found[int(match[1])] = path
    if not found:
        raise LogError(f"{folder}: no trial logs (trial_NNNN.mcap) in this folder")
    return [found[k] for k in sorted(found)]


def run_paths(path: Path) -> list[Path]:
    path = Path(path)
    return [path] if path.is_file() else trial_files(path)


def _describe(exc: Exception) -> str:
    text = str(exc)
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__
