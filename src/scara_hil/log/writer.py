"""One MCAP file per trial, written by a thread so that the control loop never waits on disk.

The loop `put`s plain tuples (see schemas) into a bounded queue and returns at once; when the
queue is full the record is dropped and counted, and the drop is written as an event. The
writer drains the queue in batches and does the encoding and compression off the cycle, in
its slack: woken as a cycle ends, it stops before the next release (it shares the loop's GIL,
and a loop that wakes while it encodes waits for it), unless it is falling behind. Each
trial is written as `trial_NNNN.mcap.part`, flushed (chunk closed, OS buffers written) at least
every `flush_interval`, then finished, fsynced and renamed to `trial_NNNN.mcap`: after a crash
the .part holds everything up to its last flush (`scara-hil replay` recovers it).
"""
from __future__ import annotations

import json
import logging
import os
import shutil
import threading
import time
from collections import deque
from pathlib import Path

from mcap.writer import CompressionType, Writer

from . import schemas

log = logging.getLogger("scara_hil.log")
PROFILE = "scara-hil"


class LogError(RuntimeError):
    """The log cannot be written (before the run) or read (replay): said in plain words."""


def trial_path(folder: Path, trial: int) -> Path:
    return folder / f"trial_{trial:04d}.mcap"


class TrialFile:
    """One trial's MCAP file: registered channels, the run's metadata and configuration."""

    def __init__(self, path: Path, metadata: dict[str, str], attachments: dict[str, bytes],
                 first: tuple[tuple[str, int, bytes], ...] = ()):
        self.path, self.part = path, path.with_name(path.name + ".part")
        self._stream = open(self.part, "wb")
        self._writer = Writer(self._stream, compression=CompressionType.ZSTD)
        self._writer.start(profile=PROFILE, library="scara-hil")
        self._channels = {}
        for topic in (*schemas.CHANNELS, *schemas.VIEWS):
            name, data = schemas.schema(topic)
            self._channels[topic] = self._writer.register_channel(
                topic, "json", self._writer.register_schema(name, "jsonschema", data))
        self._sequence = dict.fromkeys(self._channels, 0)
        self._writer.add_metadata("scara_hil.trial", metadata)
        now = time.time_ns()
        for name, data in attachments.items():
            self._writer.add_attachment(now, now, name, "application/yaml", data)
        self.messages = 0
        for message in first:
            self.write(*message)
        self.flush()

    def write(self, topic: str, log_time: int, data: bytes) -> None:
        self._sequence[topic] += 1
        self._writer.add_message(self._channels[topic], log_time, data, log_time, self._sequence[topic])
        self.messages += 1

    def flush(self) -> None:
        self._writer.flush()

    def finish(self) -> None:
        self._writer.finish()
        self._stream.flush()
        os.fsync(self._stream.fileno())
        self._stream.close()
        self.part.replace(self.path)
        directory = os.open(self.path.parent, os.O_RDONLY)
        try:
            os.fsync(directory)
        finally:
            os.close(directory)


# Cycles at or below this are the approach's (loop/run.py numbers them −n−1 … −2); −1 is start-up.
APPROACH_CYCLES = -2


