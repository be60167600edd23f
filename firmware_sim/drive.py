"""One joint drive: object dictionary, SDO server, NMT, heartbeat and EMCY (canopen's LocalNode),
the CiA 402 state machine, and the cyclic PDOs decoded and encoded by hand."""
from __future__ import annotations

import logging
import math
import struct
import threading
import time
from fractions import Fraction

import canopen
from canopen.sdo import SdoAbortedError

from scara_hil.drive import cia402, cob_id
from scara_hil.drive.cia402 import State
from scara_hil.drive.description import DriveDescription, Scaling
from scara_hil.drive.profile import ObjectRef, UnitOverrides
from scara_hil.drive.pdo import PdoLayout

log = logging.getLogger("firmware_sim")

EMCY_PDO_LENGTH = 0x8210          # PDO not processed due to length error
EMCY_OVER_CURRENT = 0x2310        # continuous over-current
EMCY_HEARTBEAT = 0x8130           # life guard / heartbeat error
EMCY_RPDO_TIMEOUT = 0x8250        # RPDO timeout: here no SYNC or no RPDO within the timeout
ABORT_VALUE_RANGE = 0x06090030    # value range of parameter exceeded
POLARITY_REVERSED = 0xC0          # 0x607E: position and velocity polarity
ABORT_NOT_MAPPABLE = 0x06040041   # object cannot be mapped to the PDO
ABORT_PDO_LENGTH = 0x06040042     # the mapped objects exceed the PDO length
ABORT_UNSUPPORTED_ACCESS = 0x06010000   # here: a mapping written out of CiA 301's order
PDO_NOT_VALID = 0x80000000        # COB-ID bit 31: the PDO does not exist
NUMERIC_TYPES = frozenset(canopen.objectdictionary.INTEGER_TYPES) | frozenset(canopen.objectdictionary.FLOAT_TYPES)
INT16_MAX, INT32_MAX = 0x7FFF, 0x7FFFFFFF
NMT_START, NMT_STOP, NMT_PRE_OP, NMT_RESET_NODE, NMT_RESET_COMM = 1, 2, 128, 129, 130


