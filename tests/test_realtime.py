"""The real-time set-up covers everything the cycle waits on, is undone after the run, and a
refusal or a busy machine is said in words (issue 22)."""
import os
import subprocess
import sys
import threading
import time
from dataclasses import replace

import pytest

from scara_hil.device.direct import DirectDevice
from scara_hil.loop import realtime
from scara_hil.loop.cycles import run_trials
from tests.conftest import fifo_granted


def policy(tid: int) -> tuple[int, int]:
    return os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority


needs_fifo = pytest.mark.skipif(not fifo_granted(), reason="SCHED_FIFO not granted to this user (CI runs as root)")


@needs_fifo
def test_the_loop_its_threads_and_its_child_processes_run_fifo_and_return_to_normal_after():
    stop = threading.Event()
    helper = threading.Thread(target=stop.wait, name="helper")
    helper.start()
    children = {name: subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
                for name in ("firmware-sim", "log writer")}
    loop_tid = []

    def loop():
        loop_tid.append(threading.get_native_id())
        rt = realtime.Realtime(20)
        try:
            rt.cover({name: child.pid for name, child in children.items()})
            assert policy(loop_tid[0]) == (os.SCHED_FIFO, 20)
            assert policy(helper.native_id) == (os.SCHED_FIFO, 19)
            assert policy(threading.main_thread().native_id) == (os.SCHED_FIFO, 19)
            assert policy(children["firmware-sim"].pid) == (os.SCHED_FIFO, 19)
            assert policy(children["log writer"].pid) == (os.SCHED_FIFO, 20 - realtime.LOG_WRITER_BELOW)
            assert rt.report["threads"]["helper"] == {"priority": 19, "granted": True}
            assert rt.report["threads"]["MainThread (loop)"]["granted"]
            assert set(rt.report["processes"]) == {f"{n} (pid {c.pid})" for n, c in children.items()}
            assert rt.missing() is None
        finally:
            rt.undo()
        for tid in (loop_tid[0], helper.native_id, threading.main_thread().native_id,
                    *(c.pid for c in children.values())):
            assert policy(tid) == (os.SCHED_OTHER, 0)
    errors = []
    runner = threading.Thread(target=lambda: _catch(loop, errors), name="loop")
    runner.start()
    runner.join()
    stop.set()
    helper.join()
    for child in children.values():
        child.kill()
        child.wait()
    assert not errors, errors[0]


def _catch(fn, errors):
    try:
        fn()
    except BaseException as exc:      # re-raised in the test's thread
        errors.append(exc)


def test_an_unpaced_loop_keeps_the_ordinary_scheduler():
    """No deadline and a whole CPU of work: SCHED_FIFO on it would starve the machine."""
    rt = realtime.Realtime(20, loop_thread=False)
    try:
        assert policy(threading.get_native_id())[0] == os.SCHED_OTHER
        assert "MainThread (loop)" not in rt.report["threads"]
    finally:
        rt.undo()


class Recording(DirectDevice):
    def __init__(self, experiment, said):
        super().__init__(experiment)
        self.said = said

    def arm(self):
        self.said.append("armed")
        super().arm()


def test_a_refused_realtime_set_up_is_said_in_one_line_before_arming(paper, monkeypatch):
    def refuse(*args):
        raise PermissionError(1, "Operation not permitted")
    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    said = []
    exp = replace(paper, trials=1)
    result = run_trials(exp, Recording(exp, said), 1, pace=True, say=said.append)
    assert result.fault is None
    assert len(said) == 2 and said[1] == "armed"
    assert said[0].startswith("real-time set-up not granted: SCHED_FIFO")
    assert 'README "Timing"' in said[0] and "CAP_SYS_NICE" in said[0]
    assert result.realtime["sched_fifo"] == {"asked": paper.safety.rt_priority, "granted": False,
                                             "why": "[Errno 1] Operation not permitted"}


class Stalling(DirectDevice):
    """Each exchange from cycle 100 on takes 4 ms: a loop that cannot hold its 2.5 ms period."""

    def __init__(self, experiment):
        super().__init__(experiment)
        self.cycles = 0

    def exchange(self, tau):
        self.cycles += 1
        if self.cycles > 100:
            time.sleep(0.004)
        return super().exchange(tau)


def test_an_overrun_stop_says_how_busy_the_machine_was_and_what_to_do(paper):
    exp = replace(paper, trials=2)
    result = run_trials(exp, Stalling(exp), 2, pace=True)
    assert result.fault is not None and result.fault.kind == "overrun"
    message = str(result.fault)
    assert message.startswith("overrun: 8 consecutive")
    assert f"on {os.cpu_count()} CPUs at load " in message and 'README "Timing"' in message
    assert "--no-pacing on the emulated rig" in message


def test_an_unpaced_run_counts_no_overruns(paper):
    """No deadline, so no overrun, however long a cycle takes (it reported thousands)."""
    exp = replace(paper, trials=1)
    result = run_trials(exp, Stalling(exp), 1, pace=False)
    assert result.fault is None
    assert result.trials[0].overruns == 0
    assert result.trials[0].timing["slack_us"]["min"] < 0          # the slow cycles are still seen
