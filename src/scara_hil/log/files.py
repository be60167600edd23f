"""A run's trial files: one MCAP file per trial (and one per move), each written as
`trial_NNNN.mcap.part`, flushed (chunk closed, OS buffers written) at least every
`flush_interval`, then finished, fsynced and renamed to `trial_NNNN.mcap`: a .part holds
everything up to its last flush (`scara-hil replay` recovers it). Used by the writer process
(child.py), or by the writer thread itself in a live run (writer.py)."""
from __future__ import annotations

import contextlib
import os
import time
from pathlib import Path

import foxglove
from foxglove.mcap import MCAPCompression, MCAPWriteOptions

from ..errors import ScaraHilError
from . import schemas
from .schemas import APPROACH_CYCLES

PROFILE = "scara-hil"
CHUNK_BYTES = 1 << 20       # uncompressed; a chunk also closes at each flush


class LogError(ScaraHilError, RuntimeError):
    """The log cannot be written (before the run) or read (replay): said in plain words."""


def trial_path(folder: Path, trial: int) -> Path:
    return folder / f"trial_{trial:04d}.mcap"


class TrialFile:
    """One trial's MCAP file: registered channels, the run's metadata and configuration.

    Written by foxglove-sdk's MCAP writer (Rust): ~3 µs a message where the mcap package's
    pure-Python Writer took ~9, and the writer process shares the CPUs with the loop. Each file
    has its own foxglove Context (the approach's file is open beside a trial's). A channel's
    records are written with its first message, so a file holds only the channels it uses."""

    def __init__(self, path: Path, metadata: dict[str, str], attachments: dict[str, bytes],
                 first: tuple[tuple[str, int, bytes], ...] = ()):
        self.path, self.part = path, path.with_name(path.name + ".part")
        self._stream = _File(self.part)
        self._context = foxglove.Context()
        self._channels = channels(self._context)
        with self._stream.checked():
            self._writer = foxglove.open_mcap(self._stream, context=self._context, writer_options=MCAPWriteOptions(
                profile=PROFILE, compression=MCAPCompression.Zstd, chunk_size=CHUNK_BYTES,
                compression_threads=0))   # no threads of its own
            self._writer.write_metadata("scara_hil.trial", metadata)
            now = time.time_ns()
            for name, data in attachments.items():
                self._writer.attach(log_time=now, create_time=now, name=name, media_type="application/yaml", data=data)
        self.messages = 0
        for message in first:
            self.write(*message)
        self.flush()

    def write(self, topic: str, log_time: int, data: bytes) -> None:
        self._channels[topic].log(data, log_time=log_time)
        self.messages += 1
        if self._stream.error is not None:         # a chunk written inside log() failed: log() does not say
            raise self._stream.error

    def flush(self) -> None:
        """Close the chunk and write it out: the .part is readable up to here after a crash."""
        with self._stream.checked():
            self._writer.flush()
            self._stream.flush()

    def finish(self) -> None:
        with self._stream.checked():
            self._writer.close()
        for channel in self._channels.values():
            channel.close()
        self._stream.close()        # flushed and fsynced
        self.part.replace(self.path)
        directory = os.open(self.path.parent, os.O_RDONLY)
        try:
            os.fsync(directory)
        finally:
            os.close(directory)


class _File:
    """A trial file as foxglove-sdk's writer sees it (write, seek, flush), keeping the first
    OSError: the sdk reports a failed write as a RuntimeError without its errno ("No space left
    on device" is what the operator needs to read), and one inside Channel.log not at all."""

    def __init__(self, path: Path):
        self.raw = open(path, "wb")
        self.error: OSError | None = None

    def write(self, data) -> int:
        return self._kept(self.raw.write, data)

    def seek(self, offset: int, whence: int = 0) -> int:
        return self._kept(self.raw.seek, offset, whence)        # flushes the buffer: it may fail too

    def flush(self) -> None:
        self._kept(self.raw.flush)

    def _kept(self, call, *args):
        try:
            return call(*args)
        except OSError as exc:
            self.error = self.error or exc
            raise

    def close(self) -> None:
        self.flush()
        os.fsync(self.raw.fileno())
        self.raw.close()

    @contextlib.contextmanager
    def checked(self):
        """The sdk's calls in the block: a write that failed is raised as its OSError."""
        try:
            yield
        except RuntimeError:
            if self.error is None:
                raise
        if self.error is not None:
            raise self.error


def channels(context: foxglove.Context) -> dict[str, foxglove.Channel]:
    """Every log topic as a foxglove Channel in `context`, JSON with its JSON Schema: a trial
    file's, or the live server's."""
    out = {}
    for topic in (*schemas.CHANNELS, *schemas.VIEWS):
        name, data = schemas.schema(topic)
        out[topic] = foxglove.Channel(topic, schema=foxglove.Schema(name=name, encoding="jsonschema", data=data),
                                      message_encoding="json", context=context)
    return out


