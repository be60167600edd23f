"""The log's writer process and its protocol: each batch of records, as the loop built them
(schemas' rows), pickled as one message on a pipe; the child encodes, compresses and writes
(files.py). If the host dies, the child finishes the files with what it was sent."""
from __future__ import annotations

import os
import pickle
import signal
import subprocess
import sys
import time
from multiprocessing.connection import Connection

from .files import FileSink, LogError, TrialFiles

WRITER_START_HANG_S = 600.0     # the writer process not ready after this long: hung, not slow


class ProcessSink:
    """Each batch, pickled as it is, as one message to the writer process: a child
    `python -c` on pipes (not multiprocessing's spawn, which would import the user's own
    __main__ again in the child and run a script without a main guard twice)."""

    def __init__(self, files_args: dict):
        self.process = subprocess.Popen([sys.executable, "-c", "from scara_hil.log.child import write_in_child; "
                                         "write_in_child()"], stdin=subprocess.PIPE, stdout=subprocess.PIPE)
        self.out = Connection(os.dup(self.process.stdin.fileno()), readable=False)
        self.back = Connection(os.dup(self.process.stdout.fileno()), writable=False)
        self.process.stdin.close()
        self.process.stdout.close()
        self.error = None
        self.started_error = None       # set when it never started: close() then waits for nothing
        try:
            self.out.send(files_args)
        except OSError:         # the child died already: wait_ready says how (its exit status)
            pass

    def wait_ready(self) -> None:
        """Until the child has opened its files (its imports: ~0.3 s, run while the host starts
        the drives). A slow machine makes a slow start, not a failure: the child's imports took
        over a minute in CI's emulated-CPU VM beside other work. It is waited for while it lives;
        the bound only guards a hang."""
        started = time.monotonic()
        while ((reply := self._receive(timeout=1.0)) is None and self.error is None
               and self.process.poll() is None):
            if time.monotonic() - started > WRITER_START_HANG_S:
                self._refuse(f"the log's writer process did not start in {WRITER_START_HANG_S:.0f} s")
        if reply != ("ready",):
            self.process.kill()
            self._refuse(f"the log's writer process did not start (exit status {self.process.wait()})")

    def _refuse(self, reason: str):
        """Killed: nothing more is said to it or waited for (a grandchild may hold its pipes)."""
        self.process.kill()
        self.error = self.started_error = reason
        raise LogError(reason)

    def write(self, batch: list, until: float | None) -> str | None:
        if batch and not self.error:
            try:
                self.out.send_bytes(pickle.dumps(batch, protocol=5))
            except OSError:
                self.error = f"the log's writer process ended (exit status {self.process.poll()})"
        if not self.error and self.back.poll():
            self._receive()
        return self.error

    def close(self) -> tuple[dict, str | None]:
        counts = {"messages": 0, "trials": 0, "moves": []}
        if self.started_error is not None:
            self.out.close()
            self.back.close()
            return counts, self.error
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
    sink = FileSink(TrialFiles(**incoming.recv()))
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
        if sink.error is None and sink.write(pickle.loads(blob), None):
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


