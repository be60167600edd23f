"""One MCAP file per trial, written by a process so that the control loop never waits on disk
and shares its interpreter with almost none of the logging.

The loop `put`s plain tuples (see schemas) into a bounded queue and returns at once; when the
queue is full the record is dropped and counted, and the drop is written as an event. A
thread drains the queue in the cycle's slack (woken as a cycle ends, it stops before the next
release unless it is falling behind) and sends each batch, packed, to the writer process,
which encodes, compresses and writes. Each trial is written as `trial_NNNN.mcap.part`, flushed
(chunk closed, OS buffers written) at least every `flush_interval`, then finished, fsynced and
renamed to `trial_NNNN.mcap`. If the host dies, the writer finishes the files with what it was
sent; if both die, the .part holds everything up to its last flush (`scara-hil replay`
recovers it).
"""
from __future__ import annotations

import json
import logging
import os
import pickle
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from multiprocessing.connection import Connection
from pathlib import Path

from mcap.writer import CompressionType, Writer

from ..errors import ScaraHilError
from . import schemas
from .schemas import APPROACH_CYCLES

log = logging.getLogger("scara_hil.log")
PROFILE = "scara-hil"
WRITER_START_HANG_S = 600.0     # the writer process not ready after this long: hung, not slow
UNPACED_WAKE_EVERY = 32         # cycles of an unpaced loop between wake-ups of the writer thread


class LogError(ScaraHilError, RuntimeError):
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