class RunLog:
    """The run's trial logs under `folder`, fed by `put` from the loop and by the frame tap.

    `cycle` is the loop's current cycle: frames that arrive meanwhile are stamped with it.
    With `live`, the writer thread also hands each message, as written, to a LiveServer.
    Records go to the file of the trial their cycle belongs to (−1: start-up, trial 1); the
    approach's cycles to approach.mcap, and cycles past `planned_trials` to park.mcap.
    """

    def __init__(self, folder: Path, samples_per_trial: int, metadata: dict[str, str],
                 attachments: dict[str, bytes] | None = None, *, queue_size: int = 65536,
                 flush_interval: float = 0.5, drain_interval: float = 0.05, planned_trials: int | None = None,
                 link_lengths: tuple[float, float] | None = None, robot_description: str | None = None,
                 live=None):
        self.folder, self.samples_per_trial = Path(folder), samples_per_trial
        self.encode = schemas.Encoder(link_lengths).encode
        self.robot_description = robot_description     # the URDF: written first in every file
        self.live = live                                # a LiveServer: every message also goes out live
        self.planned_trials = planned_trials     # cycles past these trials are the park's
        self.moves: list[str] = []               # approach / park files opened
        self.metadata, self.attachments = metadata, attachments or {}
        self.queue_size, self.flush_interval, self.drain_interval = queue_size, flush_interval, drain_interval
        self.cycle = -1
        self.dropped = 0
        self.error: str | None = None        # set by the writer thread when writing failed
        self.trials = 0                      # trial files opened (no per-trial state is kept)
        self.messages = 0
        # A deque's append and popleft are atomic: a put takes no lock and wakes no thread. The
        # loop wakes the writer once per cycle (end_cycle), so that it encodes while the loop
        # sleeps, not while it computes; otherwise it drains every drain_interval.
        self._pending: deque = deque()
        self._drop_lock = threading.Lock()
        self._wake = threading.Event()
        self._until: float | None = None     # the writer yields the GIL back before this
        self._stop = False
        self._thread: threading.Thread | None = None
        self._reported_drops = 0

    def open(self, min_free_bytes: int = 64 << 20) -> RunLog:
        """Check that the folder can take the run, then start the writer: a clear error now
        rather than a silent loss later."""
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            for stale in [*self.folder.glob("trial_*.mcap"), *self.folder.glob("trial_*.mcap.part"),
                          *self.folder.glob("approach.mcap*"), *self.folder.glob("park.mcap*")]:
                stale.unlink()
            probe = self.folder / ".write-probe"
            probe.write_bytes(b"x")
            probe.unlink()
        except OSError as exc:
            raise LogError(f"cannot write the run's logs in {self.folder}: {exc.strerror or exc}") from None
        free = shutil.disk_usage(self.folder).free
        if free < min_free_bytes:
            raise LogError(f"only {free >> 20} MiB free in {self.folder}; the run's logs need at least "
                           f"{min_free_bytes >> 20} MiB")
        self._stop = False
        self._thread = threading.Thread(target=self._work, name="mcap-writer", daemon=True)
        self._thread.start()
        return self

    def put(self, record) -> None:
        """Hand a record to the writer; never blocks (a full queue drops and counts)."""
        if len(self._pending) < self.queue_size:
            self._pending.append(record)
        else:
            with self._drop_lock:
                self.dropped += 1

    def end_cycle(self, record, until: float | None = None) -> None:
        """Put the cycle's last record and wake the writer: the loop is about to sleep, until
        `until` (time.perf_counter; None: no deadline, the writer drains everything)."""
        self.put(record)
        self._until = until
        self._wake.set()

    def event(self, kind: str, message: str, /, **fields) -> None:
        self.put(schemas.EventRecord(self.cycle, time.time_ns(), kind, message, fields))

    def close(self) -> None:
        """Write what is queued, finish the open trial file (fsync, rename), stop the thread."""
        if self._thread is None:
            return
        self._stop = True
        self._wake.set()
        self._thread.join()
        self._thread = None
        if self.dropped:
            log.warning("the log dropped %d records (writer queue full)", self.dropped)

    def __enter__(self):
        return self.open()

    def __exit__(self, *exc):
        self.close()

    def _work(self) -> None:
        current: TrialFile | None = None
        moves: dict[str, TrialFile] = {}       # approach.mcap, park.mcap: open beside the trial's
        trial = 0
        pending, live = self._pending, self.live
        next_flush = time.monotonic() + self.flush_interval
        behind = self.queue_size // 4       # this much pending: write on, whatever the deadline
        try:
            while True:
                stopping = self._stop       # read first: what was put before close() is written
                until = None if stopping else self._until
                while pending and (until is None or time.perf_counter() < until or len(pending) > behind):
                    record = pending.popleft()
                    wanted = max(record.cycle, 0) // self.samples_per_trial + 1
                    segment = ("approach" if record.cycle <= APPROACH_CYCLES
                               else "park" if self.planned_trials and wanted > self.planned_trials else None)
                    if segment is not None:
                        target = moves.get(segment) or moves.setdefault(segment, self._open_move(segment))
                    else:
                        if current is None or wanted > trial:
                            if current is not None:
                                current.finish()
                            trial = wanted
                            current = self._open_trial(trial)
                        target = current
                    for topic, log_time, data in self.encode(record):
                        target.write(topic, log_time, data)
                        self.messages += 1
                        if live is not None:
                            live.publish(topic, log_time, data)
                if stopping:
                    break
                if time.monotonic() >= next_flush and (until is None or time.perf_counter() < until):
                    if current is not None:
                        self._note_drops(current)
                        current.flush()
                    for move in moves.values():
                        move.flush()
                    next_flush = time.monotonic() + self.flush_interval
                self._wake.wait(self.drain_interval)
                self._wake.clear()
            if current is not None:
                self._note_drops(current)
                current.finish()
            for move in moves.values():
                move.finish()
        except OSError as exc:
            self.error = f"writing {current.part if current else self.folder} failed: {exc.strerror or exc}"
            log.error("%s", self.error)
            while not self._stop:           # keep the loop's puts cheap until close()
                pending.clear()
                self._wake.wait(self.drain_interval)
                self._wake.clear()

    def _open_move(self, name: str) -> TrialFile:
        self.moves.append(name)
        return TrialFile(self.folder / f"{name}.mcap", {**self.metadata, "segment": name,
                                                         "flush_interval_s": repr(self.flush_interval)},
                         self.attachments, self._first_messages())

    def _open_trial(self, trial: int) -> TrialFile:
        path = trial_path(self.folder, trial)
        self.trials += 1
        return TrialFile(path, {**self.metadata, "trial": str(trial), "flush_interval_s": repr(self.flush_interval)},
                         self.attachments, self._first_messages())

    def _first_messages(self) -> tuple[tuple[str, int, bytes], ...]:
        """The URDF, so that each file (and a live client joining late) can draw the arm."""
        if self.robot_description is None:
            return ()
        message = ("/robot_description", time.time_ns(), schemas.robot_description(self.robot_description))
        if self.live is not None:
            self.live.publish(*message)
        return (message,)

    def _note_drops(self, current: TrialFile) -> None:
        if self.dropped > self._reported_drops:
            new = self.dropped - self._reported_drops
            self._reported_drops = self.dropped
            log.warning("log queue full: %d records dropped (%d in all)", new, self.dropped)
            for topic, t, data in self.encode(schemas.EventRecord(self.cycle, time.time_ns(), "log_drop",
                                                  f"{new} records dropped (queue full)", {"total": self.dropped})):
                current.write(topic, t, data)