MOVES = ("approach", "park")     # the files of the moves before and after the trials (not trials)


class TrialFiles:
    """Records into their files: the trial their cycle belongs to (−1: start-up, trial 1), the
    approach's cycles to approach.mcap, cycles past `planned_trials` to park.mcap. Runs where
    the writing is done: the writer process, or with `live` the writer thread."""

    def __init__(self, folder: Path, samples_per_trial: int, metadata: dict[str, str], attachments: dict[str, bytes],
                 planned_trials: int | None, flush_interval: float, link_lengths: tuple[float, float] | None,
                 robot_description: str | None, live=None):
        self.folder, self.samples_per_trial, self.planned_trials = Path(folder), samples_per_trial, planned_trials
        self.metadata, self.attachments, self.flush_interval = metadata, attachments, flush_interval
        self.encode = schemas.Encoder(link_lengths).encode
        self.robot_description = robot_description     # the URDF: written first in every file
        self.live = live                                # a LiveServer: every message also goes out live
        self.current: TrialFile | None = None
        self.trial = 0
        self._moves: dict[str, TrialFile] = {}          # approach.mcap, park.mcap: open beside the trial's
        self.trials = 0                                 # trial files opened
        self.moves: list[str] = []                      # approach / park files opened
        self.messages = 0
        self.trial_cycles = 0                           # cycles written to trial files
        self.next_flush = time.monotonic() + flush_interval

    def write(self, record) -> None:
        wanted = max(record.cycle, 0) // self.samples_per_trial + 1
        segment = ("approach" if record.cycle <= APPROACH_CYCLES
                   else "park" if self.planned_trials and wanted > self.planned_trials else None)
        if segment is not None:
            target = self._moves.get(segment) or self._moves.setdefault(segment, self._open_move(segment))
        else:
            if self.current is None or wanted > self.trial:
                if self.current is not None:
                    self.current.finish()
                self.trial = wanted
                self.current = self._open_trial(wanted)
            target = self.current
            self.trial_cycles += type(record) is schemas.CycleRecord
        for topic, log_time, data in self.encode(record):
            target.write(topic, log_time, data)
            self.messages += 1
            if self.live is not None:
                self.live.publish(topic, log_time, data)

    def flush_due(self) -> bool:
        return time.monotonic() >= self.next_flush

    def flush(self) -> None:
        for file in (self.current, *self._moves.values()):
            if file is not None:
                file.flush()
        self.next_flush = time.monotonic() + self.flush_interval

    def finish(self) -> None:
        for file in (self.current, *self._moves.values()):
            if file is not None:
                file.finish()

    def failure(self, exc: OSError) -> str:
        where = self.current.part if self.current else self.folder
        return f"writing {where} failed: {exc.strerror or exc}"

    def counts(self) -> dict:
        return {"messages": self.messages, "trials": self.trials, "moves": self.moves,
                "trial_cycles": self.trial_cycles}

    def _open_move(self, name: str) -> TrialFile:
        self.moves.append(name)
        return TrialFile(self.folder / f"{name}.mcap", {**self.metadata, "segment": name,
                                                         "flush_interval_s": repr(self.flush_interval)},
                         self.attachments, self._first_messages())

    def _open_trial(self, trial: int) -> TrialFile:
        self.trials += 1
        return TrialFile(trial_path(self.folder, trial), {**self.metadata, "trial": str(trial),
                                                          "flush_interval_s": repr(self.flush_interval)},
                         self.attachments, self._first_messages())

    def _first_messages(self) -> tuple[tuple[str, int, bytes], ...]:
        """The URDF, so that each file (and a live client joining late) can draw the arm."""
        if self.robot_description is None:
            return ()
        message = ("/robot_description", time.time_ns(), schemas.robot_description(self.robot_description))
        if self.live is not None:
            self.live.publish(*message)
        return (message,)


class FileSink:
    """Batches (records or the loop's rows, schemas) into the files, the first failure kept: the writer process's, or the writer
    thread's itself in a live run (the server is in this process)."""

    def __init__(self, files: TrialFiles):
        self.files, self.error = files, None

    def write(self, batch: list, until: float | None) -> str | None:
        if self.error:
            return self.error
        try:
            for record in batch:
                self.files.write(schemas.unpack(record))
            if self.files.flush_due() and (until is None or time.perf_counter() < until):
                self.files.flush()
        except OSError as exc:
            self.error = self.files.failure(exc)
        return self.error

    def close(self) -> tuple[dict, str | None]:
        if not self.error:
            try:
                self.files.finish()
            except OSError as exc:
                self.error = self.files.failure(exc)
        return self.files.counts(), self.error


