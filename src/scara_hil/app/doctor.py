"""`scara-hil doctor`: is this rig ready to arm? Each check says what it found in plain words.

The interface (exists, up, bitrate, controller state, tx queue), the drives (boot, identity,
configuration by SDO with read-back, heartbeats), the limits the drives will enforce against
the configuration's, and the real-time set-up. `scara-hil run` runs it before arming a rig.
"""
from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from ..config import Experiment
from ..loop import realtime
from ..loop.moves import plan_approach
from ..analysis.drawing import Drawing
from ..config import ConfigError
from ..errors import NOT_READY, DeviceFault, Fault
from .arguments import experiment_from
from .output import output_file

MIN_TXQUEUELEN = 100       # frames: a few cycles' worth of RPDOs and SYNCs, with room for SDO
SYS_NET = Path("/sys/class/net")
SYS_CPU = Path("/sys/devices/system/cpu")
SYS_KERNEL = Path("/sys/kernel")


@dataclass
class Check:
    name: str
    ok: bool
    detail: str

    def line(self) -> str:
        return f"  [{'ok' if self.ok else 'FAIL'}] {self.name}: {self.detail}"


def diagnose(experiment: Experiment) -> list[Check]:
    spec = experiment.bus
    checks = interface_checks(spec.interface, spec.channel, spec.bitrate)
    if all(c.ok for c in checks):
        checks += drive_checks(experiment)
    safety = experiment.safety
    checks.append(realtime_check(safety))
    checks.append(timing_check(safety))
    return checks


def realtime_check(safety) -> Check:
    """What `run` will ask for each thread and process of the cycle, tried here on a thread of
    this process and undone. Refused is said with the fix, not a failure: the run goes on, as
    it does on a machine where it is not granted (it says so before arming)."""
    p = safety.rt_priority
    if not p:
        return Check("real-time set-up", True, "none asked (safety.realtime.priority: 0)")
    plan = (f"SCHED_FIFO {p} for the loop, {p - 1} for its other threads and firmware-sim, "
            f"{max(1, p - realtime.LOG_WRITER_BELOW)} for the log writer" + (", mlockall" if safety.rt_lock_memory else ""))
    tried: dict = {}
    probe = threading.Thread(target=lambda: tried.update(_try_realtime(safety)), name="doctor-realtime")
    probe.start()
    probe.join()
    refused = {k: v.get("why", "") for k, v in tried.items() if not v["granted"]}
    if refused:
        return Check("real-time set-up", True, f"NOT granted: {refused}; {plan} was asked. Run as root or grant "
                                               f"CAP_SYS_NICE, RLIMIT_RTPRIO and RLIMIT_MEMLOCK (README \"Timing\")")
    return Check("real-time set-up", True, f"granted: {plan}")


def _try_realtime(safety) -> dict:
    rt = realtime.Realtime(safety.rt_priority, None, safety.rt_lock_memory)
    try:
        return {k: v for k, v in rt.report.items() if k in ("sched_fifo", "mlockall")}
    finally:
        rt.undo()


def timing_check(safety) -> Check:
    """What of README "Timing"'s lab-PC set-up this machine has (information, never a failure):
    the kernel's preemption model, isolated CPUs and the loop's, the right to SCHED_FIFO and
    to lock memory, the CPU frequency governor, the clock source."""
    cpu = SYS_CPU
    version = os.uname().version
    preempt = ("PREEMPT_RT" if "PREEMPT_RT" in version or (SYS_KERNEL / "realtime").exists()
               else next((m for m in ("PREEMPT_DYNAMIC", "PREEMPT") if m in version), "no preemption"))
    isolated = _read(cpu / "isolated") or "none"
    root = os.geteuid() == 0
    rtprio = "root" if root else f"RLIMIT_RTPRIO {resource.getrlimit(resource.RLIMIT_RTPRIO)[1]}"
    memlock = "root" if root else f"RLIMIT_MEMLOCK {resource.getrlimit(resource.RLIMIT_MEMLOCK)[1]}"
    governor = _read(cpu / "cpu0" / "cpufreq" / "scaling_governor") or "no cpufreq (a VM?)"
    clock = _read(cpu.parent / "clocksource" / "clocksource0" / "current_clocksource") or "unknown"
    asked = (f"SCHED_FIFO {safety.rt_priority}" if safety.rt_priority else "no SCHED_FIFO asked") + \
            (f", CPU {safety.rt_cpu}" if safety.rt_cpu is not None else ", any CPU") + \
            (", mlockall" if safety.rt_lock_memory else "")
    return Check("timing (information)", True,
                 f"kernel {preempt}; isolated CPUs {isolated}; the loop: {asked}, timer slack "
                 f"{realtime.TIMER_SLACK_NS} ns; SCHED_FIFO allowed by {rtprio}, memory locking by {memlock}; "
                 f"governor {governor}; clock source {clock} (README, \"Timing\": what brings the loop near "
                 f"the machine's floor)")