class RunLog:
    """The run's trial logs under `folder`, fed by `put` from the loop and by the frame tap.

    `cycle` is the loop's current cycle: frames that arrive meanwhile are stamped with it.
    The encoding and the files are a writer process's (TrialFiles there): this process's
    writer thread only packs each cycle's records into one message to it, in the cycle's slack,
    so the loop shares its interpreter with ~15 µs of logging per cycle instead of ~150. If
    this process dies, the writer still finishes the files with everything it was sent.
    in_thread: the thread writes the files itself (as it must with `live`, a LiveServer, which
    lives in this process: each message goes to it as written).
    """

    def __init__(self, folder: Path, samples_per_trial: int, metadata: dict[str, str],
                 attachments: dict[str, bytes] | None = None, *, queue_size: int = 65536,
                 flush_interval: float = 0.5, drain_interval: float = 0.05, planned_trials: int | None = None,
                 link_lengths: tuple[float, float] | None = None, robot_description: str | None = None,
                 live=None, in_thread: bool = False):
        self.folder = Path(folder)
        self.live, self.in_thread = live, in_thread or live is not None
        self._files_args = dict(folder=self.folder, samples_per_trial=samples_per_trial, metadata=metadata,
                                attachments=attachments or {}, planned_trials=planned_trials,
                                flush_interval=flush_interval, link_lengths=link_lengths,
                                robot_description=robot_description)
        self.queue_size, self.flush_interval, self.drain_interval = queue_size, flush_interval, drain_interval
        self.cycle = -1
        self.dropped = 0
        self.error: str | None = None        # set when writing failed
        self.trials = 0                      # trial files opened, known once closed
        self.moves: list[str] = []           # approach / park files opened, known once closed
        self.messages = 0                    # messages written, known once closed
        # A deque's append and popleft are atomic: a put takes no lock and wakes no thread. A
        # paced loop wakes the writer once per cycle (end_cycle), so that it works while the loop
        # sleeps, not while it computes; otherwise it drains every drain_interval. An unpaced loop
        # never sleeps: a wake per cycle handed the GIL to and fro each cycle and cost the loop
        # ~2.5x its cycle, so it wakes the writer every UNPACED_WAKE_EVERY cycles (a failing
        # disk still stops the run within a few dozen cycles).
        self._pending: deque = deque()
        self._drop_lock = threading.Lock()
        self._wake = threading.Event()
        self._until: float | None = None     # the writer yields the GIL back before this
        self._unpaced_cycles = 0
        self._stop = False
        self._thread: threading.Thread | None = None
        self._sink: _FileSink | _ProcessSink | None = None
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
        self._sink = (_FileSink(TrialFiles(**self._files_args, live=self.live)) if self.in_thread
                      else _ProcessSink(self._files_args))
        self._stop = False
        self._thread = threading.Thread(target=self._work, name="mcap-writer", daemon=True)
        self._thread.start()
        return self

    @property
    def process_id(self) -> int | None:
        """The writer process's pid (None: the log is written by a thread of this process)."""
        return self._sink.process.pid if isinstance(self._sink, _ProcessSink) else None

    def put(self, record) -> None:
        """Hand a record to the writer; never blocks (a full queue drops and counts)."""
        if len(self._pending) < self.queue_size:
            self._pending.append(record)
        else:
            with self._drop_lock:
                self.dropped += 1

    def end_cycle(self, record, until: float | None = None) -> None:
        """Put the cycle's last record and wake the writer: the loop is about to sleep, until
        `until` (time.perf_counter). None: an unpaced loop, which does not sleep; the writer
        drains everything, woken every UNPACED_WAKE_EVERY such cycles."""
        self.put(record)
        self._until = until
        self._unpaced_cycles = 0 if until is not None else self._unpaced_cycles + 1
        if until is not None or self._unpaced_cycles % UNPACED_WAKE_EVERY == 0:
            self._wake.set()

    def event(self, kind: str, message: str, /, **fields) -> None:
        self.put(schemas.EventRecord(self.cycle, time.time_ns(), kind, message, fields))

    def close(self) -> None:
        """Write what is queued, finish the open files (fsync, rename), stop the writer."""
        if self._thread is None:
            return
        self._stop = True
        self._wake.set()
        self._thread.join()
        self._thread = None
        counts, error = self._sink.close()
        self.messages, self.trials, self.moves = counts["messages"], counts["trials"], counts["moves"]
        self.error = self.error or error
        if self.dropped:
            log.warning("the log dropped %d records (writer queue full)", self.dropped)

    def __enter__(self):
        return self.open()

    def __exit__(self, *exc):
        self.close()

    def _work(self) -> None:
        pending, sink = self._pending, self._sink
        behind = self.queue_size // 4       # this much pending: write on, whatever the deadline
        next_note = time.monotonic() + self.flush_interval
        while True:
            stopping = self._stop           # read first: what was put before close() is written
            until = None if stopping else self._until
            batch = []
            while pending and (until is None or time.perf_counter() < until or len(pending) > behind):
                batch.append(pending.popleft())
            if stopping or time.monotonic() >= next_note:
                batch.extend(self._drop_note())
                next_note = time.monotonic() + self.flush_interval
            if batch or stopping:
                error = sink.write(batch, until if not stopping else None)
                if error and not self.error:
                    self.error = error
                    log.error("%s", error)
            if stopping:
                break
            self._wake.wait(self.drain_interval)
            self._wake.clear()
            if self.error:                  # keep the loop's puts cheap until close()
                pending.clear()

    def _drop_note(self) -> list:
        if self.dropped <= self._reported_drops:
            return []
        new = self.dropped - self._reported_drops
        self._reported_drops = self.dropped
        log.warning("log queue full: %d records dropped (%d in all)", new, self.dropped)
        return [schemas.EventRecord(self.cycle, time.time_ns(), "log_drop", f"{new} records dropped (queue full)",
                                    {"total": self.dropped})]


class _FileSink:
    """Batches into the files, the first failure kept: the writer process's, or the writer
    thread's itself in a live run (the server is in this process)."""

    def __init__(self, files: TrialFiles):
        self.files, self.error = files, None

    def write(self, batch: list, until: float | None) -> str | None:
        if self.error:
            return self.error
        try:
            for record in batch:
                self.files.write(record)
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


