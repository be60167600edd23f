"""Trials through a Device on a deadline-monitored clock, every failure ending in the safe state.

    release k ──► device.exchange(τ_k) ──► controller.step(k, state_k, desired_k) ──► τ_{k+1}
              ──► limits, watchdogs, miss policies ──► log (non-blocking) ──► next release

Any fault — overrun or stale policy, drive heartbeat loss, EMCY, soft limit, NaN, Ctrl-C,
SIGTERM, a DeviceFault — becomes a Fault; the one safe sequence (zero torque, quick stop,
drives disabled) then runs in `finally`. The loop knows the rig only as a Device.
"""
from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from ..trial.metrics import trial_metrics
from ..trial.timing import TrialTiming
from ..config import Experiment
from ..control import Controller
from ..control.plugin import make_controller
from ..device import Device, JointState
from ..log import RunLog
from ..log.schemas import APPROACH_CYCLES, cycle_row, timing_row
from ..errors import Fault
from ..safety.limits import MissPolicy, SoftLimits, StaleCommandHold, TorqueGuard
from ..trial.spectrum import first_hf_bin
from . import realtime
from .moves import Move, MoveController, move_gains, on_goal, plan_approach, plan_park
from .clock import ReleaseClock
from .trials import TrialBuffer, TrialFigures, TrialRecord

# faults a busy machine causes as often as a rig does: their message says how busy it was
TIMING_FAULTS = ("overrun", "stale", "heartbeat")
WRITER_MARGIN_S = 100e-6    # the log writer hands the GIL back this long before the next release


@dataclass
class RunResult:
    trials: list[TrialRecord] = field(default_factory=list)
    fault: Fault | None = None          # what ended the run early, if anything
    realtime: dict = field(default_factory=dict)
    cycles: int = 0
    approach: dict | None = None        # the move into trial 1's start (Cycles.move's figures)
    park: dict | None = None

    @property
    def stopped_by(self) -> str | None:
        return self.fault.stopped_by if self.fault else None


def run_trials(experiment: Experiment, device: Device, trials: int, *, pace: bool = True,
               progress: bool = False, controller: Controller | None = None, log: RunLog | None = None,
               on_trial: Callable[[TrialRecord], None] | None = None, park: bool = False,
               say: Callable[[str], None] | None = None) -> RunResult:
    """Open and arm `device`, run `trials` periods of the experiment through it, and always end
    disarmed and closed, whatever happens; a fault ends the run early (RunResult.fault). A
    refused start raises DeviceFault from open(): no drive was enabled, there is nothing to stop.

    pace: hold the sample period (False: as fast as the rig answers, no overrun policy);
    log: every cycle, its timing and the run's events go to the trial logs (never blocking);
    on_trial: gets each finished trial's figures (default: kept in RunResult.trials);
    park: after the last trial, move to approach.park (as approach.park_after does);
    say: gets one line before arming if real-time scheduling was asked and not granted.
    Before trial 1 an approach brings the arm from where it is to the trajectory's start
    (loop/moves.py), unless it is there already or approach.enabled is false."""
    m = experiment.samples_per_trial
    controller = controller or make_controller(experiment, device.input_delay)
    _warm_up(experiment, device, m)
    result = RunResult()
    events = _EventLog(device, log)
    cycles = _Cycles(experiment, device, controller, pace, log, events)
    with realtime.tuned_process(experiment.safety, paced=pace) as rt:
        result.realtime = rt.report
        device.open()       # refused (DeviceFault): nothing was enabled, the device closed itself
        cycles.hold_to(device.torque_limit, events)
        rt.cover(_children(experiment, log) if pace else None)   # unpaced, their work only has to be done
        if say is not None and (missing := rt.missing()):
            say(realtime_refused(missing, pace))
        figures = TrialFigures(on_trial or result.trials.append, first_hf_bin(experiment.hf_cutoff_hz, m,
                                                                              experiment.sample_period))
        bar = tqdm(total=trials, desc=f"run {experiment.controller.kind} ({device.name})", unit="trial",
                   disable=not progress, leave=False)
        try:
            # the full collection before arming: it holds the GIL (~90 ms idle, more when loaded),
            # and once the drives are enabled their watchdogs count the host heartbeat it delays
            # planned before anything is enabled: a move that cannot be made is refused here
            approach = plan_approach(experiment, device.read_state())
            parking = plan_park(experiment) if park or experiment.approach.park_after else None
            if log is not None:
                log.ready()         # its writer started beside the drives; one that cannot refuses the run
            with realtime.collector_frozen(experiment.safety.rt_gc_freeze):
                device.arm()
                rt.cover()          # the threads started since (trial figures, progress bar)
                events.note("armed", f"{device.name} armed; realtime: {realtime.describe_realtime(rt.report)}")
                cycles.start()
                if approach is not None:
                    result.approach = cycles.move(approach, APPROACH_CYCLES + 1 - approach.cycles)
                last = cycles.run(trials, result, figures, bar)
                if parking is not None:
                    result.park = cycles.park(parking, trials * m, last)
        except (Fault, KeyboardInterrupt, realtime.Terminated) as stop:
            result.fault = _as_fault(stop)
        finally:
            if result.fault is not None and result.fault.kind in TIMING_FAULTS:
                result.fault = Fault(result.fault.kind, f"{result.fault.reason}: {machine_context(rt, pace)}")
            bar.close()
            try:
                device.disarm()
            finally:
                device.close()
                events.closing(result.fault)       # after the safe sequence: nothing may delay it
    figures.close()
    return result


