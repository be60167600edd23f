"""The process set-up a run asks for, all undone when it ends: real-time scheduling where the
OS allows it (reported as asked and granted), a short GIL switch interval, no timer slack,
SIGTERM as a Fault, and the garbage collector kept out of the cycles."""
from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import gc
import os
import signal
import sys
import threading
from collections.abc import Iterator

from ..scheduling import TIMER_SLACK_NS, setup, timer_slack


# Other threads (bus dispatch, emulator, log writer) hand the GIL back within this, not after
# Python's default 5 ms: the loop waits at most this long for it when it wakes.
GIL_SWITCH_INTERVAL = 0.0001
LOG_WRITER_BELOW = 10     # the log's writer process: this far below the loop's priority


@contextlib.contextmanager
def tuned_process(safety, paced: bool = True) -> Iterator["Realtime"]:
    """For the run's duration: safety's real-time set-up for the calling (loop) thread, then
    for whatever else the cycle waits on (Realtime.cover), the short switch interval, SIGTERM
    raising Terminated in the main thread (the loop makes it a Fault: the safe path). All of it
    undone at the end: a test or notebook runs on in an ordinary process. An unpaced loop has
    no deadline and uses a whole CPU: it keeps the ordinary scheduler (a SCHED_FIFO thread
    that never sleeps starves the machine), and so do the child processes (run_trials covers
    them only when paced); its other threads (heartbeats) are covered. Nor does it lock its
    memory: a page fault costs it no deadline, and mlockall faulted in the whole process first
    (~0.4 s of an unpaced run's start)."""
    rt = Realtime(safety.rt_priority, safety.rt_cpu, safety.rt_lock_memory and paced, loop_thread=paced)
    restore_signal = _fault_on_sigterm()
    interval = sys.getswitchinterval()
    sys.setswitchinterval(GIL_SWITCH_INTERVAL)
    slack = timer_slack(TIMER_SLACK_NS)
    try:
        yield rt
    finally:
        if slack is not None:
            timer_slack(slack)
        sys.setswitchinterval(interval)
        restore_signal()
        rt.undo()


class Realtime:
    """SCHED_FIFO for everything a cycle waits on, where the OS grants it, reported per thread
    and process. With the GIL the loop needs every thread of its interpreter on time, not only
    its own: a normal-priority thread that holds the GIL when a busy machine preempts it holds
    the loop up until the scheduler runs it again. So the loop thread gets `priority`, every
    other thread of the process (emulated drives, heartbeats, the bus, the trial figures) and
    the emulator's child process `priority − 1`, and the log's writer process, which only has
    to keep up, LOG_WRITER_BELOW lower: above ordinary load, below the cycle."""

    def __init__(self, priority: int = 0, cpu: int | None = None, lock_memory: bool = False, *,
                 loop_thread: bool = True):
        self.priority = priority
        self.report = setup(priority if loop_thread else 0, cpu, lock_memory)
        self.report.update(threads={}, processes={})
        self._locked = lock_memory and self.report["mlockall"]["granted"]
        self._fifo: set[int] = set()         # thread ids put on SCHED_FIFO here, released by undo()
        if priority and loop_thread:
            self._fifo.add(threading.get_native_id())
            self.report["threads"]["MainThread (loop)"] = self.report["sched_fifo"]

    @property
    def granted(self) -> bool:
        """The loop thread runs at SCHED_FIFO."""
        return bool(self.priority) and self.report.get("sched_fifo", {}).get("granted", False)

    def cover(self, processes: dict[str, int | None] | None = None) -> None:
        """Every other thread of this process at priority − 1, `processes` (name → pid: the
        emulator's child at priority − 1, "log writer" LOG_WRITER_BELOW lower), each of their
        threads; call it once the threads exist (after arming), again for ones started since."""
        if not self.priority:
            return
        me, own = os.getpid(), threading.get_native_id()
        for tid in _tasks(me):
            if tid != own:
                self.report["threads"][_thread_name(tid)] = self._grant(tid, self.priority - 1)
        for name, pid in (processes or {}).items():
            if pid is None:
                continue
            priority = max(1, self.priority - (LOG_WRITER_BELOW if name == "log writer" else 1))
            grants = [self._grant(tid, priority) for tid in _tasks(pid)]
            self.report["processes"][f"{name} (pid {pid})"] = grants[0] if grants and all(
                g == grants[0] for g in grants) else {"priority": priority, "granted": False,
                                                      "why": "some threads refused" if grants else "gone"}

    def _grant(self, tid: int, priority: int) -> dict:
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(max(1, priority)))
        except OSError as exc:
            return {"priority": priority, "granted": False, "why": exc.strerror or str(exc)}
        self._fifo.add(tid)
        return {"priority": priority, "granted": True}

    def missing(self) -> str | None:
        """What was asked and not granted, in a few words (None: all granted or nothing asked)."""
        refused = [name for name, grant in [("SCHED_FIFO", self.report.get("sched_fifo")),
                                            ("mlockall", self.report.get("mlockall"))]
                   if grant and not grant["granted"]]
        refused += [name for name, grant in {**self.report["threads"], **self.report["processes"]}.items()
                    if not grant["granted"] and "gone" not in grant.get("why", "")]
        return ", ".join(refused) or None

    def undo(self) -> None:
        """Back to SCHED_OTHER (threads that outlive the run: tqdm's monitor, a notebook's own) and
        the memory unlocked."""
        for tid in self._fifo:
            with contextlib.suppress(OSError):
                os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
        self._fifo.clear()
        if self._locked:
            ctypes.CDLL(None).munlockall()
            self._locked = False