class _ProcessSink:
    """Each batch, packed (schemas.pack), as one message to the writer process: a child
    `python -c` on pipes (not multiprocessing's spawn, which would import the user's own
    __main__ again in the child and run a script without a main guard twice)."""

    def __init__(self, files_args: dict):
        self.process = subprocess.Popen([sys.executable, "-c", "from scara_hil.log.writer import write_in_child; "
                                         "write_in_child()"], stdin=subprocess.PIPE, stdout=subprocess.PIPE)
        self.out = Connection(os.dup(self.process.stdin.fileno()), readable=False)
        self.back = Connection(os.dup(self.process.stdout.fileno()), writable=False)
        self.process.stdin.close()
        self.process.stdout.close()
        self.error = None
        try:
            self.out.send(files_args)
        except OSError:         # the child died already: the wait below says how (its exit status)
            pass
        # A slow machine makes a slow start, not a failure: the child's imports took over a
        # minute in CI's emulated-CPU VM beside other work. It is waited for while it lives;
        # the bound only guards a hang.
        started = time.monotonic()
        while ((reply := self._receive(timeout=1.0)) is None and self.error is None
               and self.process.poll() is None):
            if time.monotonic() - started > WRITER_START_HANG_S:
                self.process.kill()
                raise LogError(f"the log's writer process did not start in {WRITER_START_HANG_S:.0f} s")
        if reply != ("ready",):
            self.process.kill()
            raise LogError(f"the log's writer process did not start (exit status {self.process.wait()})")

    def write(self, batch: list, until: float | None) -> str | None:
        if batch and not self.error:
            try:
                self.out.send_bytes(pickle.dumps([schemas.pack(record) for record in batch], protocol=5))
            except OSError:
                self.error = f"the log's writer process ended (exit status {self.process.poll()})"
        if not self.error and self.back.poll():
            self._receive()
        return self.error

    def close(self) -> tuple[dict, str | None]:
        counts = {"messages": 0, "trials": 0, "moves": []}
        try:
            self.out.send_bytes(b"")
            while (reply := self._receive(timeout=120)) is not None:
                if reply[0] == "done":
                    counts = reply[1]
                    break
        except OSError:
            pass
        self.out.close()
        try:
            self.process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        self.back.close()
        return counts, self.error

    def _receive(self, timeout: float | None = None):
        if timeout is not None and not self.back.poll(timeout):
            return None
        try:
            reply = self.back.recv()
        except (EOFError, OSError):
            self.error = self.error or f"the log's writer process ended (exit status {self.process.poll()})"
            return None
        if reply[0] == "error":
            self.error = self.error or reply[1]
        return reply


def write_in_child() -> None:
    """The writer process: batches in on stdin, files out, until the host says stop or is gone;
    then the files are finished with everything that came, so a dead host loses nothing it sent."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)        # Ctrl-C is the host's: it stops the run, then us
    incoming, conn = Connection(os.dup(0), writable=False), Connection(os.dup(1), readable=False)
    os.dup2(2, 1)                                       # a stray print must not land in the replies
    sink = _FileSink(TrialFiles(**incoming.recv()))
    conn.send(("ready",))
    host_gone = False
    while True:
        try:
            blob = incoming.recv_bytes()
        except (EOFError, OSError):
            host_gone = True
            break
        if not blob:
            break
        if sink.error is None and sink.write([schemas.unpack(item) for item in pickle.loads(blob)], None):
            _tell(conn, ("error", sink.error))
    told = sink.error
    counts, error = sink.close()
    if error and error != told:                         # finishing the files failed
        _tell(conn, ("error", error))
    if host_gone:       # no one to tell but the operator: what the files hold
        print(f"scara-hil log writer: the host is gone; {counts['trial_cycles']} cycles in "
              f"{counts['trials']} trial files finished in {sink.files.folder}"
              + (f" ({error})" if error else ""), file=sys.stderr, flush=True)
    _tell(conn, ("done", counts))


def _tell(conn, message) -> None:
    try:
        conn.send(message)
    except OSError:
        pass        # the host is gone


def run_metadata(experiment, run_id: str, rig: str, gains, input_delay: int | None = None) -> dict[str, str]:
    """What a reader needs to interpret a trial without the configuration at hand (input_delay:
    the cycles the rig holds a command back, for `identify`)."""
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
        **({"input_delay": str(input_delay)} if input_delay is not None else {}),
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
