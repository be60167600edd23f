"""firmware-sim as a child process: the drives in their own interpreter, as on a lab rig where
they are other computers. The parent starts it, waits for its ready line, and stops it with
SIGTERM; if the parent dies instead, the child's stdin closes and it stops by itself."""
from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from scara_hil.errors import RIG, ScaraHilError

READY = "firmware-sim: drives"        # the first line the child prints once its drives are up
START_TIMEOUT_S = 60.0                 # a cold start compiles the plant (numba) before it is ready


class EmulatorProcessError(ScaraHilError, RuntimeError):
    """The child did not come up: its reason, from its own error output."""
    exit_status = RIG
    headline = "drives not ready: "


class EmulatorProcess:
    """`firmware-sim CONFIG --until-stdin-closes ...` with its output kept in a temporary file
    (shown when it fails). A context manager: started on entry, stopped on exit."""

    def __init__(self, config: str | Path, *, interface: str, channel: str, options: dict, period: float,
                 clock: str | None = None):
        self.args = [sys.executable, "-m", "firmware_sim.cli", str(config), "--until-stdin-closes",
                     "--interface", interface, "--channel", channel, "--period", repr(period)]
        self.args += [a for key, value in options.items() for a in ("--option", f"{key}={value}")]
        self.args += ["--clock", clock] if clock else []
        self.proc: subprocess.Popen | None = None
        self.ready_line = ""

    def start(self) -> "EmulatorProcess":
        self._errors = tempfile.TemporaryFile("w+")
        self.proc = subprocess.Popen(self.args, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._errors,
                                     text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
        deadline = time.monotonic() + START_TIMEOUT_S
        while not self.ready_line.startswith(READY):
            left = deadline - time.monotonic()
            ready, _, _ = select.select([self.proc.stdout], [], [], max(left, 0.0))
            line = self.proc.stdout.readline() if ready else ""
            if not line:
                # end of its output: it is exiting, though perhaps not reaped yet (poll() alone raced)
                why = self._exited() if ready else f"not ready after {START_TIMEOUT_S:g} s"
                self.stop()
                errors = self.errors()
                self._errors.close()
                raise EmulatorProcessError(f"firmware-sim {why}: {errors or 'no error output'}")
            self.ready_line = line.strip()
        return self

    def _exited(self) -> str:
        try:
            self.proc.wait(timeout=5)
            return "exited"
        except subprocess.TimeoutExpired:
            return "closed its output"

    @property
    def pid(self) -> int:
        return self.proc.pid

    def errors(self) -> str:
        """The child's error output so far, its last lines."""
        self._errors.seek(0)
        return " | ".join(self._errors.read().strip().splitlines()[-5:])

    def stop(self, timeout: float = 5.0) -> int | None:
        """SIGTERM (its drives shut down cleanly), then SIGKILL if it hangs; its exit status."""
        proc = self.proc
        if proc is None or proc.poll() is not None:
            return proc.returncode if proc else None
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        for pipe in (proc.stdin, proc.stdout):
            pipe.close()
        return proc.returncode

    def __enter__(self) -> "EmulatorProcess":
        return self if self.proc else self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
        self._errors.close()
