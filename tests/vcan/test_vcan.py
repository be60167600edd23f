"""The stack on a real kernel SocketCAN interface (vcan0): firmware-sim and scara-hil as separate
processes, candump (can-utils) recording the bus, and the faults that need separate processes.

Run by .ci/vcan-stage (natively where the kernel has vcan, otherwise in a micro-VM)."""
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import can
import pytest

from firmware_sim import ArmEmulator
from scara_hil.analysis.log_replay import replay
from scara_hil.config import load_experiment, load_plant
from scara_hil.log import read_trial, trial_files
from tests.conftest import ROOT, children_of, logs_after_host_kill, wait_gone

CONFIG = ROOT / "configs" / "ci-vcan.yaml"
CHANNEL = os.environ.get("SCARA_HIL_VCAN", "vcan0")
CANDUMP_LINE = re.compile(r"^\((\d+\.\d+)\) (\S+) ([0-9A-F]{3,8})#([0-9A-F]*)")


def start_emulator(*extra):
    proc = subprocess.Popen([sys.executable, "-m", "firmware_sim.cli", str(CONFIG), "--interface", "socketcan",
                             "--channel", CHANNEL, *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = proc.stdout.readline()
    assert "firmware-sim: drives [1, 2]" in line, line + proc.stderr.read()
    return proc


def written(folder: Path, pattern: str) -> bool:
    """Whether the host has written a file like `pattern` in its run folder yet. Starting, it
    makes the folder to probe it and removes it again until the run writes: Path.glob raises
    (Python 3.11) when the folder goes between its check and its scan."""
    try:
        return any(folder.glob(pattern))
    except FileNotFoundError:
        return False


def host(out, *extra, **popen):
    return subprocess.Popen([sys.executable, "-m", "scara_hil.cli", "run", str(CONFIG), "--no-progress",
                             "--no-pacing", "--out", str(out), *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True,
                            **popen)


def stop(proc, sig=signal.SIGTERM, timeout=30):
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        return proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


@pytest.fixture(scope="module")
def learning_run(tmp_path_factory):
    """A full learning run over vcan0, recorded by candump from before the host starts."""
    out = Path(os.environ["SCARA_HIL_VCAN_OUT"]) if os.environ.get("SCARA_HIL_VCAN_OUT") else \
        tmp_path_factory.mktemp("vcan-run")
    out.mkdir(parents=True, exist_ok=True)
    capture = out / "candump.log"
    dump = subprocess.Popen(["candump", "-L", CHANNEL], stdout=open(capture, "w"), stderr=subprocess.PIPE)
    emulator = start_emulator()
    started = time.monotonic()
    try:
        run = host(out / "run")
        stdout, stderr = run.communicate(timeout=1800)
    finally:
        stop(emulator)
        stop(dump, signal.SIGINT)
    return out, run.returncode, stdout, stderr, time.monotonic() - started


def test_kernel_and_interface(capsys):
    details = subprocess.run(["ip", "-details", "link", "show", CHANNEL], capture_output=True, text=True)
    assert details.returncode == 0 and "vcan" in details.stdout, details.stderr
    with capsys.disabled():
        print(f"\nkernel {os.uname().release}; {CHANNEL}: {details.stdout.split(chr(10))[0].strip()}")


def test_a_learning_run_over_vcan_converges(learning_run, capsys):
    out, code, stdout, stderr, wall = learning_run
    assert code == 0, stderr
    summary = json.loads((out / "run" / "summary.json").read_text())
    assert summary["rig"] == f"can (socketcan:{CHANNEL})" and summary["stopped_by"] is None
    rms = [t["rms_error_rad"] for t in summary["trials"]]
    assert len(rms) == load_experiment(CONFIG).trials
    assert rms[-1][0] < rms[0][0] / 10 and rms[-1][1] < rms[0][1] / 10, rms
    hf = summary["trials"][-1]["torque_hf_rms_nm"]     # the kernel bus as clean as the simulator's CAN model
    predicted = summary["simulation_reference"]["torque_hf_rms_nm"]
    assert all(h < 1.5 * p for h, p in zip(hf, predicted)), (hf, predicted)
    timing = [t["timing"] for t in summary["trials"]]
    with capsys.disabled():
        print(f"\nvcan run, {len(rms)} trials ({summary['cycles']} cycles, unpaced) in {summary['wall_time_s']:.0f} s "
              f"= {summary['cycles'] / summary['wall_time_s']:.0f} cycles/s: RMS error "
              f"trial 1 {rms[0][0]:.3g}, {rms[0][1]:.3g} rad -> trial {len(rms)} "
              f"{rms[-1][0]:.3g}, {rms[-1][1]:.3g} rad "
              f"({rms[0][0] / rms[-1][0]:.0f}x, {rms[0][1] / rms[-1][1]:.0f}x); torque above 20 Hz "
              f"{hf[0]:.3g}, {hf[1]:.3g} N·m (simulate: {predicted[0]:.3g}, {predicted[1]:.3g})")
        phases = {p: sorted(t["phases_us"][p]["p50"] for t in timing)[len(timing) // 2] for p in timing[0]["phases_us"]}
        print(f"loop timing in the VM (median of the trials' medians): cycle work "
              f"{sorted(t['work_us']['p50'] for t in timing)[len(timing) // 2]:.0f} µs "
              f"({', '.join(f'{p} {v:.0f}' for p, v in phases.items())}); p99 "
              f"{sorted(t['work_us']['p99'] for t in timing)[len(timing) // 2]:.0f} µs; stale cycles "
              f"{sum(t['stale_cycles'] for t in summary['trials'])}")


def candump_frames(path):
    """candump -L lines decoded here, independently of python-can: (µs timestamp, id, data hex)."""
    frames = []
    for line in path.read_text().splitlines():
        match = CANDUMP_LINE.match(line)
        assert match, line
        frames.append((round(float(match[1]) * 1e6), int(match[3], 16), match[4].lower()))
    return frames


def test_candump_saw_the_frames_of_the_log_in_the_same_order(learning_run, capsys):
    """candump is the kernel's view, the MCAP log the host's, and both sockets get each frame's
    kernel timestamp (candump truncates it to the µs, the log keeps it as a float: ±2 µs).
    Over the log's span (the doctor's start-up before it is in the capture only) each id's
    frames must be the same, in the same order, at the same time, with none missing on either
    side. Frames two CPUs queued at once can reach two sockets in either order: that is
    counted, not failed."""
    out, code, *_ = learning_run
    assert code == 0
    logged = [(f["timestamp"] * 1e6, f["id"], f["data"]) for path in trial_files(out / "run")
              for f in read_trial(path).messages["/can"]]
    assert logged, "no frames in the log"
    first, last = min(f[0] for f in logged) - 1, max(f[0] for f in logged) + 1
    dumped = [f for f in candump_frames(out / "candump.log") if first <= f[0] <= last]
    by_id = {}
    for source, frames in (("dump", dumped), ("log", logged)):
        for t, can_id, data in frames:
            by_id.setdefault(can_id, {"dump": [], "log": []})[source].append((t, data))
    mismatches = 0
    for seen in by_id.values():
        mismatches += abs(len(seen["dump"]) - len(seen["log"]))
        mismatches += sum(a[1] != b[1] or abs(a[0] - b[0]) > 2.0 for a, b in zip(seen["dump"], seen["log"]))
    swapped = sum(a[1:] != b[1:] for a, b in zip(dumped, logged))
    with capsys.disabled():
        print(f"\ncandump vs MCAP log: {len(logged)} frames compared (id, data, kernel timestamp), mismatches: "
              f"{mismatches}; {swapped} positions where simultaneous frames reached the two sockets in the "
              f"other order")
    assert mismatches == 0 and len(dumped) == len(logged)


def test_host_killed_the_drives_stop_on_their_own(tmp_path, capsys):
    plant = load_plant(CONFIG)
    bus = can.Bus(interface="socketcan", channel=CHANNEL)
    emu = ArmEmulator(plant, bus).start()
    run = host(tmp_path / "run", "--trials", "50")
    try:
        deadline = time.monotonic() + 300
        while not (emu.syncs > 300 and all(d.applied_torque for d in emu.drives)) and time.monotonic() < deadline:
            assert run.poll() is None, run.stderr.read()
            time.sleep(0.01)
        writer = children_of(run.pid)            # the log's writer process
        killed = time.monotonic()
        run.kill()
        while any(d.applied_torque for d in emu.drives) and time.monotonic() < killed + 10:
            time.sleep(0.001)
        elapsed = time.monotonic() - killed
        assert all(d.applied_torque == 0 for d in emu.drives) and all(d.aborted_at is not None for d in emu.drives)
        with capsys.disabled():
            print(f"\nhost SIGKILLed over vcan: drives at zero torque {elapsed * 1e3:.0f} ms later "
                  f"(SYNC timeout {plant.safety.drive_sync_timeout * 1e3:g} ms)")
        assert elapsed < plant.safety.drive_sync_timeout + 0.5
        # the writer outlives the host: it finishes the files with every cycle it was sent
        assert writer and wait_gone(writer, timeout=60)
        logs_after_host_kill(tmp_path / "run", run.stderr.read(), emu.syncs, load_experiment(CONFIG).samples_per_trial)
    finally:
        stop(run, signal.SIGKILL)
        emu.stop()
        bus.shutdown()


def test_emulator_killed_the_host_stops_safely_with_its_logs_readable(tmp_path):
    emulator = start_emulator()
    run = host(tmp_path / "run", "--trials", "50")
    try:
        deadline = time.monotonic() + 300
        while not written(tmp_path / "run", "trial_0002.mcap*") and time.monotonic() < deadline:
            assert run.poll() is None, run.stderr.read()
            time.sleep(0.05)
        emulator.kill()
        stdout, stderr = run.communicate(timeout=120)
    finally:
        stop(emulator, signal.SIGKILL)
        stop(run, signal.SIGKILL)
    assert run.returncode == 3, stderr
    assert "stopped safely" in stderr and "Traceback" not in stderr
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["stopped_by"].split(":")[0] in ("stale", "heartbeat", "drive")
    replayed = replay(tmp_path / "run").summary
    assert replayed["trials"] and not list((tmp_path / "run").glob("*.part"))
    assert replayed["trials"][0]["rms_error_rad"] == summary["trials"][0]["rms_error_rad"]


def sync_intervals(sync_source: str, period: float, cycles: int) -> list[float]:
    """Drive the rig `cycles` times at zero torque with the SYNC from the host loop (paced by
    its own clock) or from the kernel's broadcast manager; another socket records the SYNCs."""
    import numpy as np
    from dataclasses import replace

    from scara_hil.rig import open_rig
    exp = load_experiment(CONFIG)
    exp = exp.with_plant(sample_period=period, bus=replace(exp.bus, sync_source=sync_source))
    stamps = []
    with can.Bus(interface="socketcan", channel=CHANNEL, can_filters=[{"can_id": 0x80, "can_mask": 0x7FF}]) as spy:
        with open_rig(exp, "can", 1) as (device, _):
            device.open()
            device.arm()
            try:
                start = time.perf_counter()
                for k in range(cycles):
                    if sync_source == "host":
                        time.sleep(max(0.0, start + k * period - time.perf_counter()))
                    device.exchange(np.zeros(2))
            finally:
                device.disarm()
                device.close()
        while (msg := spy.recv(0.2)) is not None:
            stamps.append(msg.timestamp)
    return list(np.diff(stamps[5:cycles]))       # the cycles proper: not the disarm's


def test_sync_from_the_kernel_broadcast_manager_against_the_loops_own(capsys):
    import numpy as np
    emulator = start_emulator()
    period, cycles = 0.05, 120
    try:
        figures = {source: np.array(sync_intervals(source, period, cycles)) for source in ("host", "kernel")}
    finally:
        stop(emulator)
    with capsys.disabled():
        print(f"\nSYNC period accuracy at {period * 1e3:g} ms in the VM ({cycles} cycles each):")
        for source, dt in figures.items():
            dev = np.abs(dt - period) * 1e6
            print(f"  {source:6s} mean {dt.mean() * 1e3:.3f} ms, std {dt.std() * 1e6:.0f} µs, "
                  f"p99 |dev| {np.percentile(dev, 99):.0f} µs, max |dev| {dev.max():.0f} µs")
    for dt in figures.values():
        assert len(dt) >= cycles - 10 and abs(dt.mean() - period) < 0.05 * period


def test_a_bus_off_error_frame_on_the_kernel_bus_stops_the_run_safely(tmp_path):
    """An error frame as a CAN controller reports bus-off (CAN_ERR_BUSOFF), put on vcan0 by
    another socket: the host decodes it, faults and stops the drives."""
    emulator = start_emulator()
    run = host(tmp_path / "run", "--trials", "50")
    try:
        deadline = time.monotonic() + 300
        while not written(tmp_path / "run", "trial_0001.mcap*") and time.monotonic() < deadline:
            assert run.poll() is None, run.stderr.read()
            time.sleep(0.05)
        with can.Bus(interface="socketcan", channel=CHANNEL) as other:
            other.send(can.Message(arbitration_id=0x040, data=bytes(8), is_error_frame=True, is_extended_id=False))
        stdout, stderr = run.communicate(timeout=120)
    finally:
        stop(run, signal.SIGKILL)
        stop(emulator)
    assert run.returncode == 3 and "bus-off" in stderr, stderr
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["stopped_by"].startswith("bus:")
    events = [e for path in trial_files(tmp_path / "run") for e in read_trial(path).messages["/events"]]
    assert any(e["kind"] == "bus_error" and "bus-off" in e["message"] for e in events)
    assert events[-1]["kind"] == "disarmed"