def run_metadata(experiment, run_id: str, rig: str, gains) -> dict[str, str]:
    """What a reader needs to interpret a trial without the configuration at hand."""
    from importlib import metadata as importlib_metadata

    spec = experiment.controller
    versions = {}
    for package in ("scara-hil", "numpy", "numba", "python-can", "canopen", "mcap"):
        try:
            versions[package] = importlib_metadata.version(package)
        except importlib_metadata.PackageNotFoundError:
            versions[package] = "not installed"
    gain_values = {name: (value.tolist() if hasattr(value, "tolist") else value)
                   for name, value in gains._asdict().items() if name != "q_filter"}   # learning_filter_hz says it
    return {
        "run_id": run_id, "rig": rig, "controller": spec.name, "lambda": repr(float(spec.lam)),
        "alpha": repr(gains.alpha), "samples_per_trial": str(experiment.samples_per_trial),
        "sample_period": repr(experiment.sample_period), "trajectory_period": repr(experiment.trajectory.period),
        "torque_limit": json.dumps([float(x) for x in experiment.torque_limit]),
        "gains": json.dumps(gain_values), "git_revision": _git_revision(), "versions": json.dumps(versions),
        "config": experiment.source, "hf_cutoff_hz": repr(float(experiment.hf_cutoff_hz)),
        "learning_filter_hz": repr(float(spec.learning_filter_hz)),
    }


def _git_revision() -> str:
    import subprocess

    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5,
                             cwd=Path(__file__).resolve().parent)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                               text=True, timeout=5, cwd=Path(__file__).resolve().parent).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return (out.stdout.strip() + ("-dirty" if dirty else "")) if out.returncode == 0 else "unknown"
