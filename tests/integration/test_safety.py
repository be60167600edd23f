"""Safety by provoking the fault: what reaches the wire and the plant when things go wrong."""
import os
import random
import signal
import subprocess
import sys
import time
import uuid
from dataclasses import replace

import can
import numpy as np
import pytest
import yaml

from firmware_sim import ArmEmulator
from scara_hil.config import FaultSpec, load_experiment
from scara_hil.control import Controller
from scara_hil.device import DeviceFault
from scara_hil.device.can_device import CanDevice
from scara_hil.device.direct import DirectDevice
from scara_hil.drive.cia402 import State
from scara_hil.loop import realtime
from scara_hil.loop.cycles import run_trials
from tests.conftest import PAPER, ROOT, children_of, logs_after_host_kill, wait_gone


class Sniffer(can.Listener):
    """Every RPDO1 the host puts on the wire: (node, controlword, target torque per mille)."""
    def __init__(self):
        self.rpdos = []

    def on_message_received(self, msg):
        if 0x201 <= msg.arbitration_id <= 0x27F and len(msg.data) == 4:
            cw, torque = np.frombuffer(bytes(msg.data), "<u2")[0], np.frombuffer(bytes(msg.data), "<i2")[1]
            self.rpdos.append((msg.arbitration_id - 0x200, int(cw), int(torque)))


@pytest.fixture
def bench(paper):
    made = []

    def make(faults=(), experiment=paper, **emulator):
        channel = f"safety-{uuid.uuid4().hex[:8]}"
        exp = experiment.with_plant(bus=replace(experiment.bus, channel=channel, boot_timeout=0.3,
                                              feedback_timeout=0.1))     # behaviour, not timing
        buses = [can.Bus(interface="virtual", channel=channel) for _ in range(3)]
        emu = ArmEmulator(exp, buses[0], faults=[FaultSpec.from_dict(f) for f in faults], **emulator).start()
        sniffer = Sniffer()
        notifier = can.Notifier(buses[2], [sniffer], 0.1)
        device = CanDevice(exp.rig, buses[1])
        made.append((device, emu, buses, notifier))
        return exp, emu, device, sniffer
    yield make
    for device, emu, buses, notifier in made:
        device.close()                  # its dispatch thread stopped before its bus is shut
        notifier.stop(1.0)
        emu.stop()
        for bus in buses:
            bus.shutdown()


class Scripted:
    """A controller that says what the test wants at chosen cycles, the paper's otherwise."""
    def __init__(self, experiment, device, script):
        self.inner, self.script = Controller(experiment, input_delay=device.input_delay), script

    def step(self, k, *args):
        out = self.inner.step(k, *args)
        value = self.script(k)
        if value is not None:
            out = replace(out, total=np.array(value, float))
        return out


def max_wire_torque(emulator):
    return [d.max_torque for d in emulator.drives]


def test_absurd_and_nan_commands_never_reach_the_wire_beyond_the_limits(bench, paper):
    no_soft_limits = replace(paper.safety, soft_position=None, soft_velocity=None, max_tracking_error=None)
    exp, emu, dev, sniffer = bench(experiment=paper.with_plant(safety=no_soft_limits))
    script = lambda k: [1e9, -1e9] if 50 <= k < 60 else ([float("nan"), 0.0] if k == 80 else None)
    result = run_trials(exp, dev, 1, pace=False, controller=Scripted(exp, dev, script))
    assert result.fault is not None and result.fault.kind == "nan"
    assert result.cycles == 80                    # the NaN cycle itself never completed
    limits = dict(zip(exp.bus.nodes, max_wire_torque(emu)))
    assert len(sniffer.rpdos) >= 80 * 2
    assert all(abs(torque) <= limits[node] for node, _, torque in sniffer.rpdos)
    assert any(abs(torque) == limits[node] for node, _, torque in sniffer.rpdos)    # clamped, not dropped
    assert sniffer.rpdos[-1][2] == 0 and sniffer.rpdos[-2][2] == 0          # the safe end: zero torque
    assert all(d.applied_torque == 0 and d.state is not State.OPERATION_ENABLED for d in emu.drives)


