"""The trial log: what goes in comes out, a dead host loses nothing it sent, a crash of both
keeps what was flushed, bad input is refused in plain words, a full disk is a fault and a full queue is counted."""
import os
import re
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.writer import Writer

from scara_hil.device.direct import DirectDevice
from scara_hil.log import LogError, RunLog, read_trial, schemas, trial_files
from scara_hil.log.files import TrialFile
from scara_hil.loop.cycles import run_trials

M = 40          # cycles per trial in the synthetic logs
META = {"run_id": "t", "rig": "test", "controller": "learning", "lambda": "0.0", "alpha": "1.0",
        "samples_per_trial": str(M), "sample_period": "0.0025", "trajectory_period": "0.1",
        "torque_limit": "[1, 1]", "gains": "{}", "git_revision": "x", "versions": "{}", "config": "c.yaml"}


def cycle_record(k: int):
    rng = np.random.default_rng(k)
    pair = lambda: rng.normal(size=2)            # noqa: E731
    return schemas.CycleRecord(k, 10**18 + k * 2_500_000, pair(), pair(), pair(), bool(k % 7 == 0), pair(), pair(), pair(),
                               pair(), pair(), pair(), pair(), pair(), pair(), bool(k % 5 == 0), float(k),
                               rng.normal(size=10), pair())


def timing_record(k: int):
    return schemas.TimingRecord(k, 10**18 + k * 2_500_000, 1e-5 * (k % 9), 2.5e-3, (1e-4, 2e-5, 3e-6, 4e-6),
                                1e-3 - 1e-3 * (k % 13 == 0) * 2, k % 13 == 0)


def write_run(folder: Path, trials: int, **options) -> RunLog:
    with RunLog(folder, M, META, {"c.yaml": b"a: 1\n"}, **options) as log:
        for k in range(trials * M):
            log.cycle = k
            log.put(cycle_record(k))
            log.put(schemas.FrameRecord(k, 10**18 + k, 0x181, bytes([k % 256, 1, 2]), True, False, False))
            log.put(timing_record(k))
        log.event("fault", "test: a fault", kind="test", exit_code=3)
    return log


@pytest.mark.parametrize("in_thread", [False, True], ids=["writer process", "writer thread"])
def test_every_record_comes_back_exactly(tmp_path, in_thread):
    log = write_run(tmp_path, 2, in_thread=in_thread)
    assert log.messages == sum(len(schemas.encode(r)) for k in range(2 * M) for r in (cycle_record(k), timing_record(k))) + 2 * M + 1
    assert [p.name for p in trial_files(tmp_path)] == ["trial_0001.mcap", "trial_0002.mcap"]
    assert log.dropped == 0 and not list(tmp_path.glob("*.part"))
    second = read_trial(tmp_path / "trial_0002.mcap")
    assert second.finished and second.complete and second.trial == 2
    for i, message in enumerate(second.messages["/error"]):
        k = M + i
        r = cycle_record(k)
        assert message["cycle"] == k
        assert message["e"] == (r.q_d - r.q).tolist() and message["ed"] == (r.qd_d - r.qd).tolist()   # bit for bit
        assert message["z"] == r.z.tolist()
    learning = second.messages["/learning"][3]
    assert learning["theta_hat"] == cycle_record(M + 3).theta_hat.tolist()
    assert [f["data"] for f in second.messages["/can"]][:2] == [bytes([40, 1, 2]).hex(), bytes([41, 1, 2]).hex()]
    assert second.messages["/events"][-1]["kind"] == "fault"
    overruns = [m["cycle"] for m in second.messages["/timing"] if m["overrun"]]
    assert overruns == [k for k in range(M, 2 * M) if k % 13 == 0]


HOST_THEN_SIGKILL = """
import os, signal, sys
sys.path.insert(0, sys.argv[1])
from tests.test_log import M, META, cycle_record, timing_record
from scara_hil.log import RunLog
log = RunLog(sys.argv[2], M, META).open()
for k in range(int(sys.argv[3])):
    log.cycle = k
    log.put(cycle_record(k))
    log.end_cycle(timing_record(k))
log._stop = True        # the thread sends what is queued and ends; the writer is not told to stop
log._wake.set()
log._thread.join()
print(log._sink.process.pid, flush=True)
os.kill(os.getpid(), signal.SIGKILL)
"""


