"""The run's log as the loop sees it: records put without waiting, written by a process so that
the control loop never waits on disk and shares its interpreter with almost none of the logging.

The loop `put`s plain tuples (see schemas) into a bounded queue and returns at once; when the
queue is full the record is dropped and counted, and the drop is written as an event. A
thread drains the queue in the cycle's slack (woken as a cycle ends, it stops before the next
release unless it is falling behind) and sends each batch to the writer process (child.py),
which writes the trial files (files.py).
"""
from __future__ import annotations

import logging
import shutil
import threading
import time
from collections import deque
from pathlib import Path

from . import schemas
from .child import ProcessSink
from .files import FileSink, LogError, TrialFiles

log = logging.getLogger("scara_hil.log")
UNPACED_WAKE_EVERY = 32         # cycles of an unpaced loop between wake-ups of the writer thread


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
        self._sink: FileSink | ProcessSink | None = None
        self._ready = threading.Event()      # set by the writer thread once its sink can write
        self._start_error: LogError | None = None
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
        self._sink = (FileSink(TrialFiles(**self._files_args, live=self.live)) if self.in_thread
                      else ProcessSink(self._files_args))
        self._stop = False
        self._ready.clear()
        self._thread = threading.Thread(target=self._work, name="mcap-writer", daemon=True)
        self._thread.start()
        return self

    def ready(self) -> None:
        """Return once the writer can write (its process started: the loop asks before arming,
        so the process's start runs beside the drives'); a writer that cannot is a LogError."""
        self._ready.wait()
        if self._start_error is not None:
            raise self._start_error

    @property
    def process_id(self) -> int | None:
        """The writer process's pid (None: the log is written by a thread of this process)."""
        return self._sink.process.pid if isinstance(self._sink, ProcessSink) else None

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
        try:
            if isinstance(sink, ProcessSink):
                sink.wait_ready()           # here: only this thread talks to the process
        except LogError as exc:
            self._start_error, self.error = exc, str(exc)
            return
        finally:
            self._ready.set()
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


