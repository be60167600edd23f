"""Optional real-time set-up where the OS allows it; reports what was asked and what was granted."""
from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os

MCL_CURRENT, MCL_FUTURE = 1, 2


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