def test_the_host_killed_its_writer_finishes_the_files_with_everything_sent(tmp_path):
    from tests.conftest import ROOT, wait_gone
    cycles = 2 * M + M // 2
    host = subprocess.run([sys.executable, "-c", HOST_THEN_SIGKILL, str(ROOT), str(tmp_path), str(cycles)],
                          capture_output=True, text=True, timeout=120)
    assert host.returncode == -9, host.stderr
    assert wait_gone([int(host.stdout)], timeout=30)
    files = trial_files(tmp_path)
    assert [p.name for p in files] == ["trial_0001.mcap", "trial_0002.mcap", "trial_0003.mcap"]
    trials = [read_trial(p) for p in files]
    assert all(t.finished for t in trials) and [t.cycles for t in trials] == [M, M, M // 2]
    assert not list(tmp_path.glob("*.part"))


def test_a_users_script_without_a_main_guard_logs_once(tmp_path):
    """The writer process is started on its own, not by re-importing the caller's __main__ (as
    multiprocessing's spawn would: this script would then run twice, the second time in the child)."""
    from tests.conftest import ROOT
    script = tmp_path / "my_run.py"
    script.write_text(f"""import sys
sys.path.insert(0, {str(ROOT)!r})
from tests.test_log import M, write_run
print("ran", flush=True)
write_run(__import__("pathlib").Path({str(tmp_path / "run")!r}), 1)
""")
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.count("ran") == 1
    assert read_trial(tmp_path / "run" / "trial_0001.mcap").cycles == M


def test_metadata_and_configuration_travel_with_each_trial(tmp_path):
    write_run(tmp_path, 1)
    from mcap.reader import make_reader
    with open(tmp_path / "trial_0001.mcap", "rb") as f:
        reader = make_reader(f)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        attachments = {a.name: a.data for a in reader.iter_attachments()}
        schemas = {s.name for s in reader.get_summary().schemas.values()}
    assert meta["scara_hil.trial"]["trial"] == "1" and meta["scara_hil.trial"]["controller"] == "learning"
    assert attachments == {"c.yaml": b"a: 1\n"}
    assert "scara_hil.CanFrame" in schemas and "scara_hil.Learning" in schemas


def cut_file(tmp_path: Path, groups: int = 8) -> tuple[Path, list[int]]:
    """A trial written in `groups` flushes of 5 cycles: the file, its size once opened, and where
    each group's chunk ends."""
    trial = TrialFile(tmp_path / "trial_0001.mcap", {**META, "trial": "1"}, {})
    opened = os.path.getsize(trial.part)            # header and metadata, flushed when opened
    for g in range(groups):
        for k in range(g * 5, g * 5 + 5):
            for topic, t, data in schemas.encode(cycle_record(k)) + schemas.encode(timing_record(k)):
                trial.write(topic, t, data)
        trial.flush()
    trial.finish()
    from mcap.reader import make_reader
    with open(trial.path, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    return trial.path, opened, sorted(c.chunk_start_offset + c.chunk_length for c in chunks)


@settings(max_examples=25, deadline=None)
@given(fraction=st.floats(0.0, 1.0))
def test_a_file_cut_anywhere_gives_every_cycle_flushed_before_the_cut(tmp_path_factory, fraction):
    path, opened, chunk_ends = cut_file(tmp_path_factory.mktemp("cut"))
    data = path.read_bytes()
    cut = opened + int(fraction * (len(data) - 1 - opened))
    part = path.with_name("trial_0001.mcap.part")
    part.write_bytes(data[:cut])
    recovered = read_trial(part)
    assert not recovered.finished
    assert recovered.cycles == 5 * sum(end <= cut for end in chunk_ends)


def test_unwritable_folder_and_full_disk_are_refused_before_the_run(tmp_path, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    with pytest.raises(LogError, match="cannot write the run's logs"):
        RunLog(blocker / "run", M, META).open()
    import shutil
    usage = shutil.disk_usage(tmp_path)
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage._replace(free=10 << 20))
    with pytest.raises(LogError, match="only 10 MiB free"):
        RunLog(tmp_path / "run", M, META).open()


def test_a_writer_that_cannot_start_refuses_the_run_before_anything_is_enabled(tmp_path, paper, monkeypatch):
    """The writer process starts while the drives come up; the loop waits for it before arming,
    and one that died is a LogError with no torque ever commanded."""
    from scara_hil.log import child as writer_process

    wrapper = tmp_path / "python"
    wrapper.write_text("#!/bin/sh\nexit 7\n")
    wrapper.chmod(0o755)
    monkeypatch.setattr(writer_process.sys, "executable", str(wrapper))
    exp = replace(paper, trials=1)
    armed = []

    class Recording(DirectDevice):
        def arm(self):
            armed.append(True)
            super().arm()
    log = RunLog(tmp_path / "run", exp.samples_per_trial, META).open()
    with pytest.raises(LogError, match=re.escape("did not start (exit status 7)")):
        run_trials(exp, Recording(exp), 1, pace=False, log=log)
    log.close()
    assert armed == []


@pytest.mark.parametrize("in_thread", [False, True], ids=["writer process", "writer thread"])
def test_a_disk_that_fills_during_the_run_is_a_fault_and_the_rig_stops(tmp_path, paper, in_thread):
    """/dev/full answers every write with ENOSPC, as a full disk does."""
    exp = replace(paper, trials=3)
    log = RunLog(tmp_path, exp.samples_per_trial, META, in_thread=in_thread).open()
    (tmp_path / "trial_0001.mcap.part").symlink_to("/dev/full")
    device = DirectDevice(exp)
    result = run_trials(exp, device, 3, pace=False, log=log)
    log.close()
    assert result.fault is not None and result.fault.kind == "log"
    assert "No space left on device" in result.fault.reason
    assert result.cycles < 3 * exp.samples_per_trial


def test_a_full_queue_drops_counts_and_says_so(tmp_path):
    log = RunLog(tmp_path, M, META, queue_size=5)      # writer not started yet: nothing drains the queue
    for k in range(20):
        log.put(cycle_record(k))
    assert log.dropped == 15
    log.open()
    log.close()
    trial = read_trial(tmp_path / "trial_0001.mcap")
    assert trial.cycles == 5
    drops = [e for e in trial.messages["/events"] if e["kind"] == "log_drop"]
    assert drops and drops[-1]["fields"]["total"] == 15


def replay_cli(*args):
    return subprocess.run([sys.executable, "-m", "scara_hil.cli", "replay", "--no-progress", *map(str, args)],
                          capture_output=True, text=True, timeout=60)


def foreign_mcap(path: Path, profile: str = "ros2", channels=("/chatter",), metadata=None) -> Path:
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile=profile, library="someone-else")
        sid = w.register_schema("std_msgs/String", "jsonschema", b"{}")
        for topic in channels:
            w.register_channel(topic, "json", sid)
        if metadata:
            w.add_metadata("scara_hil.trial", metadata)
        w.finish()
    return path


@pytest.mark.parametrize("make, message", [
    (lambda d: (d / "trial_0001.mcap").write_bytes(b"hello, not a log" * 10) and d / "trial_0001.mcap",
     "not an MCAP file"),
    (lambda d: foreign_mcap(d / "x.mcap"), "an MCAP file from another program"),
    (lambda d: foreign_mcap(d / "x.mcap", "scara-hil", ("/joint_state", "/torque", "/timing"), {**META, "trial": "1"}),
     "no /error channel"),
    (lambda d: (d / "empty").mkdir() or d / "empty", "no trial logs"),
    (lambda d: d / "nowhere", "no such file or folder"),
    (lambda d: (d / "trial_0001.mcap").write_bytes(b"") or d / "trial_0001.mcap", "empty file"),
])
def test_bad_input_is_one_clear_line_never_a_traceback(tmp_path, make, message):
    result = replay_cli(make(tmp_path))
    assert result.returncode == 2, result.stderr
    assert message in result.stderr and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_a_truncated_file_is_replayed_with_a_note_of_what_was_lost(tmp_path):
    path, _, chunk_ends = cut_file(tmp_path)
    data = path.read_bytes()
    cut = tmp_path / "cut"
    cut.mkdir()
    (cut / "trial_0001.mcap").write_bytes(data[:chunk_ends[3] + 100])
    result = replay_cli(cut)
    assert result.returncode == 0, result.stderr
    assert "recovered 20 of 40 cycles" in result.stderr and "20 cycles (0.05 s) lost" in result.stderr


@pytest.mark.parametrize("child, guard, outcome", [
    ('sleep 3; exec "$PYTHON" "$@"', 60.0, None),                          # slow: waited for, then it writes
    ("exit 7", 60.0, "did not start (exit status 7)"),                     # dead: said at once, with its status
    ("sleep 60", 2.0, "did not start in 2 s"),                            # hung: killed at the guard
], ids=["slow start", "dies", "hangs"])
def test_the_writer_process_is_waited_for_while_it_lives(tmp_path, monkeypatch, child, guard, outcome):
    """A slow machine makes a slow start, not a failure (the vcan stage's VM took over a minute
    for the child's imports); a child that dies or hangs is a LogError that says which."""
    import time

    from scara_hil.log import child as writer_process

    wrapper = tmp_path / "python"
    wrapper.write_text(f"#!/bin/sh\n{child}\n")
    wrapper.chmod(0o755)
    monkeypatch.setenv("PYTHON", sys.executable)
    monkeypatch.setattr(writer_process.sys, "executable", str(wrapper))
    monkeypatch.setattr(writer_process, "WRITER_START_HANG_S", guard)
    started = time.monotonic()
    if outcome is None:
        write_run(tmp_path / "run", 1)
        assert [p.name for p in sorted((tmp_path / "run").glob("trial_*.mcap"))] == ["trial_0001.mcap"]
        assert time.monotonic() - started >= 3.0        # it did wait for the slow child
    else:
        log = RunLog(tmp_path / "run", M, META).open()       # the process starts: the host goes on
        with pytest.raises(LogError, match=re.escape(outcome)):
            log.ready()                                      # what the loop asks before arming
        log.close()
        assert time.monotonic() - started < guard + 10
