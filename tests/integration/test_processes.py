"""firmware-sim as its own process and scara-hil run against it, over python-can's
udp_multicast interface on loopback (the vcan version of this runs in tests/vcan/, issue 6)."""
import json
import os
import random
import signal
import subprocess
import sys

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


def run_host(config, out, *extra):
    return subprocess.run([sys.executable, "-m", "scara_hil.cli", "run", str(config), "--trials", "2",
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
    assert "[FAIL] drives" in proc.stderr and "never booted" in proc.stderr and "not arming" in proc.stderr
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