def _read(path: Path) -> str:
    try:
        return path.read_text().strip()
    except OSError:
        return ""


def interface_checks(interface: str, channel: str, bitrate: int) -> list[Check]:
    if interface != "socketcan":
        return [Check("interface", True, f"{interface}:{channel} (no kernel interface to inspect)")]
    sys_path = SYS_NET / channel
    if not sys_path.exists():
        return [Check("interface", False, f"{channel} does not exist. For a USB or PCIe adapter, is it plugged "
                                          f"in and its driver loaded (ip link)? For a test bus: "
                                          f"ip link add dev {channel} type vcan")]
    flags = int((sys_path / "flags").read_text(), 16)
    checks = [Check("interface up", bool(flags & 1),
                    "up" if flags & 1 else f"{channel} is down: ip link set {channel} up (after setting its bitrate)")]
    info = _link_details(channel)
    kind = info.get("linkinfo", {}).get("info_kind", "?")
    data = info.get("linkinfo", {}).get("info_data", {})
    if kind == "vcan":
        checks.append(Check("bitrate and state", True, "virtual CAN (vcan): no bit timing, always error-active"))
    else:
        rate = data.get("bittiming", {}).get("bitrate")
        state = data.get("state", "unknown")
        checks.append(Check("bitrate", rate == bitrate,
                            f"{rate} bit/s" if rate == bitrate else
                            f"{rate} bit/s, the configuration says {bitrate}: ip link set {channel} down; "
                            f"ip link set {channel} type can bitrate {bitrate} restart-ms 100; "
                            f"ip link set {channel} up"))
        checks.append(Check("controller state", state == "ERROR-ACTIVE",
                            "error-active" if state == "ERROR-ACTIVE" else
                            f"{state.lower()}: the controller has seen errors (termination? bitrate of the other "
                            f"nodes? wiring?); bus-off needs restart-ms or ip link set {channel} type can restart"))
    queue = int((sys_path / "tx_queue_len").read_text())
    checks.append(Check("tx queue", queue >= MIN_TXQUEUELEN,
                        f"txqueuelen {queue}" if queue >= MIN_TXQUEUELEN else
                        f"txqueuelen {queue} is short: a stall would drop commands (ENOBUFS); "
                        f"ip link set {channel} txqueuelen 1000"))
    return checks


def drive_checks(experiment: Experiment) -> list[Check]:
    """Start the drives as a run would (boot, identity, SDO set-up), check heartbeats and
    limits, then leave them disabled."""
    from ..rig import open_rig

    checks = []
    with open_rig(experiment, "can", 1) as (device, _):
        try:
            device.open()
        except DeviceFault as exc:
            return [Check("drives", False, str(exc))]
        try:
            ids = ", ".join(f"{d.name()}: vendor {i['vendor_id']:#x}, product {i['product_code']:#x}"
                            for d, i in zip(device.drives, device.identities()))
            checks.append(Check("drives", True, f"booted, identity as expected, configured ({ids})"))
            checks.append(_heartbeats(device, experiment.bus.heartbeat_ms / 1000.0))
            checks.append(_limits(device, experiment))
            checks += [Check(f"units of {d.name()}", True, d.scaling.describe()) for d in device.drives]
            checks.append(_approach(device, experiment))
        finally:
            device.disarm()
            device.close()
    return checks


def drive_scalings(experiment: Experiment) -> list:
    """Each joint's units as its drive reports them (start-up as a run does, nothing enabled)."""
    from ..rig import open_rig

    with open_rig(experiment, "can", 1) as (device, _):
        device.open()
        try:
            return [d.scaling for d in device.drives]
        finally:
            device.disarm()
            device.close()