def _children(experiment: Experiment, log: RunLog | None) -> dict[str, int | None]:
    """The processes beside the loop that keep its time when paced: the drives', the log writer."""
    return {"firmware-sim": experiment.bus.emulator.process_id if experiment.bus else None,
            "log writer": log.process_id if log is not None else None}


def _as_fault(stop: BaseException) -> Fault:
    """What ended the run, as the one Fault its safe stop and summary report."""
    if isinstance(stop, KeyboardInterrupt):
        return Fault("interrupt", "Ctrl-C")
    if isinstance(stop, realtime.Terminated):
        return Fault("sigterm", "SIGTERM received")
    return stop


def machine_context(rt: realtime.Realtime, paced: bool) -> str:
    """What a timing fault says of the machine, and what to do about it."""
    where = f"on {os.cpu_count()} CPUs at load {os.getloadavg()[0]:.1f}"
    if not rt.granted:
        return (f"the loop runs without real-time priority {where}; grant it (README \"Timing\")"
                + (" or use --no-pacing on the emulated rig" if paced else ""))
    return (f"the loop runs at SCHED_FIFO {rt.priority} {where}; something above it or the rig "
            f"itself held it (README \"Timing\")" + (", or use --no-pacing on the emulated rig" if paced else ""))


def realtime_refused(missing: str, paced: bool) -> str:
    """The line a run says before arming when the OS refused what the cycle needs on time."""
    what = "the paced loop may overrun on a busy machine" if paced else "a busy machine may starve the drives' heartbeats"
    return (f"real-time set-up not granted: {missing}; {what} (load {os.getloadavg()[0]:.1f} on "
            f"{os.cpu_count()} CPUs). Run as root or grant CAP_SYS_NICE and RLIMIT_RTPRIO (README \"Timing\")")


def _warm_up(experiment: Experiment, device: Device, m: int) -> None:
    """Load the compiled code before arming (the controller's trial boundary too, and the trial
    figures' kernel): a cold numba cache would otherwise compile mid-run, holding the GIL."""
    table = experiment.trajectory.sampled(experiment.sample_period)
    warm = Controller(experiment, input_delay=device.input_delay)
    for k in (0, m):
        warm.step(k, *table[0, :2], *table[0])
    records = np.zeros((m, 2))
    trial_metrics(records, records, records, np.zeros(m, bool), records, 1)


