"""The logs of a run over the virtual bus: they reproduce the run's summary, hold the frames that
crossed the wire, and can be exported and sent again."""
import re
import subprocess
import sys
import uuid
from collections import defaultdict
from dataclasses import replace

import can
import numpy as np
import pytest

from scara_hil.analysis.log_replay import replay
from scara_hil.analysis.summary import read_summary
from scara_hil.trial.columns import trial_rows
from scara_hil.control.controller import gains_for
from scara_hil.device.can_device import CanDevice
from scara_hil.log import FrameTap, RunLog, read_trial, run_metadata, trial_files
from scara_hil.log.export import write_candump, write_csv
from scara_hil.log.resend import resend
from scara_hil.app.run import run_and_report
from scara_hil.loop.cycles import run_trials
from scara_hil.rig import drives_in_lockstep
from scara_hil.sim import simulate
from tests.conftest import PAPER

SUMMARY_KEYS = ("rms_error_rad", "max_error_rad", "max_abs_z", "peak_torque_nm", "saturated_samples",
                "overruns", "stale_cycles", "timing")


@pytest.fixture(scope="module")
def paced_run(tmp_path_factory, paper):
    out = tmp_path_factory.mktemp("run")
    measure_only = replace(paper.safety, overrun_consecutive=0, overrun_max=0, stale_consecutive=0, stale_max=0)
    # logs, not timing, on trial here
    summary = run_and_report(replace(paper.with_plant(safety=measure_only), trials=3), out)
    assert summary["stopped_by"] is None, summary["stopped_by"]
    return out, summary


def test_replaying_a_runs_logs_gives_the_runs_own_figures(paced_run):
    out, _ = paced_run
    run = read_summary(out / "summary.json")
    replayed = replay(out).summary
    assert len(replayed["trials"]) == len(run["trials"]) == 3 and not replayed["partial_trials"]
    for ours, theirs in zip(run["trials"], replayed["trials"]):
        for key in SUMMARY_KEYS:
            assert ours[key] == theirs[key], key
    assert {k for k in run["trials"][0]} >= {"index", *SUMMARY_KEYS}
    for key in ("controller", "lambda", "boundary_layer", "learning_filter_hz", "learning_decay"):
        assert replayed[key] == run[key], key          # the settings it ran with, from the logs alone
    assert run["learning_decay"] == {"after_trials": 25, "floor": 0.1}


def test_a_run_leaves_finished_files_and_no_part(paced_run):
    out, summary = paced_run
    assert [p.name for p in trial_files(out)] == [f"trial_{k:04d}.mcap" for k in (1, 2, 3)]
    assert not list(out.glob("*.part")) and summary["logs"]["dropped_records"] == 0
    last = read_trial(out / "trial_0003.mcap")
    kinds = [e["kind"] for e in last.messages["/events"]]
    assert kinds[-1] == "disarmed"
    first = read_trial(out / "trial_0001.mcap")
    assert [e["kind"] for e in first.messages["/events"]][0] == "armed"
    assert first.metadata["controller"] == "learning" and first.metadata["git_revision"]


@pytest.fixture
def logged_rig(paper, tmp_path):
    """The emulator, the host and a third bus that hears everything, on one virtual channel."""
    channel = f"logs-{uuid.uuid4().hex[:8]}"
    bus = replace(paper.bus, channel=channel, boot_timeout=0.3, feedback_timeout=0.1)
    exp = replace(paper.with_plant(bus=bus), trials=2)
    sniffer = can.Bus(interface="virtual", channel=channel)
    metadata = run_metadata(exp, "logs", "test", gains_for(exp, CanDevice.input_delay))
    with RunLog(tmp_path / "run", exp.samples_per_trial, metadata) as log, \
            drives_in_lockstep(exp, echo_own_frames=True, boot=False) as (host_bus, emulator):
        device = CanDevice(exp.rig, host_bus, echoes_own_frames=True)
        device.record_frames(FrameTap(log))
        emulator.start()          # after the tap: its boot-up is logged too
        result = run_trials(exp, device, 2, pace=False, log=log)
    heard = []
    while (msg := sniffer.recv(0)) is not None:
        heard.append(msg)
    sniffer.shutdown()
    assert result.fault is None
    yield exp, tmp_path / "run", heard


