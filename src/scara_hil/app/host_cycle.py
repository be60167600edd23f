"""What the host's work per cycle costs, phase by phase, against python canopen's PDO path for
the same exchange, measured side by side in one run (`scara-hil bench`, README "Timing").

The phases are the loop's own (loop/cycles.py, the same _Cycles code a run executes), over drives
that answer each SYNC at once in the sending thread, so nothing is waited for:
- wire: CyclicExchange.cycle, two RPDOs and SYNC encoded and sent, four TPDOs decoded to SI;
- state: the rest of CanDevice.exchange (the CiA 402 state checks, the state predictor);
- controller: the controller step, the torque guard and the stale-command hold;
- checks: the sample's entry in the trial's records (its figures' data), the stale policy, the
  soft limits, the device's watchdogs, the cycle's timing record;
- log: the cycle's records built as the loop and the frame tap build them (schemas' rows),
  pickled as the writer thread sends them.
canopen's path: a RemoteNode per drive from the same EDS with the same PDO maps, per cycle
`rpdo[1][...].raw = ...`, `rpdo[1].transmit()`, `network.sync.transmit()`, the TPDOs through
canopen's own `on_message` into the maps, read back with `.raw` and scaled the same way. The
two are timed in alternating blocks, so a machine's drift moves both.
"""
from __future__ import annotations

import pickle
import statistics
import time

import can
import canopen
import numpy as np

from ..can.cyclic import CyclicExchange
from ..config import Experiment
from ..control import Controller
from ..drive import cia402, cob_id
from ..log import schemas
from ..loop.cycles import _Cycles, _EventLog
from ..rig import open_rig

PHASES = ("wire", "state", "controller", "checks", "log")
TPDO_VALUES = {"Statusword": 0x27, "Position actual value": 1000, "Velocity actual value": 1000,
               "Torque actual value": 1000}
FRAMES_PER_CYCLE = 7          # two RPDOs and SYNC out, four TPDOs back: what the frame log records


class LoopbackDrives(can.BusABC):
    """Swallows the commands and, on SYNC, hands `deliver` its TPDOs at once in the calling
    thread: the host's own cost, without a bus or another thread."""

    def __init__(self):
        super().__init__(channel="loopback")
        self.answer: list[tuple[int, bytes]] = []
        self.deliver = None

    def send(self, msg, timeout=None):
        if msg.arbitration_id == cob_id.SYNC:
            for cob, data in self.answer:
                self.deliver(cob, data, 0.0)

    def _recv_internal(self, timeout):
        return None, False          # everything was delivered during send


def loopback_exchange(drives, timeout: float) -> tuple[CyclicExchange, LoopbackDrives]:
    """The drives' cyclic exchange over drives that answer each SYNC at once, in the sending
    thread (enabled, every other object 1000 on the wire)."""
    loopback = LoopbackDrives()
    exchange = CyclicExchange(canopen.Network(), loopback, drives, timeout)
    loopback.deliver = exchange.on_tpdo
    loopback.answer = [(cob, layout.pack(*([0x27] + [1000] * (len(layout.objects) - 1))))
                       for cob, layout in exchange.tpdo_layouts()]
    return exchange, loopback


class _HostLoop:
    """The loop's trial cycle (_Cycles.trial_sample) over loopback drives, each phase timed."""

    def __init__(self, experiment: Experiment, device):
        self.device = device
        self.exchange, self.loopback = loopback_exchange(device.drives, experiment.bus.feedback_timeout)
        device.exchange_path = self.exchange
        self.controller = Controller(experiment, input_delay=1)
        self.cycles = _Cycles(experiment, device, self.controller, False, None, _EventLog(device, None))
        self.cycles.start()
        state = device.exchange(np.zeros(2))
        self.m = experiment.samples_per_trial
        self.desired = np.array([state.q, np.zeros(2), np.zeros(2)])   # on the spot: the limits hold
        self.cycles.table = np.repeat(self.desired[None], self.m, axis=0)
        self.k = 0
        wire = self.exchange.cycle
        self.wire_s = 0.0

        def timed(*args, **kwargs):
            started = time.perf_counter()
            fb = wire(*args, **kwargs)
            self.wire_s = time.perf_counter() - started
            return fb
        self.exchange.cycle = timed

    def run(self, n: int) -> dict[str, list[float]]:
        out = {name: [] for name in (*PHASES, "whole")}
        timing = self.cycles._timing(n)
        loop, device = self.cycles, self.device
        for _ in range(n):
            k, j = self.k, self.k % self.m
            if k % 40 == 0:         # the drives' heartbeats, as a real bus brings them (untimed)
                for drive in device.drives:
                    device.network.notify(cob_id.heartbeat(drive.node_id), bytearray([5]), time.time())
            started = time.perf_counter()
            state, step, saturated = loop.trial_sample(k, j, timing)
            after_checks = time.perf_counter()
            records = [schemas.cycle_row(k, 0, state, self.desired, step, loop.tau, saturated,
                                         self.controller.learning_state(j)),
                       schemas.timing_row(k, 0, 0.0, 0.0, (0.0, 0.0, 0.0, 0.0), 0.0, False),
                       *(schemas.frame_row(k, 0, 0x181, b"\x00" * 8, True, False, False)
                         for _ in range(FRAMES_PER_CYCLE))]
            pickle.dumps(records, protocol=5)
            ended = time.perf_counter()
            exchange = loop.t_exchange - loop.woke
            out["wire"].append(self.wire_s)
            out["state"].append(exchange - self.wire_s)
            out["controller"].append(loop.t_control - loop.t_exchange)
            out["checks"].append(after_checks - loop.t_control)
            out["log"].append(ended - after_checks)
            out["whole"].append(ended - started)
            self.k += 1
        return out

    def close(self) -> None:
        self.loopback.shutdown()


