"""Where a command's figures are drawn: in worker processes, one per CPU (up to MAX_WORKERS),
forked when the command starts its work, so that importing matplotlib (~0.45 s) and each
figure's layout and rasterising (~0.25 s) run on another CPU beside the computing instead of
after it. A job names its function in analysis/plots.py and its arguments (arrays, summaries)
are pickled to a worker: the command itself never imports matplotlib. Without fork, or on one
CPU, the figures are drawn here, one after the other. Work a command would otherwise do
serially meanwhile (reading a run's trial files) can go to the same workers (map).
"""
from __future__ import annotations

import multiprocessing
import os
import signal
from pathlib import Path

TRACKING_PLOT = "position_tracking.png"     # the figure a control engineer looks at first
MAX_WORKERS = 4


class Drawing:
    def __init__(self):
        self.jobs: list[tuple] = []
        self._pool = None

    def start(self) -> Drawing:
        """Fork the workers now: they import the plots while the caller goes on computing."""
        workers = min(MAX_WORKERS, os.cpu_count() or 1)
        if self._pool is None and workers > 1 and "fork" in multiprocessing.get_all_start_methods():
            self._pool = multiprocessing.get_context("fork").Pool(workers, initializer=_worker_ready)
        return self

    def add(self, plot: str, path: Path, *args) -> None:
        """plot: the name of a function of analysis/plots.py, called as plot(path, *args)."""
        self.jobs.append((plot, path, *args))

    def draw(self) -> None:
        """Draw every figure added so far, and return when all are written."""
        jobs, self.jobs = self.jobs, []
        if len(jobs) > 1:
            self.start()
        if self._pool is None:
            for job in jobs:
                _draw(job)
        else:
            self._pool.map(_draw, jobs, chunksize=1)

    def map(self, function, items):
        """function(item) for each item, in order, in the workers while they wait for figures
        (a replay's trial files): in this process where there are none. function: a module's."""
        items = list(items)
        if self._pool is None or len(items) < 2:
            return map(function, items)
        return self._pool.imap(function, items, chunksize=1)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.terminate()
            self._pool.join()
            self._pool = None

    def __enter__(self) -> Drawing:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _worker_ready() -> None:
    """Ctrl-C is the command's to handle (it closes the pool), not each worker's traceback."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from . import plots  # noqa: F401


def _draw(job: tuple) -> None:
    from . import plots

    name, path, *args = job
    getattr(plots, name)(path, *args)     # the Figure stays in the worker: only the file is wanted
