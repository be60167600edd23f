"""The host and the emulated drives over python-can's virtual bus: start-up, cycles, bad input."""
import threading
import time
import uuid
from dataclasses import replace

import can
import canopen
from can.interfaces.virtual import VirtualBus
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from firmware_sim import ArmEmulator
from scara_hil.device import DeviceFault
from scara_hil.drive import cob_id
from scara_hil.drive.cia402 import State
from scara_hil.loop.cycles import run_trials
from scara_hil.trial.columns import RMS_E, trial_rows
from scara_hil.sim import simulate


class LockstepSyncBus(VirtualBus):
    """A virtual bus whose SYNC producer (what send_periodic starts) ticks as soon as the host's
    commands for the period are on the wire: the bus sends SYNC, not the host, as with
    `sync: kernel`, but no tick can pass a slow host by, so the figures do not depend on the
    machine's scheduling (the wall-clock producer has its own test)."""

    class _Producer:
        def __init__(self, bus):
            self.bus = bus

        def stop(self):
            self.bus.sync = None

    def __init__(self, channel, commands_per_sync):
        super().__init__(channel=channel)
        self.commands_per_sync, self.commands, self.sync, self.syncs = commands_per_sync, 0, None, 0

    def send_periodic(self, msgs, period, *args, **kwargs):
        self.sync = msgs
        return self._Producer(self)

    def send(self, msg, timeout=None):
        super().send(msg, timeout)
        if self.sync is not None and 0x201 <= msg.arbitration_id <= 0x27F:
            self.commands += 1
            if self.commands == self.commands_per_sync:
                self.commands, self.syncs = 0, self.syncs + 1
                super().send(self.sync, timeout)


def test_start_up_configures_every_drive_by_sdo_and_enables_it(rig):
    r = rig()
    r.device.open()
    r.device.arm()
    for drive, limit in zip(r.emulator.drives, r.experiment.torque_limit):
        assert drive.nmt_state == "OPERATIONAL" and drive.state is State.OPERATION_ENABLED
        assert drive.value(0x6060) == 10                                    # CST
        assert drive.value(0x6072) == round(limit * 1000 / drive.scaling.rated_torque_nm)
        assert drive.value(0x1006) == 2500                                  # µs
        assert drive.value(0x1A00, 0) == 2 and drive.value(0x1A00, 2) == 0x60640020
    assert [i["product_code"] for i in r.device.identities()] == [0x5CA1, 0x5CA1]


def test_cycle_commands_torque_and_reads_state_quantized_as_on_the_wire(rig):
    r = rig()
    r.device.open()
    r.device.arm()
    state = r.device.exchange(np.array([12.3456, 0.98765]))
    state = r.device.exchange(np.array([12.3456, 0.98765]))
    # joint 1: 100 N·m rated → 0.1 N·m steps; joint 2: 20 N·m rated → 0.02 N·m steps
    np.testing.assert_allclose(r.emulator.applied, [12.3, 0.98], atol=1e-12)
    np.testing.assert_allclose(state.tau, [12.3, 0.98], atol=1e-12)
    counts = 2**20 / (2 * np.pi)
    np.testing.assert_allclose(state.q * counts, np.round(state.q * counts), atol=1e-6)
    assert not state.stale


def test_commands_beyond_max_torque_are_clamped_by_the_drive(rig):
    r = rig()
    r.device.open()
    r.device.arm()
    r.device.exchange(np.array([1e4, -1e4]))
    r.device.exchange(np.array([1e4, -1e4]))
    np.testing.assert_allclose(r.emulator.applied, [400.0, -200.0])


def test_learning_over_the_bus_matches_the_simulation(rig, paper):
    """Three trials unpaced (sync clock): same learning as simulate, within 2× at the last trial."""
    r = rig()
    result = run_trials(r.experiment, r.device, 3, pace=False)
    assert result.stopped_by is None
    bus_rms = result.trials[-1].metrics[RMS_E:RMS_E + 2]
    sim_rms = simulate(r.experiment, trials=3, record=False).metrics[-1, RMS_E:RMS_E + 2]
    assert np.all(bus_rms < 0.5 * result.trials[0].metrics[RMS_E:RMS_E + 2])            # it learns
    assert np.all(bus_rms < 2 * sim_rms) and np.all(sim_rms < 2 * bus_rms)
    counters = result.trials[1].counters          # every frame accounted for: on time, or late (stale)
    assert counters["frames_sent"] == 3 * 400
    assert abs(counters["frames_received"] + counters["late_frames"] - 4 * 400) <= 4