class JointDrive:
    """A CiA 402 servo drive in cyclic synchronous torque mode, as any CANopen master sees it."""

    def __init__(self, node_id: int, description: DriveDescription, network: canopen.Network,
                 rated_torque_nm: float, counts_per_rev: int, *, product_code: int | None = None,
                 supported_modes: tuple[int, ...] | None = None, mounting: tuple[float, int, int] = (1.0, 1, 0),
                 units: UnitOverrides = UnitOverrides(), max_torque: int | None = None):
        """The motor (rated torque, encoder, mounting) is kept where the drive's EDS has its
        object: CiA 402's (0x6076, 0x608F, 0x6091, 0x607E, 0x607C), else the manufacturer object
        the profile's `units:` names; an EDS with neither leaves it to the master's profile.
        supported_modes: what 0x6060 accepts (default: what the EDS declares in 0x6502, else CST).
        max_torque: 0x6072 as this drive keeps it in its own memory, through resets (‰)."""
        self.node_id = node_id
        self.description = description
        self.node = canopen.LocalNode(node_id, description.object_dictionary(node_id))
        # each role's object as this drive's EDS has it (a vendor's may keep one elsewhere)
        self._at = at = {role: index for index, role in description.roles.items()}
        self._process = {at["statusword"], 0x6061, at["position"], at["velocity"], at["torque"], 0x603F}
        self._motor = (rated_torque_nm, counts_per_rev, product_code)
        self._mounting = mounting                    # gear ratio, polarity, zero offset (increments)
        self._units = units
        self._held_max_torque = max_torque
        od = self.node.object_dictionary
        declared = od[0x6502].default if 0x6502 in od else None
        self.supported_modes = supported_modes or cia402.supported_modes(declared) or (cia402.CST,)
        network.add_node(self.node)
        # NMT and SDO pass through this drive first: silent until boot() and while unpowered.
        network.unsubscribe(0, self.node.nmt.on_command)
        network.unsubscribe(self.node.sdo.rx_cobid, self.node.sdo.on_request)
        network.subscribe(0, self._on_nmt)
        network.subscribe(self.node.sdo.rx_cobid, self._on_sdo)
        self.network = network
        self.node.add_write_callback(self._on_write)
        self.node.add_read_callback(self._on_read)
        self._wrap_set_data()
        self.counters = {"rpdo": 0, "rpdo_bad_length": 0, "rpdo_ignored": 0, "tpdo": 0, "tpdo_outside_window": 0, "emcy": 0}
        self.powered = False                         # until boot(): nothing answered before the boot-up
        self._boot_lock = threading.RLock()          # a master's NMT or SDO waits for boot() to end
        self.position = self.velocity = 0            # the encoder as last sampled (wire units)
        # Why the drive last stopped outlives an NMT reset, for a restarted host to read.
        self.error_code = 0                          # 0x603F
        self.errors: list[int] = []                  # 0x1003, newest first
        od = self.node.object_dictionary
        self._history_size = len(od[0x1003].subindices) - 1 if 0x1003 in od else 0
        self._reset_application()

    # -- state ------------------------------------------------------------------------------
    def _wrap_set_data(self) -> None:
        """canopen calls write callbacks before storing; refresh the cached parameters after."""
        store = self.node.set_data

        def set_data(index, subindex, data, check_writable=False):
            store(index, subindex, data, check_writable)
            self._after_write(index, subindex, None, data)
        self.node.set_data = set_data

    def _reset_application(self) -> None:
        """Power-on values: OD defaults plus this motor's rated torque and encoder."""
        self.node.data_store.clear()
        rated, counts, product = self._motor
        od, units = self.node.object_dictionary, self._units
        self._store_unit(0x6076, 0, units.rated_torque_nm, int(round(rated * 1000)))    # mN·m
        self._store_unit(0x608F, 1, units.counts_per_rev, int(counts))
        if product is not None:
            self._store(0x1018, 2, product)
        if self._held_max_torque is not None:
            self._store(0x6072, 0, self._held_max_torque)
        gear, polarity, zero = self._mounting
        if 0x6091 in od:                             # 0x6091: motor / shaft revolutions
            revolutions = Fraction(gear).limit_denominator(1000)
            self._store(0x6091, 1, revolutions.numerator)
            self._store(0x6091, 2, revolutions.denominator)
        elif isinstance(units.gear_ratio, ObjectRef):
            self._store(units.gear_ratio.index, units.gear_ratio.subindex, gear)
        if 0x607E in od:
            self._store(0x607E, 0, POLARITY_REVERSED if polarity < 0 else 0)
        if 0x607C in od:
            self._store(0x607C, 0, zero)
        if 0x6502 in od:                             # bit m - 1: mode m accepted by 0x6060
            self._store(0x6502, 0, cia402.supported_modes_bits(self.supported_modes))
        self.state = State.SWITCH_ON_DISABLED        # NOT READY passes on its own after self-test
        self.controlword = 0
        self.target_torque = 0                       # per mille of rated
        self.applied_torque = 0                      # per mille, what the motor produces
        self.last_sync = self.last_rpdo = None       # when the last one came (monotonic)
        self.consumer_time, self.last_host_heartbeat = 0.0, None     # 0x1016 back to its default
        self.heartbeat_lost = False
        self.aborted_at = None                       # when a watchdog tripped (monotonic)
        self._rpdos: dict[int, PdoLayout] = {}
        self._tpdos: list[tuple[int, PdoLayout]] = []
        self._rpdo_deadlines: dict[int, float] = {}  # COB-ID -> s: its event timer 0x14xx:5 (deadline monitoring)
        self._rpdo_seen: dict[int, float] = {}       # COB-ID -> when it last came (monotonic)
        self._refresh_parameters()

    def _store_unit(self, index: int, subindex: int, ref, value) -> None:
        if index in self.node.object_dictionary:
            self._store(index, subindex, value)
        elif isinstance(ref, ObjectRef):
            self._store(ref.index, ref.subindex, value)

    def _unit(self, index: int, read, ref, motor: float, per_unit: float = 1.0) -> float:
        """A motor parameter as the drive computes with it: from where it is kept (_store_unit)."""
        if index in self.node.object_dictionary:
            return read()
        if isinstance(ref, ObjectRef):
            return self.value(ref.index, ref.subindex) / per_unit
        return motor

    def _store(self, index, subindex, value) -> None:
        obj = self._od(index, subindex)
        self.node.data_store.setdefault(index, {})[subindex] = obj.encode_raw(value)

    def _od(self, index, subindex):
        obj = self.node.object_dictionary[index]
        return obj if isinstance(obj, canopen.objectdictionary.ODVariable) else obj[subindex]

    def value(self, index: int, subindex: int = 0):
        return self._od(index, subindex).decode_raw(self.node.get_data(index, subindex))

    def _refresh_parameters(self) -> None:
        """Parameters the cyclic path uses, read from the OD once per change, not per SYNC."""
        od, units, (rated, counts, _) = self.node.object_dictionary, self._units, self._motor
        gear = self._unit(0x6091, lambda: self.value(0x6091, 1) / self.value(0x6091, 2), units.gear_ratio,
                          self._mounting[0])
        sign = -1 if 0x607E in od and self.value(0x607E) & POLARITY_REVERSED else 1
        zero = self.value(0x607C) if 0x607C in od else 0
        self.scaling = Scaling(self._unit(0x6076, lambda: self.value(0x6076) / 1000.0, units.rated_torque_nm, rated,
                                          per_unit=1000.0),
                               self._unit(0x608F, lambda: self.value(0x608F, 1) / self.value(0x608F, 2),
                                          units.counts_per_rev, counts),
                               gear, sign, zero)
        # an EDS without one: the drive's own limit (the wire's range), an immediate stop, CiA 402's defaults
        self.max_torque = self.value(0x6072) if 0x6072 in od else INT16_MAX
        self.torque_slope = self.value(0x6087) if 0x6087 in od else INT32_MAX
        self.quick_stop_option = self.value(0x605A) if 0x605A in od else 2
        self.mode = self.value(0x6060) if 0x6060 in od else 0
        self.sync_window = self.value(0x1007) / 1e6 if 0x1007 in od else 0.0   # s; 0: none

    @property
    def nmt_state(self) -> str:
        return self.node.nmt.state

    def bus_off(self) -> None:
        """The CAN controller went bus-off: nothing sent or heard; the drive's own watchdog
        sees the SYNCs stop and reacts per 0x6007."""
        self.powered = False
        self.node.nmt.stop_heartbeat()

    def boot(self) -> None:
        """Boot-up message, then PRE-OPERATIONAL with the heartbeat of 0x1017: the last step of a
        power-on or reset, so a master that answers the boot-up at once finds the drive ready."""
        with self._boot_lock:
            self.powered = True
            self.node.nmt.state = "INITIALISING"
            self.node.nmt.state = "PRE-OPERATIONAL"

    def shutdown(self) -> None:
        self.node.nmt.stop_heartbeat()

    # -- NMT and SDO ----------------------------------------------------------------------------
    def _on_sdo(self, can_id, data, timestamp) -> None:
        with self._boot_lock:
            if self.powered:
                self.node.sdo.on_request(can_id, data, timestamp)

    def _on_nmt(self, can_id, data, timestamp) -> None:
        if len(data) != 2 or data[1] not in (0, self.node_id):
            return
        command = data[0]
        with self._boot_lock:
            if not self.powered:
                return
            if command in (NMT_STOP, NMT_PRE_OP, NMT_RESET_COMM) and self.state is State.OPERATION_ENABLED:
                self._abort_connection()
            if command in (NMT_RESET_NODE, NMT_RESET_COMM):
                self.node.nmt.stop_heartbeat()
                if command == NMT_RESET_NODE:
                    self._reset_application()
                self.boot()
                return
            self.node.nmt.on_command(can_id, data, timestamp)
            if command == NMT_START:
                self._build_pdos()

    def _on_write(self, index, subindex, od, data) -> None:
        if index == 0x6060:
            mode = struct.unpack("<b", data)[0]
            if mode not in self.supported_modes:
                raise SdoAbortedError(ABORT_VALUE_RANGE)
        elif index == self._at["controlword"]:
            self._controlword(struct.unpack("<H", data)[0])
        elif index == 0x1003:                        # sub 0 (the rest is read-only): 0 clears it
            if data[0]:
                raise SdoAbortedError(ABORT_VALUE_RANGE)
            self.errors = []
        elif 0x1600 <= index <= 0x1603 or 0x1A00 <= index <= 0x1A03:
            self._check_remap(index, subindex, data[0])

    def _check_remap(self, index: int, subindex: int, first_byte: int) -> None:
        """A mapping changes in CiA 301's order only: the PDO made invalid (its COB-ID's bit 31),
        the count (sub 0) set to 0, the entries written, then the count; a write out of that
        order is refused (0x06010000), so a PDO never runs on a half-written mapping."""
        if not self.value(index - 0x200, 1) & PDO_NOT_VALID:        # 0x16xx → 0x14xx, 0x1Axx → 0x18xx
            raise SdoAbortedError(ABORT_UNSUPPORTED_ACCESS)
        if subindex > 0 and self.value(index, 0) != 0:
            raise SdoAbortedError(ABORT_UNSUPPORTED_ACCESS)
        if subindex == 0 and first_byte:
            self._check_mapping(index, first_byte)

    def _check_mapping(self, index: int, count: int) -> None:
        """A PDO mapping is checked when its count (sub 0) is written and refused by SDO abort,
        as CiA 301 has it, rather than found unusable at NMT start."""
        words = [self.value(index, s) for s in range(1, count + 1)]
        if sum(word & 0xFF for word in words) > 64:
            raise SdoAbortedError(ABORT_PDO_LENGTH)
        try:
            layout = PdoLayout.from_mapping_words(self.node.object_dictionary, words)
        except (KeyError, ValueError):
            raise SdoAbortedError(ABORT_NOT_MAPPABLE) from None
        if not all(self._od(o.index, o.subindex).pdo_mappable for o in layout.objects):
            raise SdoAbortedError(ABORT_NOT_MAPPABLE)

    def _after_write(self, index, subindex, od, data) -> None:
        if index in (0x6060, 0x6072, 0x6076, 0x6087, 0x605A, 0x608F, 0x6091, 0x607E, 0x607C, 0x1007):
            self._refresh_parameters()
        elif index == 0x1016:
            self._watch_host_heartbeat()

    def _watch_host_heartbeat(self) -> None:
        """0x1016:1 = producer node << 16 | time (ms): consume that node's heartbeat."""
        entry = self.value(0x1016, 1)
        node, self.consumer_time = (entry >> 16) & 0x7F, (entry & 0xFFFF) / 1000.0
        if node and self.consumer_time:
            self.network.subscribe(cob_id.heartbeat(node), self._on_host_heartbeat)

    def _on_host_heartbeat(self, can_id, data, timestamp) -> None:
        self.last_host_heartbeat = time.monotonic()
        self.heartbeat_lost = False

    def watchdog(self, now: float, sync_timeout: float, dt: float) -> None:
        """Called every few ms, SYNC or not: communication lost while enabled (SYNC, RPDO, an
        RPDO's own event timer or the host heartbeat, each watched from its first arrival) →
        EMCY, then 0x6007; and a quick
        stop keeps ramping the torque down even when no SYNC comes any more. A drive that is
        off the bus (bus-off) still runs this: its power stage is on."""
        if (self.consumer_time and self.last_host_heartbeat is not None and not self.heartbeat_lost
                and now - self.last_host_heartbeat > self.consumer_time):
            self.heartbeat_lost = True          # CiA 301: a consumer timeout in any state, said once per loss
            if self.state is not State.OPERATION_ENABLED:
                self.emergency(EMCY_HEARTBEAT, fault=False)
        if self.state is State.OPERATION_ENABLED:
            lost = None
            if any(t is not None and now - t > sync_timeout for t in (self.last_sync, self.last_rpdo)):
                lost = EMCY_RPDO_TIMEOUT, "SYNC/RPDO timeout"
            elif any(now - self._rpdo_seen[cob] > limit for cob, limit in self._rpdo_deadlines.items()
                     if cob in self._rpdo_seen):
                lost = EMCY_RPDO_TIMEOUT, "RPDO event timer (0x14xx:5) expired"
            elif (self.consumer_time and self.last_host_heartbeat is not None
                  and now - self.last_host_heartbeat > self.consumer_time):
                lost = EMCY_HEARTBEAT, "host heartbeat lost"
            if lost:
                log.warning("node %d: %s -> EMCY 0x%04X, abort connection (0x6007 = %d)", self.node_id,
                            lost[1], lost[0], self.value(0x6007))
                self.aborted_at = now
                self._abort_connection(lost[0])
        if self.state is State.QUICK_STOP_ACTIVE and self.last_sync is not None and now - self.last_sync > dt:
            self.latch_torque(dt)

    def sync_timeout(self, default: float) -> float:
        """Its SYNC/RPDO watchdog: the object its description names, as the master wrote it (0:
        off), else `default` (the configuration's safety.drive_sync_timeout)."""
        watchdog = self.description.watchdog
        if watchdog is None:
            return default
        seconds = self.value(watchdog.index, watchdog.subindex) * watchdog.seconds_per_unit
        return seconds if seconds > 0 else math.inf

    def _process_values(self) -> dict[int, int]:
        """What the drive measures or decides now, not a stored parameter (read live by SDO and
        TPDO): state, mode, torque and error as they are, the encoder as sampled."""
        at = self._at
        return {at["statusword"]: cia402.statusword_of(self.state), 0x6061: self.mode, at["position"]: self.position,
                at["velocity"]: self.velocity, at["torque"]: self.applied_torque, 0x603F: self.error_code}

    def _on_read(self, index, subindex, od):
        if index in self._process:
            return self._process_values()[index]
        if (od.value is None and od.default is None and od.data_type in NUMERIC_TYPES
                and subindex not in self.node.data_store.get(index, {})):
            return 0            # a number the EDS gives no default (a mapping's count): a drive still holds one
        if index == 0x1003:
            if subindex == 0:
                return len(self.errors)
            return self.errors[subindex - 1] if subindex <= len(self.errors) else 0
        return None

    def _controlword(self, word: int) -> None:
        old = self.state
        self.state = cia402.next_state(self.state, word, self.controlword, self.quick_stop_option)
        self.controlword = word
        if self.state not in (State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE):
            self.applied_torque = 0                  # a disabled power stage produces no torque
        if old is State.FAULT and self.state is not State.FAULT:
            self.error_code = 0
            self._store(0x1001, 0, 0)
            if self.powered:                         # CiA 301: the error cleared, said on the bus
                self.node.emcy.reset()             # EMCY 0x0000, error register 0
        if old is not self.state:
            log.info("node %d: %s -> %s", self.node_id, old.value, self.state.value)

    # -- PDOs --------------------------------------------------------------------------------
    def _build_pdos(self) -> None:
        """Layouts from this drive's own mapping parameters, as the master left them."""
        self._rpdos, self._tpdos, self._rpdo_deadlines, self._rpdo_seen = {}, [], {}, {}
        for kind, base_comm, base_map in (("rpdo", 0x1400, 0x1600), ("tpdo", 0x1800, 0x1A00)):
            for n in range(4):
                cob = self.value(base_comm + n, 1)
                count = self.value(base_map + n, 0)
                if cob & 0x80000000 or count == 0:
                    continue
                words = [self.value(base_map + n, s) for s in range(1, count + 1)]
                layout = PdoLayout.from_mapping_words(self.node.object_dictionary, words)
                if kind == "rpdo":
                    self._rpdos[cob & 0x7FF] = layout
                    self.network.subscribe(cob & 0x7FF, self._on_rpdo)
                    timer_ms = self.value(base_comm + n, 5) if 5 in self.node.object_dictionary[base_comm + n] else 0
                    if timer_ms:
                        self._rpdo_deadlines[cob & 0x7FF] = timer_ms / 1000.0
                else:
                    self._tpdos.append((cob & 0x7FF, layout))

    def _on_rpdo(self, can_id, data, timestamp) -> None:
        layout = self._rpdos.get(can_id)
        if layout is None or not self.powered or self.nmt_state != "OPERATIONAL":
            self.counters["rpdo_ignored"] += 1
            return
        if len(data) < layout.size:
            self.counters["rpdo_bad_length"] += 1
            self.emergency(EMCY_PDO_LENGTH, fault=False)
            return
        self.counters["rpdo"] += 1
        self.last_rpdo = self._rpdo_seen[can_id] = time.monotonic()
        for obj, value in zip(layout.objects, layout.unpack(bytes(data[:layout.size]))):
            if obj.index == self._at["controlword"]:
                self._controlword(value)
            elif obj.index == self._at["target_torque"]:
                self.target_torque = value

    def latch_torque(self, dt: float) -> int:
        """At SYNC: the torque (per mille) the motor holds until the next SYNC.

        Operation enabled: the target, clamped to ±max torque 0x6072. Quick stop: down to zero
        at the torque slope 0x6087, then switch-on disabled (0x605A ≤ 4). Otherwise: none.
        """
        if self.state is State.OPERATION_ENABLED:
            limit = self.max_torque
            self.applied_torque = max(-limit, min(limit, self.target_torque))
        elif self.state is State.QUICK_STOP_ACTIVE:
            step = max(1, int(self.torque_slope * dt))
            torque = self.applied_torque
            self.applied_torque = 0 if abs(torque) <= step else torque - step * (1 if torque > 0 else -1)
            if self.applied_torque == 0 and self.quick_stop_option <= 4:
                self.state = State.SWITCH_ON_DISABLED
        else:
            self.applied_torque = 0
        return self.applied_torque

    def sample(self, position: int, velocity: int) -> None:
        """The encoder (wire units) at a SYNC, or at power-on: what 0x6064 and 0x606C report."""
        self.position, self.velocity = position, velocity

    def tpdo_frames(self, position: int, velocity: int, since_sync: float = 0.0) -> list[tuple[int, bytes]]:
        """TPDOs of this SYNC (transmission type 1), from the values sampled at the SYNC; any
        other object a master mapped is sent as the object dictionary holds it. Past the
        synchronous window 0x1007 (`since_sync` s after the SYNC was sent) they are discarded,
        as CiA 301 has it: a master must never take last period's state for this one's."""
        self.sample(position, velocity)
        if not self.powered or self.nmt_state != "OPERATIONAL":
            return []
        if self.sync_window and since_sync > self.sync_window:
            self.counters["tpdo_outside_window"] += 1
            return []
        values = self._process_values()
        self.counters["tpdo"] += len(self._tpdos)
        return [(cob, layout.pack(*(values[o.index] if o.index in values else self.value(o.index, o.subindex)
                                    for o in layout.objects)))
                for cob, layout in self._tpdos]

    # -- faults ------------------------------------------------------------------------------
    def emergency(self, code: int, *, fault: bool) -> None:
        """EMCY frame, the code kept in 0x603F and 0x1003 and its class in 0x1001 (generic,
        current, communication); with fault, the drive goes to FAULT and drops the torque. Off
        the bus (bus-off) the error is recorded, not sent."""
        kind = {0x2000: 0x02, 0x8000: 0x10}.get(code & 0xF000, 0)
        register = self.value(0x1001) | 0x01 | kind
        if fault:
            self.state = State.FAULT
            self.applied_torque = 0
        self.error_code = code
        self.errors = [code, *self.errors][:self._history_size]
        self._store(0x1001, 0, register)
        if self.powered:
            self.node.emcy.send(code, register)
        self.counters["emcy"] += 1

    def _abort_connection(self, code: int | None = None) -> None:
        """Communication lost while enabled: an EMCY with `code` says why (none for an NMT stop
        or reset, which the master commanded), then 0x6007 what to do: 1 fault, 2 disable
        voltage, 3 quick stop."""
        option = self.value(0x6007)
        if option == 1:
            self.emergency(code or EMCY_HEARTBEAT, fault=True)
        elif code is not None:
            self.emergency(code, fault=False)
        if option == 2:
            self.state = State.SWITCH_ON_DISABLED
        elif option == 3:
            self.state = State.QUICK_STOP_ACTIVE