def test_a_joint_driven_toward_its_limit_faults_before_it(bench, paper):
    position_only = replace(paper.safety, soft_velocity=None, max_tracking_error=None)
    exp, emu, dev, _ = bench(experiment=paper.with_plant(safety=position_only))
    soft_high = exp.safety.soft_position[0, 1]
    result = run_trials(exp, dev, 3, pace=False, controller=Scripted(exp, dev, lambda k: [60.0, 0.0]))
    assert result.fault is not None and result.fault.kind == "limit"
    assert "joint 1" in result.fault.reason and "soft limits" in result.fault.reason
    q1 = emu.physics.state[0]
    assert soft_high < q1 < soft_high + 0.1       # caught in the cycle it crossed (≈ q̇·T past it)
    assert all(d.applied_torque == 0 for d in emu.drives)


@pytest.mark.parametrize("fault, kind, reason", [
    ({"kind": "drop", "ids": [0x182], "at": 100}, "stale", "consecutive stale"),
    ({"kind": "corrupt", "ids": [0x281], "at": 100}, "stale", "consecutive stale"),
    # TPDOs held back far past the feedback timeout (10 waits): the stale policy ends the run
    # before the first late one arrives. (A delay of about one wait would be ambiguous: PDOs
    # carry no sequence number, so a late TPDO landing in the next cycle's wait reads as
    # current; a conformant drive discards a TPDO its synchronous window 0x1007 has closed on.)
    ({"kind": "delay", "ids": [0x181, 0x281], "delay_ms": 1000, "at": 100}, "stale", "consecutive stale"),
    # Silent drives: stale feedback or the missing heartbeat, whichever policy trips first.
    ({"kind": "silence", "at": 100}, ("stale", "heartbeat"), ""),
    ({"kind": "bus_off", "node": 2, "at": 100}, ("stale", "heartbeat"), ""),
    ({"kind": "drive_fault", "node": 1, "code": 0x2310, "at": 100}, "drive", "0x2310"),
    ({"kind": "encoder_glitch", "joint": 2, "counts": 600_000, "at": 100}, "limit", "joint 2"),
    ({"kind": "stuck_joint", "joint": 1, "at": 100}, "limit", "tracking error"),
])
def test_each_injected_fault_ends_in_the_safe_state(bench, fault, kind, reason):
    exp, emu, dev, sniffer = bench(faults=[fault])
    result = run_trials(exp, dev, 3, pace=False)
    kinds = kind if isinstance(kind, tuple) else (kind,)
    assert result.fault is not None and result.fault.kind in kinds and reason in result.fault.reason, result.fault
    assert 99 <= result.cycles <= 99 + exp.safety.window        # caught within one policy window (SYNC 100 = cycle 99)
    assert emu.injector.injected[fault["kind"]] > 0
    # The plant gets no torque from any drive at the end, whatever state each one is in.
    deadline = time.monotonic() + 2.0
    while any(d.applied_torque for d in emu.drives) and time.monotonic() < deadline:
        time.sleep(0.01)
    assert all(d.applied_torque == 0 for d in emu.drives)
    assert all(d.state is not State.OPERATION_ENABLED for d in emu.drives)


def test_a_drive_that_stops_on_its_own_is_a_fault_on_the_host(bench):
    """A drive's watchdog quick-stops it (e.g. after a host stall): the host must not go on."""
    exp, emu, dev, _ = bench()
    exchange = dev.exchange

    calls = {"n": 0}

    def stalling(tau):
        calls["n"] += 1
        if calls["n"] == 150:
            emu.drives[0]._abort_connection()          # what its SYNC watchdog does
        return exchange(tau)
    dev.exchange = stalling
    result = run_trials(exp, dev, 2, pace=False)
    assert result.fault.kind == "drive" and "joint 1" in result.fault.reason
    assert "left operation enabled" in result.fault.reason and result.cycles == 149