def test_a_drive_that_never_boots_is_a_clear_error(rig):
    r = rig(boot=(True, False))                # joint 2 has no power
    start = time.monotonic()
    with pytest.raises(DeviceFault, match=r"joint 2 \(node 2\) never booted"):
        r.device.open()
    assert time.monotonic() - start < 1.0        # within the boot timeout, not an SDO retry storm


def test_a_drive_with_the_wrong_identity_is_refused(rig):
    r = rig(product_codes=(None, 0x1234))
    with pytest.raises(DeviceFault, match=r"joint 2 .*wrong identity.*0x1234.*0x5CA1"):
        r.device.open()


def test_a_drive_without_cst_is_refused_before_its_mode_is_written(rig):
    r = rig(supported_modes=(8,))                  # 0x6502 says: cyclic synchronous position alone
    with pytest.raises(DeviceFault, match=r"joint 1 .*does not support mode 10 \(0x6502 = 0x80: modes \[8\]\)"):
        r.device.open()
    assert all(d.mode != 10 for d in r.emulator.drives)


def test_an_sdo_abort_names_the_object_and_the_abort(rig, paper):
    """A profile's sdo: entry the drive refuses (0x1003:0 takes only 0, CiA 301)."""
    from scara_hil.drive.profile import SdoWrite

    profiles = list(paper.bus.drives)
    profiles[1] = replace(profiles[1], sdo=(SdoWrite(0x1003, 0, 1),))
    r = rig(paper.with_plant(bus=replace(paper.bus, drives=tuple(profiles))))
    with pytest.raises(DeviceFault, match=r"joint 2 .*0x1003:0.*= 1 was refused.*0x06090030.*sdo: list"):
        r.device.open()


def test_a_drive_that_takes_the_mode_but_reports_another_is_refused(rig, monkeypatch):
    """0x6060 written and read back, but 0x6061 (what the drive does) says otherwise."""
    from firmware_sim.drive import JointDrive

    shown = JointDrive._process_values
    monkeypatch.setattr(JointDrive, "_process_values", lambda self: {**shown(self), 0x6061: 8})
    r = rig()
    with pytest.raises(DeviceFault, match=r"took mode 10 \(0x6060\) but reports mode 8 \(0x6061\)"):
        r.device.open()


def test_a_drive_fault_mid_run_stops_the_run_with_zero_torque(rig, paper):
    r = rig()
    calls = {"n": 0}
    exchange = r.device.exchange

    def faulting(tau):
        calls["n"] += 1
        if calls["n"] == 100:
            r.emulator.drives[1].emergency(0x2310, fault=True)       # over-current on joint 2
        return exchange(tau)
    r.device.exchange = faulting
    result = run_trials(r.experiment, r.device, 2, pace=False)
    assert result.stopped_by and "drive fault on joint 2" in result.stopped_by and "0x2310" in result.stopped_by
    assert not result.trials                                     # stopped inside trial 1
    drives = r.emulator.drives
    assert drives[1].state is State.FAULT and drives[0].state is not State.OPERATION_ENABLED
    assert all(d.applied_torque == 0 for d in drives)


def test_unknown_frames_are_counted_not_fatal(rig):
    r = rig()
    r.device.open()
    r.device.arm()
    for cob in (0x123, 0x7FF, 0x181 + 5):
        r.injector.send(can.Message(arbitration_id=cob, data=b"\x01\x02", is_extended_id=False))
    time.sleep(0.05)
    state = r.device.exchange(np.zeros(2))
    assert not state.stale and r.device.counters()["unknown_frames"] >= 3


