"""A process's real-time set-up, for the host's loop and the emulated drives alike: SCHED_FIFO
where the OS allows it (reported as asked and granted), CPU pinning, locked memory, and no
timer slack. Below both (loop/realtime.py, firmware_sim/cli.py), importing neither."""
from __future__ import annotations

import ctypes
import ctypes.util
import os

MCL_CURRENT, MCL_FUTURE = 1, 2
# Linux lets a sleep of an ordinary thread end up to 50 µs late (its timer slack) to batch
# wake-ups; the loop's thread asks for 1 ns: its releases are what it is for.
TIMER_SLACK_NS = 1
PR_SET_TIMERSLACK, PR_GET_TIMERSLACK = 29, 30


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
