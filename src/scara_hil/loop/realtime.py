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


MCL_CURRENT, MCL_FUTURE = 1, 2
# Other threads (bus dispatch, emulator, log writer) hand the GIL back within this, not after
# Python's default 5 ms: the loop waits at most this long for it when it wakes.
GIL_SWITCH_INTERVAL = 0.0001
# Linux lets a sleep of an ordinary thread end up to 50 µs late (its timer slack) to batch
# wake-ups; the loop's thread asks for 1 ns: its releases are what it is for.
TIMER_SLACK_NS = 1
PR_SET_TIMERSLACK, PR_GET_TIMERSLACK = 29, 30


@contextlib.contextmanager
def tuned_process(safety) -> Iterator[dict]:
    """For the run's duration: safety's real-time set-up (yields what was granted), the short
    switch interval, SIGTERM raising Terminated in the main thread (the loop makes it a Fault: the safe path)."""
    granted = setup(safety.rt_priority, safety.rt_cpu, safety.rt_lock_memory)
    restore_signal = _fault_on_sigterm()
    interval = sys.getswitchinterval()
    sys.setswitchinterval(GIL_SWITCH_INTERVAL)
    slack = timer_slack(TIMER_SLACK_NS)
    try:
        yield granted
    finally:
        if slack is not None:
            timer_slack(slack)
        sys.setswitchinterval(interval)
        restore_signal()


def timer_slack(ns: int) -> int | None:
    """Set the calling thread's timer slack (Linux); the previous value, None where there is none."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        previous = libc.prctl(PR_GET_TIMERSLACK, 0, 0, 0, 0)
        if previous < 0 or libc.prctl(PR_SET_TIMERSLACK, ns, 0, 0, 0) != 0:
            return None
        return previous
    except (OSError, AttributeError):
        return None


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


def setup(priority: int = 0, cpu: int | None = None, lock_memory: bool = False) -> dict:
    """SCHED_FIFO at `priority` (0: leave the scheduler alone), pin to `cpu`, mlockall."""
    report = {}
    if priority:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            report["sched_fifo"] = {"asked": priority, "granted": True}
        except (PermissionError, OSError) as exc:
            report["sched_fifo"] = {"asked": priority, "granted": False, "why": str(exc)}
    if cpu is not None:
        try:
            os.sched_setaffinity(0, {cpu})
            report["cpu_affinity"] = {"asked": cpu, "granted": True}
        except OSError as exc:
            report["cpu_affinity"] = {"asked": cpu, "granted": False, "why": str(exc)}
    if lock_memory:
        libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
        ok = libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0
        report["mlockall"] = {"asked": True, "granted": ok,
                              **({} if ok else {"why": os.strerror(ctypes.get_errno())})}
    return report


def freeze_collector() -> None:
    """After warm-up: everything alive now is never scanned again, and no collection runs in
    the cycle (the loop collects between trials, outside the deadlines' way)."""
    gc.collect()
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
