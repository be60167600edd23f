"""One joint drive seen from the host: boot-up, identity, SDO configuration with read-back (its
units from its own objects, the configured `sdo:` writes, the PDO mapping through canopen's PDO
API), and the CiA 402 state machine up to Operation Enabled and back down."""
from __future__ import annotations

import threading
import time

import canopen
from canopen.sdo.exceptions import SdoAbortedError, SdoCommunicationError

from ..drive import cia402, cob_id
from ..drive.cia402 import State
from ..drive.description import Scaling
from ..drive.profile import DriveProfile, ObjectRef
from ..errors import RIG, ScaraHilError

NMT_RESET_NODE = 0x81
POSITION_POLARITY, VELOCITY_POLARITY = 0x80, 0x40      # 0x607E bits


class DriveError(ScaraHilError, RuntimeError):
    """A drive that cannot be brought up or kept up, with the node and the reason."""
    exit_status = RIG
    headline = "drives not ready: "


class DriveClient:
    def __init__(self, network: canopen.Network, profile: DriveProfile):
        self.profile, self.description = profile, profile.description
        self.node_id, self.joint = profile.node_id, profile.joint
        self.network = network
        self.node = network.add_node(profile.node_id, profile.description.object_dictionary(profile.node_id))
        self.node.sdo.RESPONSE_TIMEOUT = 1.0     # drives answer in ms; this only bounds a dead one
        self._booted = threading.Event()
        self.last_heartbeat: float | None = None
        self.emergencies: list[canopen.emcy.EmcyError] = []
        network.subscribe(cob_id.heartbeat(self.node_id), self._on_heartbeat)
        self.node.emcy.add_callback(self.emergencies.append)
        self.scaling: Scaling | None = None

    def _on_heartbeat(self, can_id, data, timestamp) -> None:
        self.last_heartbeat = timestamp
        if len(data) >= 1 and data[0] == 0:
            self._booted.set()

    def name(self) -> str:
        return f"joint {self.joint} (node {self.node_id})"

    # -- start-up ------------------------------------------------------------------------------
    def reset_and_wait_for_boot(self, timeout: float) -> None:
        self._booted.clear()
        self.node.nmt.send_command(NMT_RESET_NODE)
        if not self._booted.wait(timeout):
            raise DriveError(f"{self.name()} never booted: no boot-up message (0x{cob_id.heartbeat(self.node_id):X}) "
                             f"within {timeout:g} s of an NMT reset. Is it powered and on this bus?")

    def check_identity(self) -> dict:
        vendor_id, product_code = self.profile.vendor_id, self.profile.product_code
        identity = {"vendor_id": self.read(0x1018, 1), "product_code": self.read(0x1018, 2),
                    "revision": self.read(0x1018, 3), "serial": self.read(0x1018, 4)}
        if (identity["vendor_id"], identity["product_code"]) != (vendor_id, product_code):
            raise DriveError(f"{self.name()} has the wrong identity: vendor 0x{identity['vendor_id']:X}, product "
                             f"0x{identity['product_code']:X}; the rig expects vendor 0x{vendor_id:X}, "
                             f"product 0x{product_code:X}")
        return identity

    def configure(self, torque_limit_nm: float, sample_period: float, heartbeat_ms: int,
                  sync_window: float = 0.0, sync_timeout: float | None = None) -> Scaling:
        """Units from the drive's objects, CST mode, max torque (a lower one the drive holds kept
        where the profile says keep_lower: torque_limit_nm is what holds), sync period and window (0x1007:
        the feedback timeout), heartbeat, the drive's own watchdog (sync_timeout, where its
        description names the object), the configured `sdo:` writes and the cyclic PDO mapping:
        each written value read back."""
        self.scaling = self.read_scaling()
        max_torque = self.scaling.torque_limit_to_wire(torque_limit_nm)
        if not 0 < max_torque <= 0xFFFF:
            raise DriveError(f"{self.name()}: torque limit {torque_limit_nm:g} N·m is {max_torque} ‰ of its "
                             f"rated {self.scaling.rated_torque_nm:g} N·m × gear {self.scaling.gear_ratio:g}, "
                             f"outside 0x6072's range")
        self._set_mode(self.description.mode_of_operation)
        held = self.read(0x6072) if self.profile.max_torque == "keep_lower" else None
        if held is not None and held < max_torque:
            max_torque = held           # the drive's own lower limit (its commissioning): never raised
        else:
            self.write(0x6072, 0, max_torque)
        self.torque_limit_nm = max_torque * self.scaling.joint_resolution()[1]
        self.write(0x1006, 0, int(round(sample_period * 1e6)))
        if 0x1007 in self.node.object_dictionary:    # a TPDO later than the host waits is discarded, not misread
            self.write(0x1007, 0, int(round(sync_window * 1e6)))
        self.write(0x1017, 0, heartbeat_ms)
        watchdog = self.description.watchdog
        if watchdog is not None and sync_timeout is not None:     # the drive's own, where its description says
            self.write(watchdog.index, watchdog.subindex, watchdog.to_wire(sync_timeout))
        for entry in self.profile.sdo:
            try:
                self.write(entry.index, entry.subindex, entry.value)
            except DriveError as exc:
                raise DriveError(f"{exc}; it is in the profile's sdo: list: correct or remove that entry") from None
        self._map(self.node.rpdo, "rpdo", self.description.rpdos)
        self._map(self.node.tpdo, "tpdo", self.description.tpdos)
        return self.scaling

    def _set_mode(self, mode: int) -> None:
        """The mode of operation: refused up front where the drive says (0x6502) it lacks it,
        and confirmed by what it reports (0x6061) where it does not say: a drive that takes
        the write but stays in another mode would read our torques as something else."""
        od = self.node.object_dictionary
        if 0x6502 in od and 1 <= mode <= 32:
            supported = self.read(0x6502)
            if not supported >> (mode - 1) & 1:
                modes = list(cia402.supported_modes(supported))
                raise DriveError(f"{self.name()} does not support mode {mode} (0x6502 = 0x{supported:X}: modes "
                                 f"{modes or 'none'}); the loop needs cyclic synchronous torque (10)")
        self.write(0x6060, 0, mode)
        if 0x6061 in od and (shown := self.read(0x6061)) != mode:
            raise DriveError(f"{self.name()} took mode {mode} (0x6060) but reports mode {shown} (0x6061)")

    def read_scaling(self) -> Scaling:
        """Joint-side units: the configuration's overrides, else the drive's own 0x6076, 0x608F,
        0x6091, 0x607E and 0x607C (an EDS without one: CiA 402's default, 1 or 0)."""
        units = self.profile.units

        def value(override, index, read, default, per_unit=1.0):
            if isinstance(override, ObjectRef):          # a manufacturer's object holds it
                return self.read(override.index, override.subindex) / per_unit
            if override is not None:
                return override
            return read() if index in self.node.object_dictionary else default
        rated = value(units.rated_torque_nm, 0x6076, lambda: self.read(0x6076) / 1000.0, None, per_unit=1000.0)
        counts = value(units.counts_per_rev, 0x608F, lambda: self.read(0x608F, 1) / self.read(0x608F, 2), None)
        gear = value(units.gear_ratio, 0x6091, lambda: self.read(0x6091, 1) / self._nonzero(0x6091, 2), 1.0)
        sign = value(units.polarity, 0x607E, self._polarity, 1)
        zero = value(units.zero_offset, 0x607C, lambda: self.read(0x607C), 0)
        for name, v, index in (("rated torque", rated, 0x6076), ("encoder resolution", counts, 0x608F)):
            if v is None:
                raise DriveError(f"{self.name()}: its EDS has no 0x{index:04X} ({name}); give units."
                                 f"{'rated_torque_nm' if index == 0x6076 else 'counts_per_rev'} in its profile")
        try:
            return Scaling(rated, counts, gear, sign, zero)
        except ValueError as exc:
            raise DriveError(f"{self.name()}: unusable units ({exc}); check 0x6076/0x608F/0x6091 or give "
                             f"units: in its profile") from None

    def _nonzero(self, index: int, subindex: int) -> int:
        value = self.read(index, subindex)
        if value == 0:
            raise DriveError(f"{self.name()}: 0x{index:04X}:{subindex} reads 0; give units.gear_ratio in its profile")
        return value

    def _polarity(self) -> int:
        bits = self.read(0x607E) & (POSITION_POLARITY | VELOCITY_POLARITY)
        if bits not in (0, POSITION_POLARITY | VELOCITY_POLARITY):
            raise DriveError(f"{self.name()}: 0x607E = 0x{bits:02X} reverses position or velocity but not both; "
                             f"set both bits (0xC0) or neither, or give units.polarity")
        return -1 if bits else 1

    def _map(self, maps, kind: str, wanted) -> None:
        """Every PDO of `kind` through canopen's PdoMap (clear, add_variable, save), then read
        back from the drive; the ones not configured are disabled. canopen's own decoding is
        unsubscribed: the cyclic path has its precompiled layouts (can/cyclic.py)."""
        specs = {p.number: p for p in wanted}
        try:
            for number, pdo in maps.map.items():
                if number > 4:
                    continue
                pdo.read()
                pdo.clear()
                pdo.cob_id = cob_id.pdo(kind, number, self.node_id)
                spec = specs.get(number)
                pdo.enabled = spec is not None
                if spec is not None:
                    for obj in spec.layout.objects:
                        pdo.add_variable(obj.index, obj.subindex)
                    pdo.trans_type = spec.transmission
                pdo.save()
            for number, pdo in maps.map.items():
                if number <= 4:
                    pdo.read()
        except SdoAbortedError as exc:
            raise DriveError(f"{self.name()}: the drive refused its {kind.upper()} configuration: {exc}. Does its "
                             f"EDS allow this mapping?") from None
        except SdoCommunicationError as exc:
            raise DriveError(f"{self.name()}: no SDO answer configuring its {kind.upper()}s: {exc}") from None
        for pdo in maps.map.values():
            for can_id, callbacks in list(self.network.subscribers.items()):
                if pdo.on_message in callbacks:
                    self.network.unsubscribe(can_id, pdo.on_message)
        for number, pdo in maps.map.items():
            spec = specs.get(number)
            got = [(v.index, v.subindex, v.length) for v in pdo.map] if pdo.enabled else None
            expected = [(o.index, o.subindex, o.bits) for o in spec.layout.objects] if spec else None
            if number <= 4 and (got != expected or (spec and pdo.trans_type != spec.transmission)):
                raise DriveError(f"{self.name()}: {kind.upper()}{number} reads back {got} (type {pdo.trans_type}), "
                                 f"configured {expected}" + (f" (type {spec.transmission})" if spec else ""))

    def read_joint_state(self) -> tuple[float, float]:
        """(q, q̇) at the joint, from the position and velocity objects read by SDO."""
        index = {role: i for i, role in self.description.roles.items()}
        return (self.scaling.position_from_wire(self.read(index["position"])),
                self.scaling.velocity_from_wire(self.read(index["velocity"])))

    def start(self) -> None:
        self.node.nmt.state = "OPERATIONAL"

    # -- CiA 402 ---------------------------------------------------------------------------------
    def state(self) -> State | None:
        return cia402.state_of(self.read(0x6041))

    def enable(self, timeout: float = 0.5) -> None:
        """Fault reset if needed, then shutdown → switch on → enable operation. A drive already
        enabled is left alone (shutdown would cut its torque)."""
        state = self.state()
        if state is State.OPERATION_ENABLED:
            return
        if state is State.FAULT:
            self.write(0x6040, 0, 0, verify=False)
            self._command(cia402.FAULT_RESET, State.SWITCH_ON_DISABLED, timeout)
        self._command(cia402.SHUTDOWN, State.READY_TO_SWITCH_ON, timeout)
        self._command(cia402.SWITCH_ON, State.SWITCHED_ON, timeout)
        self._command(cia402.ENABLE_OPERATION, State.OPERATION_ENABLED, timeout)

    def disable(self, timeout: float = 0.5) -> None:
        """Quick stop (the drive ramps its torque to zero), then disable voltage."""
        if self.state() is State.OPERATION_ENABLED:
            self.write(0x6040, 0, cia402.QUICK_STOP, verify=False)
        self._command(cia402.DISABLE_VOLTAGE, State.SWITCH_ON_DISABLED, timeout)

    def _command(self, word: int, target: State, timeout: float) -> None:
        self.write(0x6040, 0, word, verify=False)
        end = time.monotonic() + timeout
        while True:
            state = self.state()
            if state is target:
                return
            if time.monotonic() > end:
                raise DriveError(f"{self.name()}: controlword 0x{word:04X} should lead to '{target.value}', "
                                 f"the drive is in '{state.value if state else 'an unknown state'}'")
            time.sleep(0.001)

    # -- SDO with clear errors ------------------------------------------------------------------
    def read(self, index: int, subindex: int = 0):
        try:
            return self._entry(index, subindex).raw
        except SdoAbortedError as exc:
            raise DriveError(f"{self.name()}: reading 0x{index:04X}:{subindex} was refused: {exc}") from None
        except SdoCommunicationError as exc:
            raise DriveError(f"{self.name()}: no SDO answer reading 0x{index:04X}:{subindex}: {exc}") from None

    def write(self, index: int, subindex: int, value: int, *, verify: bool = True) -> None:
        obj = self._entry(index, subindex)
        try:
            obj.raw = value
        except SdoAbortedError as exc:
            raise DriveError(f"{self.name()}: writing 0x{index:04X}:{subindex} ({obj.od.name}) = {value} was "
                             f"refused: {exc}") from None
        except SdoCommunicationError as exc:
            raise DriveError(f"{self.name()}: no SDO answer writing 0x{index:04X}:{subindex}: {exc}") from None
        if verify:
            back = self.read(index, subindex)
            if back != value:
                raise DriveError(f"{self.name()}: 0x{index:04X}:{subindex} ({obj.od.name}) reads back {back}, "
                                 f"written {value}")


    def _entry(self, index: int, subindex: int):
        if isinstance(self.node.object_dictionary[index], canopen.objectdictionary.ODVariable):
            return self.node.sdo[index]
        return self.node.sdo[index][subindex]
