"""Limits, miss policies, timing statistics, bus load, CiA 402 and fault specs on their own."""
import numpy as np
import pytest

from scara_hil.config import FaultSpec, FaultSpecError
from scara_hil.can.bus_load import cycle_load, frame_bits
from scara_hil.drive import cia402
from scara_hil.drive.cia402 import State
from scara_hil.trial.timing import TrialTiming, histogram
from scara_hil.errors import Fault
from scara_hil.safety.limits import MissPolicy, SoftLimits, TorqueGuard


def test_frame_bits_match_the_closed_form_for_base_frames():
    """Davis et al. (2007), 11-bit identifiers, worst-case stuffing: 55 + 10 s bits for s bytes."""
    for s in range(9):
        assert frame_bits(s) == 55 + 10 * s
    with pytest.raises(ValueError):
        frame_bits(9)
    assert cycle_load([4, 4, 0, 6, 6, 6, 6], 0.0025, 1_000_000) == pytest.approx(705 / 2500)


def test_torque_guard_clamps_and_refuses_nan():
    guard = TorqueGuard(np.array([400.0, 200.0]))
    tau, saturated = guard(np.array([1e9, -5.0]))
    assert tau.tolist() == [400.0, -5.0] and saturated
    assert guard(np.array([1.0, 2.0]))[1] is False
    for bad in ([np.nan, 0.0], [0.0, np.inf]):
        with pytest.raises(Fault, match="not finite"):
            guard(np.array(bad))


def test_soft_limits():
    limits = SoftLimits(np.array([[-1.0, 1.0], [-2.0, 2.0]]), np.array([5.0, 5.0]), 0.3)
    limits.check(np.array([0.9, -1.9]), np.array([4.0, -4.0]), np.array([0.1, -0.2]))
    with pytest.raises(Fault, match="joint 2 at -2.1"):
        limits.check(np.array([0.0, -2.1]), np.zeros(2))
    with pytest.raises(Fault, match="joint 1 moves at 5.5"):
        limits.check(np.zeros(2), np.array([5.5, 0.0]))
    with pytest.raises(Fault, match="tracking error 0.400"):
        limits.check(np.zeros(2), np.zeros(2), np.array([0.0, 0.4]))


def test_miss_policy_consecutive_and_window():
    policy = MissPolicy("overrun", consecutive=2, max_in_window=0, window=10)
    for missed in (True, False, True, False):
        policy.record(missed)
    with pytest.raises(Fault, match="2 consecutive overrun"):
        policy.record(True) or policy.record(True)
    window = MissPolicy("stale", consecutive=0, max_in_window=2, window=5)
    for missed in (True, False, False, False, False, True, False, True):   # the first miss has left
        window.record(missed)
    with pytest.raises(Fault, match="3 stale cycles in the last 5"):
        window.record(True)


def test_trial_timing_statistics():
    timing = TrialTiming(10, 0.0025)
    for i in range(10):
        slack = -0.006 if i in (3, 4) else 0.001          # cycles 3 and 4 ran 6 ms late
        timing.record(50e-6 * (i + 1), 0.0025, (1e-4, 2e-5, 1e-5, 3e-6), slack)
    summary = timing.summary()
    assert summary["overruns"] == 2 and summary["longest_overrun_run"] == 2
    assert summary["releases_run_late"] == 2 * 2         # each late by more than two periods
    assert summary["latency_us"]["max"] == pytest.approx(500)
    assert summary["phases_us"]["exchange"]["p50"] == pytest.approx(100)
    # A stall, then the cycles that catch up on it: one overrun, not three.
    stall = TrialTiming(6, 0.0025)
    for latency, slack in ((1e-4, 0.001), (2e-4, -0.006), (6e-3, -0.004), (4e-3, -0.0015), (1.5e-3, 0.0005),
                           (1e-4, 0.001)):
        stall.record(latency, 0.0025, (1e-4, 2e-5, 1e-5, 3e-6), slack)
    figures = stall.summary()
    assert figures["overruns"] == 1 and figures["catching_up"] == 2
    # Wake-up latency is the OS's, of cycles that slept; the three that followed the stall at once lag
    assert figures["latency_us"]["max"] == pytest.approx(200) and figures["release_lag_us"]["max"] == pytest.approx(6000)
    hist = histogram(np.array([1e-6, 1.1e-6, 1e-3]))
    assert sum(hist["counts"]) == 3 and hist["edges_us"][0] == 1.0


def test_quick_stop_returns_to_operation_only_when_0x605a_allows():
    assert cia402.next_state(State.QUICK_STOP_ACTIVE, cia402.ENABLE_OPERATION, 0x02, 2) is State.QUICK_STOP_ACTIVE
    assert cia402.next_state(State.QUICK_STOP_ACTIVE, cia402.ENABLE_OPERATION, 0x02, 6) is State.OPERATION_ENABLED
    assert cia402.next_state(State.OPERATION_ENABLED, cia402.QUICK_STOP, 0x0F) is State.QUICK_STOP_ACTIVE
    assert cia402.next_state(State.FAULT, cia402.FAULT_RESET, 0x00) is State.SWITCH_ON_DISABLED
    assert cia402.next_state(State.FAULT, cia402.FAULT_RESET, cia402.FAULT_RESET) is State.FAULT   # edge only


def test_fault_specs_from_cli_and_config():
    spec = FaultSpec.parse("drop:ids=0x182/0x282,rate=0.5,at=100,until=200")
    assert spec.kind == "drop" and spec.ids == (0x182, 0x282) and spec.rate == 0.5
    assert spec.active(150) and not spec.active(200) and not spec.active(99)
    with pytest.raises(FaultSpecError, match="kind"):
        FaultSpec.from_dict({"kind": "meltdown"})
    with pytest.raises(FaultSpecError, match="unknown key"):
        FaultSpec.from_dict({"kind": "drop", "rat": 0.5})
    with pytest.raises(FaultSpecError, match="rate"):
        FaultSpec.from_dict({"kind": "drop", "rate": 2})


def test_with_the_collector_frozen_the_loop_still_collects_between_trials(paper):
    """gc is disabled inside trials; cyclic garbage must not pile up over a long run."""
    import gc
    from dataclasses import replace

    from scara_hil.device.direct import DirectDevice
    from scara_hil.loop.cycles import run_trials

    full_collections = []
    exp = replace(paper.with_plant(safety=replace(paper.safety, rt_gc_freeze=True)), trials=4)
    result = run_trials(exp, DirectDevice(exp), 4, pace=False,
                        on_trial=lambda record: full_collections.append(gc.get_stats()[2]["collections"]))
    assert result.fault is None
    assert full_collections == sorted(full_collections) and full_collections[-1] - full_collections[0] >= 2