class _Cycles:
    """The cycle body and what it needs between cycles: limits, policies, the clock, a trial's
    records."""

    def __init__(self, experiment: Experiment, device: Device, controller: Controller, pace: bool,
                 log: RunLog | None, events: "_EventLog"):
        safety = experiment.safety
        self.experiment, self.device, self.controller, self.pace, self.log, self.events = (
            experiment, device, controller, pace, log, events)
        self.m, self.period = experiment.samples_per_trial, experiment.sample_period
        self.table = experiment.trajectory.sampled(self.period)
        self.guard = TorqueGuard(experiment.torque_limit)
        self.soft = SoftLimits(safety.soft_position, safety.soft_velocity, safety.max_tracking_error)
        self.overruns = MissPolicy("overrun", safety.overrun_consecutive, safety.overrun_max, safety.window)
        self.stale = MissPolicy("stale", safety.stale_consecutive, safety.stale_max, safety.window)
        self.clock = ReleaseClock(self.period, paced_by="bus" if device.paced_by_bus else "clock" if pace else "none")
        self.buffer = TrialBuffer(self.m)

    def hold_to(self, limit, events: "_EventLog") -> None:
        """The rig's own torque limit where it is lower than the configuration's (a drive that
        keeps its 0x6072): the guard clamps there, so the command sent is what the motor gives."""
        if limit is None or np.all(limit >= self.guard.limit):
            return
        self.guard = TorqueGuard(np.minimum(self.guard.limit, limit))
        events.note("torque_limit", f"the drives hold a lower torque limit: {np.round(self.guard.limit, 3).tolist()} "
                                    f"N·m, the configuration's {np.round(self.experiment.torque_limit, 3).tolist()}",
                    limit_nm=self.guard.limit.tolist())

    def start(self) -> None:
        """The release grid starts here; approach, trials and park follow on it without a gap."""
        start = self.clock.start()
        self.epoch_ns = time.time_ns() - int(start * 1e9)     # perf_counter → wall clock, for log times
        self.woke_last = start
        self.tau = np.zeros(2)
        self.hold = StaleCommandHold()

    def run(self, trials: int, result: RunResult, figures: TrialFigures, bar: tqdm) -> JointState | None:
        """The trials' cycles; the last one's state (None: no trial)."""
        m = self.m
        before = self.device.counters()
        timing, spare_timing = self._timing(m), self._timing(m)
        state = None
        for k in range(trials * m):
            j = k % m
            state, _, _ = self.trial_sample(k, j, timing, result)
            result.cycles = k + 1
            if j == m - 1:      # hand the trial's records over; figures are computed off the cycle
                after = self.device.counters()
                counters = {key: after[key] - before.get(key, 0) for key in after}
                counters["rss_kib"] = _rss_kib()
                figures.put(self.buffer.take(), counters, timing)
                before, timing, spare_timing = after, spare_timing, self._timing(m)
                bar.update()
                if self.experiment.safety.rt_gc_freeze:      # in this cycle's slack
                    realtime.collect_garbage()
        return state

    def trial_sample(self, k: int, j: int, timing: TrialTiming, result: RunResult | None = None) -> tuple:
        """Cycle k, sample j of its trial, as every trial cycle runs (and `bench` times it): the
        cycle, its entry in the trial's records, the checks and the log; (state, step, saturated).
        On a run's first sample, `result` gets the step from the approach's last command."""
        desired = self.table[j]
        state, out, saturated = self._cycle(k, desired, self.controller, j, timing)
        if k == 0 and result is not None and result.approach is not None:   # the move's last command → trial 1's first
            result.approach["handover_step_nm"] = np.abs(self.tau - self.handed_over).tolist()
        error = desired[0] - state.q
        self.buffer.record(j, error, out.z, self.tau, out.tau_o, saturated, state.stale)
        self._finish(k, j, state, desired, error, out, saturated, self.controller, timing)
        return state, out, saturated

    def park(self, move: Move, first_cycle: int, state: JointState | None) -> dict:
        """The park, planned from the trajectory's start, if the last trial ended on the
        trajectory (within the approach's tolerances). From anywhere else the move's PD meets the
        arm's remaining error at its full stiffness: 0.05 rad after one unconverged trial asked
        for twice the torque limit. Then there is no move, and the run ends as one without a park
        does; the summary and the log say why. state: the last trial's last (None: no trial ran,
        the arm is where the approach left it, the trajectory's start)."""
        last = self.table[self.m - 1]
        if state is None or on_goal(self.experiment, state.q, state.qd, last):
            return self.move(move, first_cycle)
        reason = (f"the last trial ended {np.round(np.abs(last[0] - state.q), 4).tolist()} rad and "
                  f"{np.round(np.abs(last[1] - state.qd), 3).tolist()} rad/s off the trajectory "
                  f"(approach.tolerance {self.experiment.approach.tolerance:g} rad, velocity_tolerance "
                  f"{self.experiment.approach.velocity_tolerance:g} rad/s): the park, planned from the trajectory, "
                  f"would start with a torque step")
        self.events.note("park", f"no park: {reason}")
        return {"skipped": reason}

    def move(self, move: Move, first_cycle: int) -> dict:
        """A Move through the same cycle (limits, watchdogs, log) as a trial; its figures."""
        kp, kd = move_gains(self.experiment, self.device.input_delay)
        controller = MoveController(move, kp, kd, self.experiment.controller.a, first_cycle)
        timing = self._timing(move.cycles)
        if self.log is not None:
            self.log.cycle = first_cycle          # the note goes into the move's own file
        self.events.note(move.name, move.describe())
        peak_torque, peak_velocity = np.zeros(2), np.zeros(2)
        for i, desired in enumerate(move.table):
            k = first_cycle + i
            state, out, saturated = self._cycle(k, desired, controller, 0, timing)
            self._finish(k, 0, state, desired, desired[0] - state.q, out, saturated, controller, timing)
            peak_torque = np.maximum(peak_torque, np.abs(self.tau))
            if not state.stale:
                peak_velocity = np.maximum(peak_velocity, np.abs(state.qd))
        self.handed_over = self.tau.copy()
        error = desired[0] - state.q
        figures = {"from_rad": move.start[0].tolist(), "to_rad": move.goal[0].tolist(), "duration_s": move.duration,
                   "final_error_rad": error.tolist(), "final_velocity_error_rad_s": (desired[1] - state.qd).tolist(),
                   "peak_torque_nm": peak_torque.tolist(), "expected_torque_nm": move.expected.tolist(),
                   "peak_velocity_rad_s": peak_velocity.tolist(),
                   "overruns": timing.summary()["overruns"], "stiffness": kp.tolist(), "damping": kd.tolist()}
        if not on_goal(self.experiment, state.q, state.qd, desired):
            raise Fault("approach", f"{move.name} did not arrive: error {np.round(error, 4).tolist()} rad, "
                                    f"{np.round(desired[1] - state.qd, 3).tolist()} rad/s (tolerance "
                                    f"{self.experiment.approach.tolerance:g} rad, "
                                    f"{self.experiment.approach.velocity_tolerance:g} rad/s)")
        return figures

    def _timing(self, cycles: int) -> TrialTiming:
        return TrialTiming(cycles, self.period, deadlines=self.pace)

    def _cycle(self, k: int, desired, controller, j: int, timing: TrialTiming):
        """Wait for the release, exchange the last command for the state, compute the next one."""
        self.release = self.clock.wait()
        self.woke = time.perf_counter()
        if self.log is not None:
            self.log.cycle = k
        state = self.device.exchange(self.tau)                         # RPDOs ─► SYNC ─► TPDOs
        self.t_exchange = time.perf_counter()
        out = controller.step(k, state.q, state.qd, *desired)
        tau, saturated = self.guard(out.total)                         # τ_{k+1}, within the limits
        self.tau = self.hold(tau, state.stale)                         # stale: the last fresh one
        self.t_control = time.perf_counter()
        return state, out, saturated

    def _finish(self, k: int, j: int, state, desired, error: np.ndarray, out, saturated: bool, controller,
                timing: TrialTiming) -> None:
        """Watchdogs and limits (error: q_d − q), the cycle's log records, its timing and the
        overrun policy."""
        self._check(state, error)
        t_checks = time.perf_counter()
        log, woke = self.log, self.woke
        t_ns = self.epoch_ns + int(woke * 1e9)
        if log is not None:
            log.put(cycle_row(k, t_ns, state, desired, out, self.tau, saturated, controller.learning_state(j)))
            self.events.flush()
        end = time.perf_counter()
        phases = (self.t_exchange - woke, self.t_control - self.t_exchange, t_checks - self.t_control, end - t_checks)
        slack = self.release + self.period - end
        missed = timing.record(woke - self.release, woke - self.woke_last, phases, slack)
        if log is not None:       # the writer works in this cycle's slack, up to shortly before the next release
            log.end_cycle(timing_row(k, t_ns, woke - self.release, woke - self.woke_last, phases, slack, missed),
                          self.release + self.period - WRITER_MARGIN_S if self.pace else None)
        if self.pace:
            self.overruns.record(missed)
        self.clock.advance()
        self.woke_last = woke

    def _check(self, state, error: np.ndarray) -> None:
        """Stale policy, soft limits on fresh feedback, the device's watchdogs; each raises Fault."""
        self.stale.record(state.stale)
        if not state.stale:
            self.soft.check(state.q, state.qd, error)
        self.device.check()