def canopen_cycles(device, n: int) -> list[float]:
    """Seconds per cycle of the same exchange written with canopen's RemoteNode PDO maps."""
    network = canopen.Network()
    loopback = LoopbackDrives()
    network.bus = loopback
    loopback.deliver = network.notify
    maps, scalings = [], []
    for drive in device.drives:
        node = canopen.RemoteNode(drive.node_id, str(drive.description.eds))
        network.add_node(node)
        rpdo = node.rpdo[1]
        rpdo.clear()
        for name in ("Controlword", "Target torque"):
            rpdo.add_variable(name)
        rpdo.cob_id, rpdo.trans_type, rpdo.enabled = cob_id.pdo("rpdo", 1, drive.node_id), 1, True
        tpdos = []
        for number, names in ((1, ("Statusword", "Position actual value")),
                              (2, ("Velocity actual value", "Torque actual value"))):
            tpdo = node.tpdo[number]
            tpdo.clear()
            for name in names:
                tpdo.add_variable(name)
            tpdo.cob_id, tpdo.trans_type, tpdo.enabled = cob_id.pdo("tpdo", number, drive.node_id), 1, True
            tpdo.subscribe()
            tpdos.append(tpdo)
            loopback.answer.append((tpdo.cob_id, _pack(tpdo, TPDO_VALUES)))
        maps.append((rpdo, tpdos))
        scalings.append(drive.scaling)
    arrived = {"n": 0}

    def on_tpdo(_map):
        arrived["n"] += 1
    for _, tpdos in maps:
        for tpdo in tpdos:
            tpdo.add_callback(on_tpdo)
    times, wire = [], [100, -100]
    for _ in range(n):
        started = time.perf_counter()
        arrived["n"] = 0
        for (rpdo, _), torque in zip(maps, wire):
            rpdo["Controlword"].raw = cia402.ENABLE_OPERATION
            rpdo["Target torque"].raw = torque
            rpdo.transmit()
        network.sync.transmit()
        q, qd, tau = np.zeros(2), np.zeros(2), np.zeros(2)
        for j, ((_, (first, second)), scale) in enumerate(zip(maps, scalings)):
            cia402.state_of(first["Statusword"].raw)
            q[j] = scale.position_from_wire(first["Position actual value"].raw)
            qd[j] = scale.velocity_from_wire(second["Velocity actual value"].raw)
            tau[j] = scale.torque_from_wire(second["Torque actual value"].raw)
        times.append(time.perf_counter() - started)
    assert arrived["n"] == 4 and np.isfinite(q + qd + tau).all()
    loopback.shutdown()
    return times


def _pack(pdo_map, values) -> bytes:
    """The frame a drive would send for this map, through canopen's own encoding."""
    for var in pdo_map:
        var.raw = values[var.name]
    return bytes(pdo_map.data)


def host_phases(experiment: Experiment, cycles: int = 2000, blocks: int = 5) -> dict:
    """Median µs of each phase and of the whole host cycle, canopen's path beside it, and the
    ratio whole / canopen (the goal: at most 0.5); `blocks` alternating blocks of `cycles`.
    And, for reference, the whole cycle through the emulated drives in lockstep."""
    with open_rig(experiment, "can", 1) as (device, _):
        device.open()           # the drives' scalings come from their answers, as in a run
        device.arm()
        emulated = []           # for reference: the whole cycle through the emulated drives
        for _ in range(min(cycles, 2000)):
            started = time.perf_counter()
            device.exchange(np.array([12.0, 1.5]))
            emulated.append(time.perf_counter() - started)
        device.disarm()         # the emulated drives stopped safely: they see no SYNC from here on
        device.armed = True     # the loopback drives report operation enabled: an armed run's path,
        device._read_in_background(False)       # with no reader thread, as in a run's cyclic phase
        over_the_bus = device.exchange_path
        host = _HostLoop(experiment, device)
        ours = {name: [] for name in (*PHASES, "whole")}
        theirs = []
        host.run(200)           # warm: first calls, caches
        for _ in range(blocks):
            for name, values in host.run(cycles).items():
                ours[name].extend(values)
            theirs.extend(canopen_cycles(device, cycles))
        host.close()
        device.exchange_path = over_the_bus
        device.armed = False
        device.close()
    out = {f"{name}_us": statistics.median(values) * 1e6 for name, values in ours.items()}
    out["canopen_pdo_path_us"] = statistics.median(theirs) * 1e6
    out["emulated_cycle_us"] = statistics.median(emulated) * 1e6
    out["emulated_cycle_p99_us"] = float(np.percentile(emulated, 99) * 1e6)
    out["whole_over_canopen"] = out["whole_us"] / out["canopen_pdo_path_us"]
    return out