def test_short_rpdo_is_an_emcy_and_short_tpdo_a_stale_cycle(rig):
    r = rig()
    r.device.open()
    r.device.arm()
    r.injector.send(can.Message(arbitration_id=0x201, data=b"\x0f", is_extended_id=False))   # 1 of 4 bytes
    time.sleep(0.05)
    assert r.emulator.drives[0].counters["rpdo_bad_length"] == 1
    assert r.emulator.drives[0].counters["emcy"] == 1
    assert r.emulator.drives[0].state is State.OPERATION_ENABLED          # not a fault
    # A short TPDO answered instead of the drive's: the host counts it and marks the cycle stale.
    r.emulator.drives[1]._tpdos = []
    sender = r.injector
    r.emulator.network.subscribe(0x80, lambda *a: sender.send(
        can.Message(arbitration_id=0x182, data=b"\x27", is_extended_id=False)))
    state = r.device.exchange(np.zeros(2))
    assert state.stale and r.device.counters()["malformed_frames"] >= 1


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(frames=st.lists(st.tuples(st.integers(0, 0x7FF), st.binary(max_size=8)), min_size=1, max_size=20))
def test_random_frames_crash_neither_side(rig, frames):
    r = rig()
    r.device.open()
    r.device.arm()
    for cob, data in frames:
        if cob in (0x000,):            # NMT commands would (legitimately) stop or reset the drives
            continue
        r.injector.send(can.Message(arbitration_id=cob, data=data, is_extended_id=False))
    try:
        r.device.exchange(np.zeros(2))   # whatever happened, the host still cycles or reports why
    except DeviceFault as fault:         # e.g. a random RPDO disabled a drive: a clear fault
        assert "joint" in str(fault)
    r.emulator.network.check()         # the emulator's dispatch thread raised nothing
    r.device.network.check()
    r.close()


def test_a_standard_canopen_master_can_remap_the_drive(rig):
    """Not only our host: canopen's own PDO API remaps TPDO1 and the drive follows the mapping."""
    r = rig()
    net = canopen.Network(r.injector)
    net.notifier = can.Notifier(r.injector, net.listeners, 0.1)
    node = net.add_node(1, r.emulator.drives[0].description.object_dictionary(1))
    node.nmt.state = "PRE-OPERATIONAL"
    node.tpdo.read()
    node.tpdo[1].clear()
    node.tpdo[1].add_variable("Torque actual value")
    node.tpdo[1].add_variable("Statusword")
    node.tpdo[1].trans_type = 1
    node.tpdo[1].enabled = True
    node.tpdo.save()
    node.nmt.state = "OPERATIONAL"
    time.sleep(0.05)
    net.send_message(0x80, b"")
    node.tpdo[1].wait_for_reception(1.0)
    assert node.tpdo[1]["Statusword"].raw == r.emulator.drives[0].value(0x6041)
    net.notifier.stop(1.0)


def test_direct_device_run_matches_the_compiled_simulation(paper):
    """The direct device has no command delay: the Python loop reproduces simulate()."""
    from scara_hil.device.direct import DirectDevice
    result = run_trials(paper, DirectDevice(paper), 2, pace=False)
    expected = simulate(paper, trials=2, record=False, rig="direct").metrics
    np.testing.assert_allclose(np.array([t.metrics for t in result.trials]), expected, rtol=1e-9, atol=1e-12)


def test_realtime_clock_advances_the_plant_with_the_wall_clock_not_with_sync(rig):
    r = rig(clock="realtime")
    physics = r.emulator.physics
    r.device.open()          # boot, SDO set-up: the plant thread has ticked all along, on the brakes
    assert physics.k == 0 and r.emulator.braked
    r.device.arm()           # enabled by SDO: the brakes release, still no SYNC
    deadline = time.monotonic() + 5.0
    while physics.k < 20 and time.monotonic() < deadline:     # no SYNC sent: time alone moves it
        time.sleep(0.01)
    assert physics.k >= 20 and r.emulator.syncs == 0


def test_sync_clock_advances_the_plant_once_per_sync(rig):
    r = rig()
    r.device.open()
    r.device.arm()
    for _ in range(7):
        r.device.exchange(np.zeros(2))
    assert r.emulator.physics.k == r.emulator.syncs == 7


