"""firmware-sim as its own process and scara-hil run against it, over python-can's
udp_multicast interface on loopback (the vcan version of this runs in tests/vcan/, issue 6)."""
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from tests.conftest import PAPER, ROOT


@pytest.fixture
def bus_config(tmp_path):
    data = yaml.safe_load(PAPER.read_text())
    group = f"239.74.{random.randint(1, 250)}.{random.randint(1, 250)}"
    # A group and a port of its own: Linux delivers a port's multicast to every socket on it.
    data["bus"].update(interface="udp_multicast", channel=group, feedback_timeout=0.02,
                       options={"port": random.randint(40000, 60000)})
    data["bus"]["defaults"]["drive"] = str(ROOT / "drivers" / "scara_joint_drive.yaml")
    path = tmp_path / "udp.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def start_emulator(config):
    proc = subprocess.Popen([sys.executable, "-m", "firmware_sim.cli", str(config)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    line = proc.stdout.readline()
    assert "firmware-sim: drives [1, 2]" in line, line + proc.stderr.read()
    return proc


def run_host(config, out, *extra, trials=2):
    return subprocess.run([sys.executable, "-m", "scara_hil.cli", "run", str(config), "--trials", str(trials),
                           "--no-pacing", "--no-progress", "--out", str(out), *extra],
                          capture_output=True, text=True, timeout=120, env={**os.environ})


def test_run_against_the_emulator_in_another_process(bus_config, tmp_path):
    emulator = start_emulator(bus_config)
    try:
        proc = run_host(bus_config, tmp_path / "run")
    finally:
        emulator.send_signal(signal.SIGTERM)
        assert emulator.wait(10) == 0                    # SIGTERM: a clean stop
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert "udp_multicast" in summary["rig"]
    first, second = summary["trials"]
    assert second["rms_error_rad"][0] < first["rms_error_rad"][0]    # learning across the process boundary
    assert second["frames_sent"] == 1200 and second["frames_received"] > 0


def test_no_drives_on_the_bus_is_a_clear_error(bus_config, tmp_path):
    proc = run_host(bus_config, tmp_path / "none")
    assert proc.returncode == 4                       # doctor, before arming
    [line] = proc.stderr.strip().splitlines()[-1:]    # one line, the failed check last
    assert line.startswith("scara-hil: not arming") and "the first drives: " in line and "never booted" in line
    assert "[ok]" not in proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "none").exists()
    # past the doctor, the refused start itself: one line of reason, no thread left reading the bus
    proc = run_host(bus_config, tmp_path / "forced", "--override-doctor")
    assert proc.returncode == 3 and "drives not ready" in proc.stderr and "never booted" in proc.stderr
    assert "Traceback" not in proc.stderr and "Exception in thread" not in proc.stderr, proc.stderr


def test_doctor_explains_a_ready_rig_and_a_dry_run_goes_up_and_back(bus_config, tmp_path):
    emulator = start_emulator(bus_config)
    try:
        doctor = subprocess.run([sys.executable, "-m", "scara_hil.cli", "doctor", str(bus_config)],
                                capture_output=True, text=True, timeout=60)
        dry = subprocess.run([sys.executable, "-m", "scara_hil.cli", "run", str(bus_config), "--dry-run"],
                             capture_output=True, text=True, timeout=60)
    finally:
        emulator.send_signal(signal.SIGTERM)
        emulator.wait(10)
    assert doctor.returncode == 0, doctor.stdout + doctor.stderr
    for check in ("[ok] drives", "[ok] heartbeats", "[ok] torque limits", "ready to arm"):
        assert check in doctor.stdout, doctor.stdout
    assert dry.returncode == 0, dry.stderr
    assert "unknown -> operation enabled" in dry.stdout


# -- bus.emulator.spawn: scara-hil starts the drives as its own child process (configs/rig-process.yaml)

@pytest.fixture
def spawn_config(tmp_path):
    """rig-process on the child's sync clock, unpaced: the figures do not depend on the scheduler."""
    path = tmp_path / "spawn.yaml"
    path.write_text(yaml.safe_dump({"extends": str(ROOT / "configs" / "rig-process.yaml"),
                                    "bus": {"emulator": {"clock": "sync"}}}))
    return path


def _child_gone(pid: int, seconds: float = 10.0) -> bool:
    """True once `pid` has exited (or is a zombie nobody reaps), within `seconds`."""
    deadline = time.monotonic() + seconds
    while True:
        try:
            if Path(f"/proc/{pid}/stat").read_text().split(") ")[1].startswith("Z"):
                return True
        except FileNotFoundError:
            return True
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)