def by_id(frames):
    out = defaultdict(list)
    for can_id, data in frames:
        out[can_id].append(data)
    return out


def logged_frames(folder):
    return [f for path in trial_files(folder) for f in read_trial(path).messages["/can"]]


def test_the_log_holds_every_frame_that_crossed_the_wire(logged_rig):
    exp, folder, heard = logged_rig
    logged = by_id((f["id"], f["data"]) for f in logged_frames(folder))
    wire = by_id((m.arbitration_id, bytes(m.data).hex()) for m in heard)
    assert set(logged) == set(wire)
    for can_id, sequence in wire.items():
        if 0x700 <= can_id <= 0x77F:          # heartbeats go on after the host stops listening
            assert logged[can_id] == sequence[:len(logged[can_id])] and len(sequence) - len(logged[can_id]) <= 3
        else:                                 # same frames, same order, no gaps
            assert logged[can_id] == sequence, hex(can_id)


def test_each_cycle_has_its_commands_sync_and_feedback(logged_rig):
    """Frames carry the loop's cycle when the bus thread hands them over: cycle k's, or k + 1's
    when the loop has already moved on (unpaced, it does at once)."""
    exp, folder, _ = logged_rig
    cycles = 2 * exp.samples_per_trial
    frames = logged_frames(folder)
    for can_id in (0x201, 0x202, 0x80):
        tags = [f["cycle"] for f in frames if f["id"] == can_id and f["direction"] == "tx" and f["cycle"] >= 0]
        assert len(tags) >= cycles                              # the last ones: the disarm's
        assert all(k <= tag <= k + 1 for k, tag in enumerate(tags[:cycles])), hex(can_id)
    per_cycle = defaultdict(lambda: defaultdict(set))
    for f in frames:
        per_cycle[f["cycle"]][f["direction"]].add(f["id"])
    late = [k for k in range(2 * exp.samples_per_trial) if not {0x181, 0x182, 0x281, 0x282} <= per_cycle[k]["rx"]]
    assert len(late) <= 0.02 * 2 * exp.samples_per_trial    # a TPDO may land in the next cycle on a busy machine


def test_candump_export_reads_back_as_the_logged_frames(logged_rig, tmp_path):
    _, folder, _ = logged_rig
    path = tmp_path / "frames.log"
    count = write_candump(trial_files(folder), path, "vcan0")
    line = re.compile(r"^\((\d+\.\d{6})\) vcan0 ([0-9A-F]{3})#([0-9A-F]*)( [TR])?$")     # candump -L
    parsed = [line.match(text) for text in path.read_text().splitlines()]
    assert all(parsed) and len(parsed) == count
    frames = logged_frames(folder)
    assert [(int(m[2], 16), m[3].lower()) for m in parsed] == [(f["id"], f["data"]) for f in frames]
    assert all(abs(float(m[1]) - f["timestamp"]) < 1e-6 for m, f in zip(parsed, frames))


def test_csv_export_has_one_file_per_channel_with_every_cycle(logged_rig, tmp_path):
    exp, folder, _ = logged_rig
    written = write_csv(trial_files(folder), tmp_path / "csv")
    names = {p.name for p in written}
    assert {"joint_state.csv", "error.csv", "torque.csv", "timing.csv", "can.csv", "events.csv"} <= names
    rows = (tmp_path / "csv" / "error.csv").read_text().splitlines()
    assert rows[0] == "segment,trial,cycle,time_s,log_time_ns,e_j1,e_j2,ed_j1,ed_j2,z_j1,z_j2"      # load_run's names
    assert len(rows) == 1 + 2 * exp.samples_per_trial


def test_can_out_sends_the_recorded_frames_again_in_order(logged_rig):
    _, folder, _ = logged_rig
    channel = f"out-{uuid.uuid4().hex[:8]}"
    with can.Bus(interface="virtual", channel=channel) as out, can.Bus(interface="virtual", channel=channel) as rx:
        sent = resend(trial_files(folder), out, speed=100.0, direction="rx")
        received = []
        while (msg := rx.recv(0)) is not None:
            received.append((msg.arbitration_id, bytes(msg.data).hex()))
    expected = [(f["id"], f["data"]) for f in logged_frames(folder) if f["direction"] == "rx"]
    assert sent["frames_sent"] == len(expected) and received == expected