def describe_realtime(report: dict) -> str:
    """A run's real-time report in one line: what was granted to how many threads and processes."""
    fifo = report.get("sched_fifo")
    if not fifo:
        return "none asked"
    grants = [*report.get("threads", {}).values(), *report.get("processes", {}).values()]
    refused = sum(not g["granted"] for g in grants) + (not fifo["granted"])
    return (f"SCHED_FIFO {fifo['asked']} asked: loop {'granted' if fifo['granted'] else 'refused'}, "
            f"{len(report.get('threads', {}))} threads and {len(report.get('processes', {}))} processes covered"
            + (f", {refused} refused" if refused else "")
            + (f"; mlockall {'granted' if report['mlockall']['granted'] else 'refused'}" if "mlockall" in report else ""))



def _tasks(pid: int) -> list[int]:
    try:
        return sorted(int(tid) for tid in os.listdir(f"/proc/{pid}/task"))
    except OSError:
        return []


def _thread_name(tid: int) -> str:
    for thread in threading.enumerate():
        if thread.native_id == tid:
            return thread.name
    try:
        with open(f"/proc/self/task/{tid}/comm") as f:
            return f"{f.read().strip()} (tid {tid})"
    except OSError:
        return f"tid {tid}"


@contextlib.contextmanager
def collector_frozen(enabled: bool) -> Iterator[None]:
    """gc frozen after the warm-up and collected only between trials (collect_garbage)."""
    if not enabled:
        yield
        return
    freeze_collector()
    try:
        yield
    finally:
        release_collector()


class Terminated(BaseException):
    """SIGTERM, raised in the main thread wherever it is; the loop makes it Fault("sigterm").
    A BaseException, as KeyboardInterrupt is: raised inside a library, an `except Exception`
    there must not turn the stop into that library's error (python-can's udp_multicast wraps
    whatever its unpacking raises as a CanOperationError: the run then stopped as a bus error,
    or, where a bus error is tolerated, not at all)."""


def _fault_on_sigterm():
    if threading.current_thread() is not threading.main_thread():
        return lambda: None

    def handler(signum, frame):
        raise Terminated()
    previous = signal.signal(signal.SIGTERM, handler)
    return lambda: signal.signal(signal.SIGTERM, previous)


def freeze_collector() -> None:
    """After warm-up: everything alive now is never scanned again, and no collection runs in
    the cycle (the loop collects between trials, outside the deadlines' way). What warm-up left
    is collected first, the young generations only: a full collection walked the whole heap
    (~130 000 objects of numba, canopen, the configuration: 0.1 s of every run's start) for
    garbage that, frozen, waits for the run's end."""
    gc.collect(1)
    gc.freeze()
    gc.disable()


def collect_garbage() -> float:
    """One collection of the objects created since the freeze (cyclic garbage would otherwise
    pile up over a long run); returns its duration in s (frozen objects are not scanned)."""
    import time
    start = time.perf_counter()
    gc.collect()
    return time.perf_counter() - start


def release_collector() -> None:
    gc.enable()
    gc.unfreeze()