def test_a_sync_from_the_bus_paces_the_loop_and_the_robot_learns_as_with_the_hosts_own(rig, paper):
    """bus.sync: kernel — the host sends only its commands and answers the bus's SYNC; with
    every SYNC answered, the run is the host-SYNC run to the last bit, and it learns."""
    host = rig()
    expected = run_trials(host.experiment, host.device, 3, pace=False)
    kernel = rig(paper.with_plant(bus=replace(paper.bus, sync_source="kernel")),
                 host_bus=lambda channel: LockstepSyncBus(channel, commands_per_sync=2))
    result = run_trials(kernel.experiment, kernel.device, 3, pace=False)
    assert result.stopped_by is None and kernel.device.paced_by_bus
    assert kernel.buses[1].syncs >= 3 * 400
    assert all(t.counters["frames_sent"] == 2 * 400 for t in result.trials)       # RPDOs only
    rms = [t.metrics[RMS_E:RMS_E + 2] for t in result.trials]
    assert np.all(rms[2] < rms[0] / 2)
    np.testing.assert_array_equal([t.metrics for t in result.trials], [t.metrics for t in expected.trials])


def test_a_periodic_sync_from_the_bus_paces_the_loop_and_every_tpdo_is_accounted_for(paper, tmp_path):
    """bus.sync: kernel with the bus's own clock (SocketCAN: the kernel's broadcast manager;
    here python-can's thread): SYNC every period, and the host sends only its commands. Whether
    a loaded machine answers every SYNC in time is a figure for `scara-hil bench`, not a test."""
    from scara_hil.app.run import run_and_report
    measure_only = replace(paper.safety, overrun_consecutive=0, overrun_max=0, stale_consecutive=0, stale_max=0)
    kernel_sync = replace(paper.bus, sync_source="kernel", feedback_timeout=0.1)
    # a loaded machine must not end it early
    exp = replace(paper.with_plant(safety=measure_only, bus=kernel_sync), trials=3)
    summary = run_and_report(exp, tmp_path)
    assert summary["stopped_by"] is None, summary["stopped_by"]
    assert all(t["frames_sent"] == 2 * exp.samples_per_trial for t in summary["trials"])   # RPDOs only
    # The bus's clock paces the loop: each cycle is fed by a SYNC of its own; a SYNC no cycle
    # answered (a loaded machine may miss some) has its TPDOs counted late, none lost silently.
    cycles = 3 * exp.samples_per_trial
    frames = logged_frames_of(tmp_path)
    syncs = [f for f in frames if f["id"] == 0x80 and 0 <= f["cycle"] < cycles - 1]
    assert len(syncs) >= cycles - 1
    assert np.median(np.diff([f["timestamp"] for f in syncs])) == pytest.approx(exp.sample_period, rel=0.05)
    tpdo_ids = {base + node for base in (0x180, 0x280) for node in exp.bus.nodes}
    tpdo_cycles = [f["cycle"] for f in frames if f["id"] in tpdo_ids]
    answered = sum(t["frames_received"] + t["bus_events"].get("late_frames", 0) for t in summary["trials"])
    # the trial's counters close after the last exchange, while the bus's SYNCs go on
    assert sum(c < cycles - 1 for c in tpdo_cycles) <= answered <= sum(c < cycles for c in tpdo_cycles)


def logged_frames_of(folder):
    from scara_hil.log import read_trial, trial_files
    return [f for path in trial_files(folder) for f in read_trial(path).messages["/can"]]


def test_an_unpaced_run_is_reproducible_and_predicted_by_simulate(paper, tmp_path):
    """Unpaced on the emulator's sync clock there is no deadline: the same run twice gives the
    same figures, no stale cycle, and simulate's CAN model predicts them (delay and wire units)."""
    from scara_hil.app.run import run_and_report
    exp = replace(paper, trials=3)
    keys = ("rms_error_rad", "max_abs_z", "peak_torque_nm", "torque_hf_rms_nm", "tau_o_hf_rms_nm")
    runs = [run_and_report(exp, tmp_path / name, pace=False, log=False) for name in ("a", "b")]
    for a, b in zip(runs[0]["trials"], runs[1]["trials"], strict=True):
        assert a["stale_cycles"] == b["stale_cycles"] == 0
        assert all(a[key] == b[key] for key in keys)
    predicted = trial_rows(simulate(exp, record=False, rig="can").metrics)
    for ran, sim in zip(runs[0]["trials"], predicted, strict=True):
        for key in keys:
            np.testing.assert_allclose(ran[key], sim[key], rtol=1e-6, err_msg=key)