def _start_host(config, out, trials):
    """scara-hil run in its own process; returns it and the pid of the drives' process it started."""
    host = subprocess.Popen([sys.executable, "-m", "scara_hil.cli", "run", str(config), "--trials", str(trials),
                             "--no-pacing", "--no-progress", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = host.stdout.readline()
    assert line.startswith("drives: firmware-sim process "), line + host.stderr.read()
    return host, int(line.split()[3])


def _first_trial_done(out, host, seconds: float = 60.0) -> None:
    deadline = time.monotonic() + seconds
    rows = out / "trials.jsonl"
    while not (rows.exists() and rows.read_text().count("\n") >= 1):
        assert host.poll() is None and time.monotonic() < deadline, host.stderr.read()
        time.sleep(0.05)


def test_run_starts_the_drives_in_a_child_process_and_stops_them(spawn_config, tmp_path):
    proc = run_host(spawn_config, tmp_path / "run")
    assert proc.returncode == 0, proc.stderr
    pid = int(proc.stdout.splitlines()[0].split()[3])
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert f"local:ff11::5ca:4111, drives in process {pid}" in summary["rig"]
    assert summary["doctor"]["passed"]                      # the same checks as a real rig, before arming
    first, second = summary["trials"]
    assert second["rms_error_rad"][0] < first["rms_error_rad"][0] and second["stale_cycles"] == 0
    assert _child_gone(pid, 0.0)                            # stopped and reaped before the host exits


def test_the_drives_process_ends_when_the_host_is_killed(spawn_config, tmp_path):
    host, pid = _start_host(spawn_config, tmp_path / "run", 50)
    _first_trial_done(tmp_path / "run", host)               # killed while cycling, drives enabled
    host.send_signal(signal.SIGKILL)
    host.wait(10)
    assert _child_gone(pid), "firmware-sim outlived its host"


def test_a_host_whose_drives_process_dies_stops_safely(spawn_config, tmp_path):
    host, pid = _start_host(spawn_config, tmp_path / "run", 50)
    _first_trial_done(tmp_path / "run", host)
    os.kill(pid, signal.SIGKILL)                            # the drives vanish mid-trial
    _, err = host.communicate(timeout=60)
    assert host.returncode == 3, err
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["stopped_by"].startswith(("stale", "heartbeat")), summary["stopped_by"]
    assert "run stopped safely" in err and "Traceback" not in err


def test_drives_that_cannot_start_are_a_clear_error(tmp_path):
    config = tmp_path / "nowhere.yaml"
    config.write_text(yaml.safe_dump({"extends": str(ROOT / "configs" / "rig-process.yaml"),
                                      "bus": {"interface": "socketcan", "channel": "nosuchcan0",
                                              "emulator": {"clock": "sync"}}}))    # unpaced: its clock is SYNC's
    proc = run_host(config, tmp_path / "run", trials=1)
    assert proc.returncode == 3, proc.stderr
    assert "the emulated drives did not start: firmware-sim exited" in proc.stderr
    assert "cannot open socketcan:nosuchcan0" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("interface", ["local", "udp_multicast"])
def test_the_log_keeps_each_host_frame_once_as_sent(spawn_config, tmp_path, interface):
    """local echoes the host's frames marked as sent; udp_multicast hands them back marked as
    received, and they are dropped (the tap records each when sent): on neither is a frame
    logged twice or counted as unknown."""
    from scara_hil.log import read_trial, trial_files

    config = tmp_path / f"{interface}.yaml"
    config.write_text(yaml.safe_dump({"extends": str(spawn_config), "bus": {"interface": interface}}))
    proc = run_host(config, tmp_path / "run", trials=1)
    assert proc.returncode == 0, proc.stderr
    trial = read_trial([p for p in trial_files(tmp_path / "run") if p.name == "trial_0001.mcap"][0])
    frames = trial.messages["/can"]
    host_ids = {0x000, 0x080, 0x201, 0x202, 0x601, 0x602, 0x77F}
    assert not [f for f in frames if f["id"] in host_ids and f["direction"] == "rx"]
    syncs = [f["cycle"] for f in frames if f["id"] == 0x080]
    assert syncs == list(range(400)) + [399]           # one per cycle, and the disarm's zero-torque cycle
    assert {0x181, 0x182, 0x281, 0x282} <= {f["id"] for f in frames if f["direction"] == "rx"}
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["trials"][0]["bus_events"].get("unknown_frames", 0) == 0


@pytest.mark.parametrize("interface, channel", [("local", "ff11::5ca:4177"), ("udp_multicast", "239.74.163.9")])
def test_a_run_refused_before_its_trials_leaves_no_thread_reading_a_shut_bus(paper, tmp_path, monkeypatch,
                                                                            interface, channel):
    """The log refuses to start after the device (and its bus reader) exists: the reader is
    joined before the bus is shut, so no thread dies with a traceback at shutdown."""
    import threading
    from dataclasses import replace

    from scara_hil.app.run import run_and_report
    from scara_hil.log import LogError, RunLog

    def refused(self, *args, **kwargs):
        raise LogError("refused for the test: the log cannot start")

    died = []
    monkeypatch.setattr(threading, "excepthook", died.append)
    monkeypatch.setattr(RunLog, "open", refused)
    bus = replace(paper.bus, interface=interface, channel=channel, emulator=replace(paper.bus.emulator, spawn=False))
    before = set(threading.enumerate())
    with pytest.raises(LogError, match="refused for the test"):
        run_and_report(paper.with_plant(bus=bus), tmp_path / "run", pace=False)
    assert not died, [f"{d.thread.name}: {d.exc_type.__name__}: {d.exc_value}" for d in died]
    assert not [t.name for t in set(threading.enumerate()) - before if t.is_alive()]


def test_the_simulation_reference_uses_the_units_the_drives_report(bus_config, tmp_path):
    """A lab's drives with other units than the emulator values its configuration inherited:
    summary.json's simulation_reference models the drives the host read, not those values."""
    from scara_hil.config import load_experiment
    from scara_hil.sim import simulate
    from scara_hil.trial.columns import trial_rows

    data = yaml.safe_load(bus_config.read_text())
    data["bus"].setdefault("emulator", {}).update(rated_torque=[50.0, 10.0], encoder_counts=[1024, 1024])
    lab = tmp_path / "lab-drives.yaml"              # what the drives on the bus really are
    lab.write_text(yaml.safe_dump(data))
    emulator = start_emulator(lab)
    try:
        proc = run_host(bus_config, tmp_path / "run")     # the host's file: the inherited values
    finally:
        emulator.send_signal(signal.SIGTERM)
        emulator.wait(10)
    assert proc.returncode == 0, proc.stderr
    reference = json.loads((tmp_path / "run" / "summary.json").read_text())["simulation_reference"]

    def predicted(config):
        return trial_rows(simulate(load_experiment(config), trials=2, record=False, rig="can").metrics)[-1]
    assert reference == predicted(lab)
    assert reference != predicted(bus_config)          # the inherited values predict another run