def test_simulate_a_direct_run_and_its_replay_agree(paper, tmp_path):
    """Three paths to the same figures: the compiled simulation, the loop through the direct
    device (logged), and the replay of those logs."""
    exp = replace(paper, trials=3)
    simulated = trial_rows(simulate(exp, record=False, rig="direct").metrics)
    run = run_and_report(exp, tmp_path, rig="direct", pace=False)
    replayed = replay(tmp_path).summary
    for sim, ran, again in zip(simulated, run["trials"], replayed["trials"], strict=True):
        for key in ("rms_error_rad", "max_error_rad", "max_abs_z", "peak_torque_nm", "torque_hf_rms_nm",
                    "tau_o_hf_rms_nm"):
            # the loop's Q-filter product may sum in another order than the engine's: 1e-8
            np.testing.assert_allclose(ran[key], sim[key], rtol=1e-8, atol=1e-12, err_msg=key)
            assert again[key] == ran[key]


def test_an_unpaced_runs_replay_counts_no_overrun_as_the_run_counted_none(paper, tmp_path, monkeypatch):
    """An unpaced cycle has no deadline: one far longer than a period is slack below zero, not
    an overrun. The replay of the logs says what the run said, where it used to count it as one."""
    import time
    from scara_hil.control.controller import Controller
    step = Controller.step

    def one_slow_cycle(self, k, *args):
        if k == 100:
            time.sleep(4 * paper.sample_period)     # past any deadline a paced cycle would have had
        return step(self, k, *args)
    monkeypatch.setattr(Controller, "step", one_slow_cycle)
    run = run_and_report(replace(paper, trials=1), tmp_path, rig="direct", pace=False)
    replayed = replay(tmp_path).summary
    [ran], [again] = run["trials"], replayed["trials"]
    assert ran["timing"]["work_us"]["max"] > 1e6 * paper.sample_period      # the slow cycle: past a period
    assert ran["overruns"] == again["overruns"] == 0 and again["timing"] == ran["timing"]


def cli(*args):
    return subprocess.run([sys.executable, "-m", "scara_hil.cli", *map(str, args)], capture_output=True,
                          text=True, timeout=120)


def test_compare_sets_two_runs_side_by_side(paced_run, tmp_path):
    out, _ = paced_run
    result = cli("replay", "--no-progress", "--compare", out, out, "--report", tmp_path)
    assert result.returncode == 0, result.stderr
    rms_rows = [line for line in result.stdout.splitlines() if line.startswith("last trial RMS")]
    assert len(rms_rows) == 2 and all(line.rstrip().endswith("1.00") for line in rms_rows)
    assert (tmp_path / "compare_rms_by_trial.png").stat().st_size > 10_000


def test_replay_report_writes_the_summary_and_plots(paced_run, tmp_path):
    out, _ = paced_run
    result = cli("replay", "--no-progress", out, "--report", tmp_path)
    assert result.returncode == 0, result.stderr
    assert "convergence: RMS error fell" in result.stdout
    assert read_summary(tmp_path / "summary.json")["trials"] == replay(out).summary["trials"]
    ran = read_summary(out / "summary.json")["trials"]
    for key in ("torque_hf_rms_nm", "tau_o_hf_rms_nm"):           # vibration, recomputed from the logs
        assert [t[key] for t in replay(out).summary["trials"]] == [t[key] for t in ran], key
    for name in ("trial_001.png", "trial_003.png", "rms_by_trial.png", "max_z_by_trial.png", "timing_by_trial.png",
                 "hf_torque_by_trial.png", "spectrum_trial_003.png"):
        assert (tmp_path / name).stat().st_size > 10_000, name


def test_an_unwritable_run_folder_is_refused_before_the_drives_move(tmp_path):
    (tmp_path / "taken").write_text("a file where the run folder should go")
    result = cli("run", PAPER, "--trials", "1", "--no-progress", "--out", tmp_path / "taken")
    assert result.returncode == 2 and "cannot write in" in result.stderr, result.stderr
    assert "Traceback" not in result.stderr