class _EventLog:
    """The run's events into its log (if any): the loop's own and what the device reported."""

    def __init__(self, device: Device, log: RunLog | None):
        self.device, self.log, self.seen = device, log, 0

    def note(self, kind: str, message: str, /, **fields) -> None:
        if self.log is not None:
            self.log.event(kind, message, **fields)

    def flush(self) -> None:
        """The device's new events; a writer that failed ends the run."""
        if self.log is not None:
            self._device_events()
            if self.log.error:
                raise Fault("log", self.log.error)

    def closing(self, fault: Fault | None) -> None:
        if self.log is None:
            return
        if fault is not None:
            self.note("fault", fault.stopped_by, kind=fault.kind, exit_code=fault.exit_status)
        self._device_events()
        self.note("disarmed", "zero torque, quick stop, drives disabled")

    def _device_events(self) -> None:
        events = self.device.events()
        for event in events[self.seen:]:
            kind = ("emcy" if "emcy" in event else "drive_state" if "state" in event
                    else "bus_error" if "bus_error" in event else "drive")
            self.log.event(kind, event.get("description", ""), **event)
        self.seen = len(events)


def _rss_kib() -> int:
    """Resident set size now (Linux), for the soak's memory-growth figure."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * (os.sysconf("SC_PAGE_SIZE") // 1024)