def _heartbeats(device, period: float) -> Check:
    since = time.time()
    deadline = time.monotonic() + 3 * period + 0.1
    while time.monotonic() < deadline:
        if all(d.last_heartbeat and d.last_heartbeat >= since for d in device.drives):
            return Check("heartbeats", True, f"every drive beats (every {period * 1e3:g} ms)")
        time.sleep(period / 10)
    silent = [d.name() for d in device.drives if not (d.last_heartbeat and d.last_heartbeat >= since)]
    return Check("heartbeats", False, f"none from {', '.join(silent)} within {3 * period:g} s (0x1017 set to "
                                      f"{period * 1e3:g} ms)")


def _limits(device, experiment: Experiment) -> Check:
    """The torque each drive will enforce at its joint (0x6072 × 0x6076 × gear, read back) against
    the configuration's."""
    mismatched, found = [], []
    for drive, limit in zip(device.drives, experiment.torque_limit):
        enforced = abs(drive.scaling.torque_from_wire(drive.read(0x6072)))
        step = drive.scaling.joint_resolution()[1]
        found.append(f"{drive.name()} {enforced:g} N·m")
        if abs(enforced - limit) > step:
            mismatched.append(f"{drive.name()} enforces {enforced:g} N·m, the configuration says {limit:g}")
    return Check("torque limits", not mismatched, "; ".join(mismatched) or ", ".join(found))


def _link_details(channel: str) -> dict:
    try:
        out = subprocess.run(["ip", "-details", "-json", "link", "show", channel], capture_output=True, text=True,
                             timeout=5)
        return json.loads(out.stdout)[0] if out.returncode == 0 else {}
    except (OSError, ValueError, IndexError, subprocess.SubprocessError):
        return {}


def _approach(device, experiment: Experiment) -> Check:
    """Where the arm is (read by SDO) and the move a run would make from there to trial 1's start."""
    try:
        move = plan_approach(experiment, device.read_state())
    except Fault as exc:
        return Check("approach", False, str(exc))
    return Check("approach", True, move.describe() if move else "none: the arm is at the trajectory's start")


def dry_run(experiment: Experiment, seconds: float = 1.0) -> list[str]:
    """Start-up to Operation Enabled, `seconds` of zero-torque cycles, and back to disabled:
    the whole path except the torque. Returns each joint's units, the approach a run would make
    (planned, not moved) and the CiA 402 state changes the host saw."""
    import numpy as np

    from ..rig import open_rig

    period = experiment.sample_period
    with open_rig(experiment, "can", 1) as (device, _):
        device.open()
        try:
            steps = [c.line().strip() for c in [Check(f"units of {d.name()}", True, d.scaling.describe())
                                                 for d in device.drives] + [_approach(device, experiment)]]
            device.arm()
            start = time.perf_counter()
            for k in range(int(seconds / period)):
                time.sleep(max(0.0, start + k * period - time.perf_counter()))
                device.exchange(np.zeros(2))
                device.check()
        finally:
            device.disarm()
            device.close()
    return steps + [e["description"] for e in device.events()]


def command(args, drawing: Drawing) -> int:
    """`scara-hil doctor`."""
    from ..rig import drives_running

    try:
        experiment = experiment_from(args)
    except ConfigError as exc:           # the first check a rig fails: said as doctor says any other
        print(f"scara-hil doctor {args.config}:\n{Check('configuration', False, str(exc)).line()}\n"
              f"the configuration is refused: not ready to arm", file=sys.stderr)
        return NOT_READY
    with drives_running(experiment) as experiment:
        checks = diagnose(experiment)
    print(f"scara-hil doctor {args.config} ({experiment.bus.interface}:{experiment.bus.channel}):")
    print("\n".join(c.line() for c in checks))
    failed = [c for c in checks if not c.ok]
    print(f"{len(failed)} of {len(checks)} checks failed: not ready to arm" if failed else "ready to arm")
    return NOT_READY if failed else 0


def dbc_command(args, drawing: Drawing) -> int:
    """`scara-hil dbc`: the cyclic frames as a DBC database."""
    from ..can.dbc import cyclic_database

    experiment = experiment_from(args)
    out = output_file(args.out, args.overwrite) if args.out else None      # refused before the drives start
    scalings = drive_scalings(experiment) if args.units_from_drives else None
    text = cyclic_database(experiment.bus.drives, scalings).as_dbc_string()
    if out:
        out.write_text(text)
        print(f"wrote {args.out}")
    else:
        print(text)
    return 0