def test_a_silenced_emulator_is_a_fault_within_the_stale_policy(bench, paper):
    stale_only = replace(paper.safety, heartbeat_timeout=0.0)     # the stale policy alone
    exp, emu, dev, _ = bench(faults=[{"kind": "silence", "at": 200}], experiment=paper.with_plant(safety=stale_only))
    result = run_trials(exp, dev, 2, pace=False)
    assert result.fault.kind == "stale"
    # SYNC 200 (cycle 199) is the first unanswered one; result.cycles counts completed cycles.
    faulted_in = result.cycles - 199 + 1
    assert faulted_in == exp.safety.stale_consecutive
    print(f"\nsilenced at SYNC 200: host fault in the {faulted_in}th silent cycle ({result.fault.reason})")


@pytest.fixture
def udp_config(tmp_path):
    data = yaml.safe_load(PAPER.read_text())
    data["bus"].update(interface="udp_multicast", channel=f"239.75.{random.randint(1, 250)}.{random.randint(1, 250)}",
                       options={"port": random.randint(40000, 60000)}, feedback_timeout=0.02)
    data["bus"]["defaults"]["drive"] = str(ROOT / "drivers" / "scara_joint_drive.yaml")
    # These tests kill the host: its own timing policies must not end the run first on a busy machine.
    data["safety"]["overrun"] = {"consecutive": 0, "max_in_window": 0}
    data["safety"]["stale"] = {"consecutive": 0, "max_in_window": 0}
    path = tmp_path / "udp.yaml"
    path.write_text(yaml.safe_dump(data))
    # The emulated drives run in this process, the host in its own: a full collection of the
    # suite's heap here (0.3-0.6 s by the last tests, measured) held the GIL while the drives'
    # heartbeat thread waited, and the host saw a heartbeat 366 ms late against its 350 ms
    # timeout. Frozen as the loop freezes its own: collected once, then only what is new.
    with realtime.collector_frozen(True):
        yield path


def test_host_killed_mid_trial_drives_reach_zero_torque_and_the_logs_are_finished(udp_config):
    from scara_hil.config import load_plant
    plant = load_plant(udp_config)
    bus = can.Bus(interface="udp_multicast", channel=plant.bus.channel, **plant.bus.options)
    emu = ArmEmulator(plant, bus).start()
    host = subprocess.Popen([sys.executable, "-m", "scara_hil.cli", "run", str(udp_config), "--trials", "20",
                             "--no-progress", "--out", str(udp_config.parent / "run")],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env={**os.environ})
    try:
        deadline = time.monotonic() + 60
        while not (emu.syncs > 600 and all(d.applied_torque for d in emu.drives)) and time.monotonic() < deadline:
            time.sleep(0.01)
        assert emu.syncs > 600, host.stderr.read1().decode() if host.poll() is not None else "no SYNCs"
        writer = children_of(host.pid)           # the log's writer process
        killed = time.monotonic()
        os.kill(host.pid, signal.SIGKILL)
        while any(d.applied_torque for d in emu.drives) and time.monotonic() < killed + 2.0:
            time.sleep(0.001)
        elapsed = time.monotonic() - killed
        assert all(d.applied_torque == 0 for d in emu.drives)
        assert all(d.aborted_at is not None for d in emu.drives)          # their own watchdog did it
        budget = plant.safety.drive_sync_timeout + 4000 / 100000 + 0.05   # timeout + full ramp + ticks
        print(f"\nhost SIGKILLed: drives at zero torque {elapsed * 1e3:.0f} ms later "
              f"(SYNC timeout {plant.safety.drive_sync_timeout * 1e3:g} ms, budget {budget * 1e3:.0f} ms)")
        assert elapsed < budget
        # The logs: the writer outlives the host and finishes the files with every cycle it was
        # sent, and says so. What the host had not yet handed over (its records go out in the
        # cycle's slack, so how many depends on the scheduler) is lost with it.
        assert writer and wait_gone(writer, timeout=30)
        cycles_run = emu.syncs        # final: the drives' watchdogs tripped, no SYNC came since
        logged = logs_after_host_kill(udp_config.parent / "run", host.stderr.read().decode(), cycles_run,
                                      load_experiment(udp_config).samples_per_trial)
        print(f"the logs hold {logged} of the {cycles_run} cycles before the kill "
              f"(lost in the host {cycles_run - logged}), every file finished")
    finally:
        host.kill()
        host.wait()
        emu.stop()
        bus.shutdown()


