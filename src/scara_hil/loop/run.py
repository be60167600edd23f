"""Trials through a Device on absolute deadlines, with every failure ending in the safe state.

    release k ──► device.exchange(τ_k) ──► controller.step(k, state_k, desired_k) ──► τ_{k+1}
              ──► limits, watchdogs, miss policies ──► sleep until release k+1

Releases are on a fixed grid after the start, so lateness never accumulates as drift; a cycle
that ends past its successor's release is an overrun, and the releases it covered are skipped
(counted) so that the next cycle starts on the grid again. On a bus that sends SYNC itself
(Device.paced_by_bus) the exchange waits for the SYNC and the grid only measures. Any fault —
overrun or stale policy, drive heartbeat loss, EMCY, soft limit, NaN, Ctrl-C, SIGTERM — raises
Fault; the one safe sequence (zero torque, quick stop, drives disabled) then runs in `finally`.
"""
from __future__ import annotations

import os
import queue
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import can
import numpy as np
from tqdm import tqdm

from ..analysis.metrics import trial_metrics
from ..can.drive_client import DriveError
from ..control import Controller
from ..device import Device, DeviceFault
from ..config import Experiment
from ..log import RunLog
from ..safety.faults import Fault
from ..safety.limits import MissPolicy, SoftLimits, TorqueGuard
from ..sim.spectrum import first_hf_bin
from . import realtime
from .timing import TrialTiming

# Other threads (bus dispatch, emulator, log writer) hand the GIL back within this, not after
# Python's default 5 ms: the loop waits at most this long for it when it wakes.
GIL_SWITCH_INTERVAL = 0.0005


@dataclass
class TrialRecord:
    metrics: np.ndarray
    counters: dict
    timing: dict
    stale_cycles: int

    @property
    def overruns(self) -> int:
        return self.timing["overruns"]


@dataclass
class RunResult:
    trials: list[TrialRecord] = field(default_factory=list)
    fault: Fault | None = None          # what ended the run early, if anything
    realtime: dict = field(default_factory=dict)
    cycles: int = 0

    @property
    def stopped_by(self) -> str | None:
        return str(self.fault) if self.fault else None


