"""Where a command's figures are drawn: in worker processes, one per CPU (up to MAX_WORKERS),
forked when the command starts its work, so that importing matplotlib (~0.45 s) and each
figure's layout and rasterising (~0.25 s) run on another CPU beside the computing instead of
after it. A job names its function, in analysis/plots.py or as "package.module:function" under
scara_hil, and its arguments (arrays, summaries) are pickled to a worker: the command itself
never imports matplotlib. Without fork, or on one CPU, the figures are drawn here, one after
the other. Work a command would otherwise do
serially meanwhile (reading a run's trial files) can go to the same workers (map).
"""
from __future__ import annotations

import contextlib
import gc
import multiprocessing
import os
import signal
from importlib import import_module
from pathlib import Path

TRACKING_PLOT = "position_tracking.png"     # the figure a control engineer looks at first
MAX_WORKERS = 4


class Drawing:
    def __init__(self, workers: int | None = None):
        """workers: at most this many (default one per CPU): fewer where the command's own work
        wants the CPUs while the figures wait (a sweep's pool)."""
        self.jobs: list[tuple] = []                 # not handed to a worker yet
        self._drawing: list = []                    # handed over: their results, waited for in draw()
        self._pool = None
        self._workers = min(workers or MAX_WORKERS, os.cpu_count() or 1)

    def start(self) -> Drawing:
        """Fork the workers now: they import the plots while the caller goes on computing. numpy
        first, which the command imports too: each worker inherits it rather than importing it
        again (~0.1 s of CPU each, on the CPUs the command is computing on)."""
        if self._pool is None and (os.cpu_count() or 1) > 1 and "fork" in multiprocessing.get_all_start_methods():
            import numpy  # noqa: F401
            self._pool = multiprocessing.get_context("fork").Pool(self._workers, initializer=_worker_ready)
        return self

    def add(self, plot: str, path: Path, *args) -> None:
        """plot: a function of analysis/plots.py by name, or "study.figures:heatmap", called as
        plot(path, *args). Started at once where the workers run, while the caller goes on."""
        self.jobs.append((plot, path, *args))
        if self._pool is not None:
            self._hand_over()

    def draw(self) -> None:
        """Draw every figure added so far, and return when all are written."""
        if len(self.jobs) > 1:
            self.start()
        if self._pool is None:
            jobs, self.jobs = self.jobs, []
            for job in jobs:
                _draw(job)
        self._hand_over()
        drawing, self._drawing = self._drawing, []
        for result in drawing:
            result.get()                            # a worker's exception is raised here

    def _hand_over(self) -> None:
        jobs, self.jobs = self.jobs, []
        self._drawing += [self._pool.apply_async(_draw, (job,)) for job in jobs]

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


def lent(drawing: Drawing | None):
    """`with lent(drawing) as figures:` the caller's Drawing, left open for it to close, or one
    of the block's own, closed after it."""
    return contextlib.nullcontext(drawing) if drawing is not None else Drawing()


def _worker_ready() -> None:
    """Ctrl-C is the command's to handle (it closes the pool), not each worker's traceback; and
    SIGTERM ends a worker, as the pool's terminate() expects, whatever handler the command had
    when it forked it (Ray's driver keeps one of its own, the loop's raises Terminated).
    What the worker inherited is then frozen out of its collector: a figure's allocations set
    off collections that walked the command's whole heap (numba, canopen, the run's objects),
    copying its pages on write: ~0.1 s of each figure drawn after a run."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    from . import plots  # noqa: F401
    gc.freeze()


def _draw(job: tuple) -> None:
    name, path, *args = job
    module, _, function = name.rpartition(":")
    home = import_module(f"scara_hil.{module}" if module else f"{__package__}.plots")
    getattr(home, function)(path, *args)     # the Figure stays in the worker: only the file is wanted