def test_the_realtime_plant_keeps_each_sync_in_its_own_period(paper):
    """A SYNC reaches the drive after it was due, never before: anywhere within its period it
    is sampled at its period's start. A stall moves the arm on (torque held); the SYNCs of a
    master catching up on it are sampled where the arm is, never ahead of the wall clock, and
    the first on time is in its own period again."""
    bus = can.Bus(interface="virtual", channel=f"test-{uuid.uuid4().hex[:8]}")
    now = [100.0]
    emulator = ArmEmulator(paper, bus, clock="realtime", wall_clock=lambda: now[0])
    emulator.braked = False
    sampled_at = []
    apply_faults = emulator._apply_timed_faults
    emulator._apply_timed_faults = lambda: (sampled_at.append(emulator.physics.k), apply_faults())
    dt, rng = emulator.dt, np.random.default_rng(7)

    def sync(slot: int, late: float) -> int:
        now[0] = 100.0 + (slot + late) * dt
        emulator._on_sync(cob_id.SYNC, b"", time.time())
        return sampled_at[-1]                       # the period of the arm's state it answered with
    try:
        assert [sync(k, rng.uniform(0.0, 0.95)) for k in range(100)] == list(range(100))
        # SYNC 100 comes 2.4 periods late, the master's next two back to back after it.
        assert [sync(100, 2.4), sync(101, 1.6), sync(102, 0.8)] == [102, 103, 103]
        assert [sync(k, rng.uniform(0.0, 0.95)) for k in range(103, 150)] == list(range(103, 150))
        assert emulator.physics.k == 150
    finally:
        emulator.network.notifier.stop()
        bus.shutdown()


def test_stopping_the_emulator_waits_for_a_starved_reader_before_the_bus_is_shut(paper):
    """On a loaded machine the notifier's thread can be held up past any short bound: stop()
    must still return only after it ended, or the caller shuts a bus a thread is in (the
    intermittent thread exception seen under load). Provoked: a listener blocks the reader
    for longer than the old 1 s bound."""
    channel = f"test-{uuid.uuid4().hex[:8]}"
    bus, other = (can.Bus(interface="virtual", channel=channel) for _ in range(2))
    emulator = ArmEmulator(paper, bus).start()
    entered, release, finished = threading.Event(), threading.Event(), threading.Event()

    class Starved(can.Listener):
        def on_message_received(self, msg):
            if msg.arbitration_id == 0x7AB:
                entered.set()
                release.wait()
                finished.set()

    emulator.network.notifier.add_listener(Starved())
    try:
        other.send(can.Message(arbitration_id=0x7AB, is_extended_id=False))
        assert entered.wait(10)
        threading.Timer(1.5, release.set).start()
        emulator.stop()
        assert finished.is_set()                  # the reader ended before stop() returned
    finally:
        release.set()
        bus.shutdown()
        other.shutdown()


def test_a_clean_stop_ends_each_drives_watch_on_the_host_heartbeat_before_stopping_it(rig, paper):
    """Drives consume the host's heartbeat (0x1016) in any state, as CiA 301 has it: a host that
    stopped its heartbeat with the watch still on left every drive reporting EMCY 0x8130 after
    doctor's check, before the run. A clean stop disables each drive, ends its watch, then stops
    the heartbeat: nothing to report. The same drive with its watch left on reports it, once.
    The drives' watchdog is called at a time past the timeout: no waiting on the clock."""
    r = rig(paper)
    r.device.open()
    r.device.arm()
    r.device.exchange(np.zeros(2))
    r.device.disarm()
    r.device.close()
    drives = r.emulator.drives
    later = time.monotonic() + 10 * paper.safety.host_heartbeat_timeout
    before = [d.counters["emcy"] for d in drives]
    for drive in drives:
        drive.watchdog(later, 1.0, paper.sample_period)
    assert [d.value(0x1016, 1) for d in drives] == [0, 0]
    assert [d.counters["emcy"] for d in drives] == before
    drive = drives[0]                                  # provoked: the watch left on, the heartbeat gone
    drive.node.set_data(0x1016, 1, (paper.safety.host_node_id << 16 | 250).to_bytes(4, "little"))
    drive.last_host_heartbeat = time.monotonic()
    for _ in range(2):
        drive.watchdog(later, 1.0, paper.sample_period)
    assert drive.counters["emcy"] == before[0] + 1 and drive.error_code == 0x8130
    assert drive.state is State.SWITCH_ON_DISABLED     # disabled: nothing to stop, only said