def test_sigterm_takes_the_same_safe_path_and_exits_nonzero(udp_config):
    from scara_hil.config import load_plant
    plant = load_plant(udp_config)
    bus = can.Bus(interface="udp_multicast", channel=plant.bus.channel, **plant.bus.options)
    emu = ArmEmulator(plant, bus).start()
    out = udp_config.parent / "run"
    host = subprocess.Popen([sys.executable, "-m", "scara_hil.cli", "run", str(udp_config), "--trials", "20",
                             "--no-progress", "--out", str(out)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env={**os.environ})
    try:
        deadline = time.monotonic() + 60
        while emu.syncs < 600 and time.monotonic() < deadline:
            time.sleep(0.01)
        host.send_signal(signal.SIGTERM)
        stdout, stderr = host.communicate(timeout=30)
        assert host.returncode == 143, stderr
        assert "SIGTERM" in stderr and "stopped safely" in stderr and "Traceback" not in stderr
        assert all(d.applied_torque == 0 and d.state is State.SWITCH_ON_DISABLED for d in emu.drives)
        summary = yaml.safe_load((out / "summary.json").read_text())       # JSON is YAML
        assert summary["stopped_by"].startswith("sigterm") and len(summary["trials"]) >= 1
    finally:
        host.kill()
        emu.stop()
        bus.shutdown()


class SignalledInsideALibrary(DirectDevice):
    """SIGTERM delivered at cycle `at` while the loop is inside library code that wraps any
    error as its own: python-can's udp_multicast makes whatever its msgpack unpacking raises a
    CanOperationError, and the device makes that a bus fault (seen: a SIGTERMed run stopped as
    "bus: could not unpack received message", or ran on to its end)."""

    def __init__(self, plant, at: int):
        super().__init__(plant)
        self.at, self.cycles = at, 0

    def exchange(self, tau):
        self.cycles += 1
        if self.cycles == self.at:
            try:
                signal.raise_signal(signal.SIGTERM)           # the handler runs here, inside the try
            except Exception as exc:
                raise DeviceFault(f"the bus refused a frame: {exc!r}", "bus") from exc
        return super().exchange(tau)


def test_sigterm_inside_a_library_that_wraps_errors_still_stops_as_sigterm(paper):
    result = run_trials(replace(paper, trials=2), SignalledInsideALibrary(paper, at=300), 2)
    assert result.fault is not None and result.fault.kind == "sigterm", result.fault
    assert result.cycles == 299                     # the cycle it landed in did not complete
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL     # the run's handler is gone with it


def test_recovery_resets_the_fault_and_holds_the_position_without_a_torque_jump(bench):
    from scara_hil.device import DeviceFault
    from scara_hil.loop.recovery import recover_and_hold
    exp, emu, dev, _ = bench()
    dev.open()
    dev.arm()
    tau = np.zeros(2)
    ctrl = Controller(exp, input_delay=1)
    table = exp.trajectory.sampled(exp.sample_period)
    with pytest.raises(DeviceFault, match="0x2310"):
        for k in range(400):
            if k == 150:
                emu.drives[1].emergency(0x2310, fault=True)
            state = dev.exchange(tau)
            tau = np.clip(ctrl.step(k, state.q, state.qd, *table[k]).total, -exp.torque_limit, exp.torque_limit)
    assert emu.drives[1].state is State.FAULT
    figures = recover_and_hold(exp, dev, 400)
    assert all(d.state is State.OPERATION_ENABLED for d in emu.drives)
    np.testing.assert_allclose(figures["first_torque"], figures["start_torque"])     # starts where it is
    assert figures["start_torque"][0] != 0 and figures["start_torque"][1] == 0     # joint 1 held its torque
    assert np.all(figures["max_step"] < 0.1 * exp.torque_limit)                      # no jump
    assert np.all(figures["max_drift"] < 0.5)          # it brakes from ~3 rad/s and holds
    print(f"\nrecovery: first torque {figures['first_torque'].round(2).tolist()} N·m, largest step "
          f"{figures['max_step'].round(2).tolist()} N·m, drift {figures['max_drift'].round(4).tolist()} rad")
    dev.disarm()


class FullTxQueue:
    """The host bus's send refusing `refusals` frames with ENOBUFS, as a full SocketCAN queue does."""
    def __init__(self, bus, refusals):
        self.send, self.refusals, self.bus = bus.send, refusals, bus
        bus.send = self

    def __call__(self, msg, timeout=None):
        if self.refusals > 0:
            self.refusals -= 1
            import errno
            raise can.CanOperationError("Failed to transmit: No buffer space available", errno.ENOBUFS)
        self.send(msg, timeout)


def test_a_full_tx_queue_is_retried_and_a_lost_cycle_sends_no_sync(bench):
    exp, emu, dev, sniffer = bench()
    dev.open()
    dev.arm()
    try:
        for _ in range(5):
            dev.exchange(np.zeros(2))
        syncs = emu.syncs
        FullTxQueue(dev.bus, 1)                 # brief: retried within the cycle
        assert not dev.exchange(np.zeros(2)).stale
        assert emu.syncs == syncs + 1 and dev.counters()["tx_queue_full"] == 1
        FullTxQueue(dev.bus, 10**6)            # stays full: the cycle's commands cannot go out
        state = dev.exchange(np.array([5.0, 1.0]))
        assert state.stale and dev.counters()["tx_lost_cycles"] == 1
        dev.bus.send = dev.bus.send.send
        assert emu.syncs == syncs + 1           # no SYNC went out: no drive applied a stale target
        assert not dev.exchange(np.zeros(2)).stale and emu.syncs == syncs + 2
    finally:
        dev.disarm()
        dev.close()


def test_error_frames_are_events_and_bus_off_is_a_fault(bench):
    exp, emu, dev, _ = bench()
    other = can.Bus(interface="virtual", channel=exp.bus.channel)
    try:
        class BusOffAt:
            def __init__(self, inner):
                self.inner = inner

            def step(self, k, *args):
                if k == 100:
                    other.send(can.Message(arbitration_id=0x004, data=[0, 0x20, 0, 0, 0, 0, 0, 0], is_error_frame=True))
                if k == 200:
                    other.send(can.Message(arbitration_id=0x040, data=bytes(8), is_error_frame=True))
                return self.inner.step(k, *args)
        controller = BusOffAt(Controller(exp, input_delay=1))
        result = run_trials(exp, dev, 3, pace=False, controller=controller)
    finally:
        other.shutdown()
    assert result.fault is not None and result.fault.kind == "bus" and "bus-off" in result.fault.reason
    assert 200 <= result.cycles <= 205
    described = [e["description"] for e in dev.events() if "bus_error" in e]
    assert described[0] == "bus error: controller problem (tx error passive)" and "bus-off" in described[1]
    assert all(d.applied_torque == 0 and d.state is State.SWITCH_ON_DISABLED for d in emu.drives)