def run_trials(experiment: Experiment, device: Device, trials: int, *, pace: bool = True,
               progress: bool = False, controller: Controller | None = None, log: RunLog | None = None,
               on_trial: Callable[[TrialRecord], None] | None = None) -> RunResult:
    """Open, arm and run `trials` periods; always disarm and close, whatever happens.

    log: every cycle, its timing and the run's events go to the trial logs (never blocking);
    on_trial: gets each finished trial's figures (default: kept in RunResult.trials)."""
    m, period = experiment.samples_per_trial, experiment.sample_period
    safety = experiment.safety
    table = experiment.trajectory.sampled(period)
    controller = controller or Controller(experiment, input_delay=device.input_delay)
    warm = Controller(experiment, input_delay=device.input_delay)      # load compiled code, trial boundary too
    for k in (0, m):
        warm.step(k, *table[0, :2], *table[0])
    guard = TorqueGuard(experiment.torque_limit)
    soft = SoftLimits(safety.soft_position, safety.soft_velocity, safety.max_tracking_error)
    overruns = MissPolicy("overrun", safety.overrun_consecutive, safety.overrun_max, safety.window)
    stale_policy = MissPolicy("stale", safety.stale_consecutive, safety.stale_max, safety.window)
    error, z, torque, tau_o = np.zeros((m, 2)), np.zeros((m, 2)), np.zeros((m, 2)), np.zeros((m, 2))
    saturated, stale = np.zeros(m, bool), np.zeros(m, bool)
    result = RunResult()
    hf_bin = first_hf_bin(experiment.hf_cutoff_hz, m, period)
    trial_metrics(error, z, torque, saturated, tau_o, hf_bin)   # compile now: not in a thread mid-run, holding the GIL
    finished = _TrialFigures(on_trial or result.trials.append, hf_bin)
    put = log.put if log is not None else None
    events_seen = 0
    result.realtime = realtime.setup(safety.rt_priority, safety.rt_cpu, safety.rt_lock_memory)
    tau = np.zeros(2)
    bar = tqdm(total=trials, desc=f"run {experiment.controller.kind} ({device.name})", unit="trial",
               disable=not progress, leave=False)
    restore = _fault_on_sigterm()
    switch_interval = sys.getswitchinterval()
    sys.setswitchinterval(GIL_SWITCH_INTERVAL)
    device.open()
    try:
        device.arm()
        if log is not None:
            log.event("armed", f"{device.name} armed; realtime {result.realtime or 'not asked'}")
        if safety.rt_gc_freeze:
            realtime.freeze_collector()
        before = device.counters()
        sleep_to_release = pace and not device.paced_by_bus
        timing, spare_timing = TrialTiming(m, period), TrialTiming(m, period)
        start = time.perf_counter()
        epoch_ns = time.time_ns() - int(start * 1e9)     # perf_counter → wall clock, for log times
        woke_last = start
        slot = 0                     # release index: k·T after start, minus skipped releases
        for k in range(trials * m):
            j = k % m
            release = start + slot * period
            if sleep_to_release:
                delay = release - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
            woke = time.perf_counter()
            if log is not None:
                log.cycle = k
            state = device.exchange(tau)
            t_exchange = time.perf_counter()
            q_d, qd_d, qdd_d = table[j]
            out = controller.step(k, state.q, state.qd, q_d, qd_d, qdd_d)
            tau, saturated[j] = guard(out.total)
            t_control = time.perf_counter()
            error[j], z[j], torque[j], tau_o[j], stale[j] = q_d - state.q, out.z, tau, out.tau_o, state.stale
            stale_policy.record(state.stale)
            if not state.stale:
                soft.check(state.q, state.qd, error[j])
            device.check()
            t_checks = time.perf_counter()
            t_ns = epoch_ns + int(woke * 1e9)
            if put is not None:
                put(("cycle", k, t_ns, (state.q, state.qd, state.tau, state.stale), (q_d, qd_d, qdd_d),
                     (out.tau_fb, out.tau_ce, out.tau_o, out.total, out.z), tau, bool(saturated[j]),
                     controller.learning_state(j)))
                events_seen = _log_new_events(log, device, events_seen)
                if log.error:
                    raise Fault("log", log.error)
            end = time.perf_counter()
            phases = (t_exchange - woke, t_control - t_exchange, t_checks - t_control, end - t_checks)
            missed = timing.record(woke - release, woke - woke_last, phases, release + period - end)
            if put is not None:
                log.end_cycle(("timing", k, t_ns, woke - release, woke - woke_last, phases, release + period - end,
                               missed))
            slot += 1
            if pace:
                overruns.record(missed)
                if missed:           # skip the releases that passed: the next cycle starts on time
                    slot = int((end - start) / period) + 1
            woke_last = woke
            result.cycles = k + 1
            if j == m - 1:      # hand the trial's records over; figures are computed off the cycle
                after = device.counters()
                counters = {key: after[key] - before.get(key, 0) for key in after}
                counters["rss_kib"] = _rss_kib()
                finished.put((error.copy(), z.copy(), torque.copy(), tau_o.copy(), saturated.copy(),
                              int(stale.sum()), counters, timing))
                before, timing = after, spare_timing
                spare_timing = TrialTiming(m, period)
                bar.update()
                if safety.rt_gc_freeze:      # in this cycle's slack: only what is newer than the warm-up
                    realtime.collect_garbage()
    except Fault as fault:
        result.fault = fault
    except KeyboardInterrupt:
        result.fault = Fault("interrupt", "Ctrl-C")
    except (DeviceFault, DriveError) as exc:
        result.fault = Fault("drive", str(exc))
    except can.CanError as exc:
        result.fault = Fault("bus", str(exc))
    finally:
        restore()
        sys.setswitchinterval(switch_interval)
        if safety.rt_gc_freeze:
            realtime.release_collector()
        bar.close()
        try:
            device.disarm()
        finally:
            device.close()
            if log is not None:      # after the safe sequence: nothing may delay it
                if result.fault is not None:
                    log.event("fault", str(result.fault), kind=result.fault.kind, exit_code=result.fault.exit_code)
                _log_new_events(log, device, events_seen)
                log.event("disarmed", "zero torque, quick stop, drives disabled")
    finished.close()
    return result


def _log_new_events(log: RunLog, device: Device, seen: int) -> int:
    """Drive events (EMCY) the device collected since `seen`, into the log."""
    events = getattr(device, "events", ())
    for event in events[seen:]:
        kind = ("emcy" if "emcy" in event else "drive_state" if "state" in event
                else "bus_error" if "bus_error" in event else "drive")
        log.event(kind, event.get("description", ""), **event)
    return len(events)


class _TrialFigures:
    """A worker that turns each finished trial's records into its figures, so that neither the
    computation (ms) sits in a cycle nor the raw arrays pile up over a long run."""

    def __init__(self, sink: Callable[[TrialRecord], None], hf_bin: int):
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._work, args=(sink, hf_bin), name="trial-figures", daemon=True)
        self._thread.start()

    def put(self, records) -> None:
        self._queue.put(records)

    def close(self) -> None:
        self._queue.put(None)
        self._thread.join()

    def _work(self, sink: Callable[[TrialRecord], None], hf_bin: int) -> None:
        while (item := self._queue.get()) is not None:
            error, z, torque, tau_o, saturated, stale_count, counters, timing = item
            sink(TrialRecord(trial_metrics(error, z, torque, saturated, tau_o, hf_bin), counters, timing.summary(),
                             stale_count))


def _rss_kib() -> int:
    """Resident set size now (Linux), for the soak's memory-growth figure."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * (os.sysconf("SC_PAGE_SIZE") // 1024)


def _fault_on_sigterm():
    """SIGTERM raises a Fault in the loop's thread, so it takes the same safe path as any fault."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None

    def handler(signum, frame):
        raise Fault("sigterm", "SIGTERM received")
    previous = signal.signal(signal.SIGTERM, handler)
    return lambda: signal.signal(signal.SIGTERM, previous)
