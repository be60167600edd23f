"""`replay --can-out`: the logged frames sent again onto a bus at their recorded timing, so a
driver (host or drive side) can be tested against recorded traffic."""
from __future__ import annotations

import time
from pathlib import Path

import can
from tqdm import tqdm

from .export import iter_trials, to_message

DIRECTIONS = ("all", "rx", "tx")     # rx: what the host received (the drives' side); tx: the host's


def resend(paths: list[Path], bus: can.BusABC, *, speed: float = 1.0, direction: str = "all",
           progress: bool = False) -> dict:
    """Send each logged frame at (its time − the first frame's time) / speed after the start.
    Returns frames sent and the largest lateness against that schedule (s)."""
    if speed <= 0:
        raise ValueError(f"--speed must be positive, got {speed}")
    sent, latest, start, first = 0, 0.0, None, None
    bar = tqdm(desc="can-out", unit="frame", disable=not progress, leave=False)
    try:
        for log in iter_trials(paths):
            for frame in log.messages.get("/can", []):
                if frame["error_frame"] or (direction != "all" and frame["direction"] != direction):
                    continue
                if start is None:
                    start, first = time.perf_counter(), frame["timestamp"]
                due = start + (frame["timestamp"] - first) / speed
                wait = due - time.perf_counter()
                if wait > 0:
                    time.sleep(wait)
                else:
                    latest = max(latest, -wait)
                msg = to_message(frame)
                msg.timestamp = 0.0
                bus.send(msg)
                sent += 1
                bar.update()
    finally:
        bar.close()
    return {"frames_sent": sent, "max_late_s": latest}
