"""Where a command's figures are drawn: in worker processes, one per CPU (up to MAX_WORKERS),
so that each figure's layout and rasterising (~0.2 s) run on another CPU beside the computing
instead of after it. The workers are forked from one server process, itself forked when the
command starts its work: it imports matplotlib (~0.45 s of CPU) once, beside the computing, and
its workers have it from it (forked from the command, each imported it again, on the same two
CPUs the command computed on). A job names its function, in analysis/plots.py or as
"package.module:function" under scara_hil, and its arguments (arrays, summaries) are pickled
to a worker: the command itself never imports matplotlib. Without fork, or on one CPU, the
figures are drawn here, one after the other. Work a command would otherwise do serially
meanwhile (reading a run's trial files) can go to the same workers (map).
"""
from __future__ import annotations

import contextlib
import gc
import multiprocessing
import os
import signal
import threading
from importlib import import_module
from multiprocessing import util
from pathlib import Path

TRACKING_PLOT = "position_tracking.png"     # the figure a control engineer looks at first
MAX_WORKERS = 4
SERVER_EXIT_S = 2.0         # for the workers' server to end its pool once the command closed the pipe


class Drawing:
    def __init__(self, workers: int | None = None):
        """workers: at most this many (default one per CPU): fewer where the command's own work
        wants the CPUs while the figures wait (a sweep's pool)."""
        self.jobs: list[tuple] = []                 # not handed to a worker yet
        self._drawing: list = []                    # handed over: their results, waited for in draw()
        self._pool = None
        self._workers = min(workers or MAX_WORKERS, os.cpu_count() or 1)

    def start(self) -> Drawing:
        """Fork the workers' server now: it imports the plots while the caller goes on
        computing. numpy first, which the command imports too: the server inherits it."""
        if self._pool is None and (os.cpu_count() or 1) > 1 and "fork" in multiprocessing.get_all_start_methods():
            import numpy  # noqa: F401
            self._pool = _Workers(self._workers)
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
        for number in drawing:
            self._pool.result(number)               # a worker's exception is raised here

    def _hand_over(self) -> None:
        jobs, self.jobs = self.jobs, []
        self._drawing += [self._pool.submit(_draw, job) for job in jobs]

    def map(self, function, items):
        """function(item) for each item, in order, in the workers while they wait for figures
        (a replay's trial files): in this process where there are none. function: a module's."""
        items = list(items)
        if self._pool is None or len(items) < 2:
            return map(function, items)
        numbers = [self._pool.submit(function, item) for item in items]
        return (self._pool.result(number) for number in numbers)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.close()
            self._pool = None

    def __enter__(self) -> Drawing:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def lent(drawing: Drawing | None):
    """`with lent(drawing) as figures:` the caller's Drawing, left open for it to close, or one
    of the block's own, closed after it."""
    return contextlib.nullcontext(drawing) if drawing is not None else Drawing()


class _Workers:
    """The workers and their server, forked from the command: the server imports the plots,
    forks a multiprocessing.Pool of `count` from itself, relays each job to it and each result
    (or exception) back through one pipe, and ends with the command's end of it, its pool with
    it (a worker sees its pool's queue closed)."""

    def __init__(self, count: int):
        context = multiprocessing.get_context("fork")
        self._pipe, theirs = context.Pipe()
        # not daemonic, which could not have the pool's children; the pipe is closed before
        # multiprocessing joins its children at the interpreter's exit, so the server ends there too
        self._server = context.Process(target=_serve, args=(theirs, self._pipe, count), name="scara-hil figures")
        self._server.start()
        theirs.close()
        self._finalizer = util.Finalize(self, self._pipe.close, exitpriority=10)
        self._sent = 0
        self._results: dict[int, tuple] = {}

    def submit(self, function, item) -> int:
        """function(item) in a worker; the number to ask result() for."""
        self._pipe.send((self._sent, function, item))
        self._sent += 1
        return self._sent - 1

    def result(self, number: int):
        while number not in self._results:
            try:
                done, value, error = self._pipe.recv()
            except EOFError:
                raise RuntimeError(f"the figure workers' server ended ({self._server.exitcode}) "
                                   "before it had drawn everything") from None
            self._results[done] = (value, error)
        value, error = self._results.pop(number)
        if error is not None:
            raise error
        return value

    def close(self) -> None:
        self._finalizer()                       # the pipe: the server ends its pool and itself
        self._server.join(SERVER_EXIT_S)
        if self._server.exitcode is None:       # still drawing (Ctrl-C): its workers see it go
            self._server.terminate()
            self._server.join()


def _serve(pipe, commands_end, count: int) -> None:
    commands_end.close()                        # this copy too, or the command's close would not end it
    _set_up_server()
    sending = threading.Lock()                  # the pool's result thread and this one

    def reply(number: int, value, error) -> None:
        with sending, contextlib.suppress(OSError):     # the command has closed the pipe (Ctrl-C)
            pipe.send((number, value, error))
    with multiprocessing.get_context("fork").Pool(count) as pool:
        while True:
            try:
                number, function, item = pipe.recv()
            except (EOFError, OSError):         # closed; reset where replies were left unread
                return
            pool.apply_async(function, (item,), callback=lambda value, n=number: reply(n, value, None),
                             error_callback=lambda error, n=number: reply(n, None, error))


def _set_up_server() -> None:
    """The server's set-up, which its workers inherit. Ctrl-C is the command's to handle (it
    closes the workers), not each worker's traceback; and SIGTERM ends the server and a worker,
    as close() and the pool's terminate() expect, whatever handler the command had when it
    forked them (Ray's driver keeps one of its own, the loop's raises Terminated). What they
    inherited is then frozen out of their collector: a figure's allocations set off collections
    that walked the command's whole heap (numba, canopen, the run's objects), copying its pages
    on write: ~0.1 s of each figure drawn after a run."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    from . import plots  # noqa: F401
    gc.freeze()


def _draw(job: tuple) -> None:
    name, path, *args = job
    module, _, function = name.rpartition(":")
    home = import_module(f"scara_hil.{module}" if module else f"{__package__}.plots")
    getattr(home, function)(path, *args)     # the Figure stays in the worker: only the file is wanted
