"""One joint drive seen from the host: boot-up, identity, SDO configuration with read-back, and
the CiA 402 state machine up to Operation Enabled and back down."""
from __future__ import annotations

import threading
import time

import canopen
from canopen.sdo.exceptions import SdoAbortedError, SdoCommunicationError

from ..drive import cia402, cob_id
from ..drive.cia402 import State
from ..drive.description import DriveDescription, Scaling

TRANSMISSION_SYNCHRONOUS = 1
NMT_RESET_NODE = 0x81
COB_DISABLED = 0x80000000


class DriveError(RuntimeError):
    """A drive that cannot be brought up or kept up, with the node and the reason."""


class DriveClient:
    def __init__(self, network: canopen.Network, node_id: int, joint: int,
                 description: DriveDescription):
        self.node_id, self.joint, self.description = node_id, joint, description
        self.node = network.add_node(node_id, description.object_dictionary(node_id))
        self.node.sdo.RESPONSE_TIMEOUT = 1.0     # drives answer in ms; this only bounds a dead one
        self._booted = threading.Event()
        self.last_heartbeat: float | None = None
        self.emergencies: list[canopen.emcy.EmcyError] = []
        network.subscribe(cob_id.heartbeat(node_id), self._on_heartbeat)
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

    def check_identity(self, vendor_id: int, product_code: int) -> dict:
        identity = {"vendor_id": self.read(0x1018, 1), "product_code": self.read(0x1018, 2),
                    "revision": self.read(0x1018, 3), "serial": self.read(0x1018, 4)}
        if (identity["vendor_id"], identity["product_code"]) != (vendor_id, product_code):
            raise DriveError(f"{self.name()} has the wrong identity: vendor 0x{identity['vendor_id']:X}, product "
                             f"0x{identity['product_code']:X}; the rig expects vendor 0x{vendor_id:X}, "
                             f"product 0x{product_code:X}")
        return identity

    def configure(self, torque_limit_nm: float, sample_period: float, heartbeat_ms: int) -> Scaling:
        """CST mode, max torque, sync period, heartbeat and the cyclic PDO mapping, each read back."""
        self.scaling = Scaling(self.read(0x6076) / 1000.0, self.read(0x608F, 1) / self.read(0x608F, 2))
        max_torque = self.scaling.torque_to_wire(torque_limit_nm)
        if not 0 < max_torque <= 0xFFFF:
            raise DriveError(f"{self.name()}: torque limit {torque_limit_nm:g} N·m is {max_torque} ‰ of its "
                             f"rated {self.scaling.rated_torque_nm:g} N·m, outside 0x6072's range")
        self.write(0x6060, 0, self.description.mode_of_operation)
        self.write(0x6072, 0, max_torque)
        self.write(0x1006, 0, int(round(sample_period * 1e6)))
        self.write(0x1017, 0, heartbeat_ms)
        self._map("rpdo", 0x1400, 0x1600, self.description.rpdos)
        self._map("tpdo", 0x1800, 0x1A00, self.description.tpdos)
        return self.scaling

    def _map(self, kind, comm_base, map_base, pdos) -> None:
        wanted = {p.number: p.layout for p in pdos}
        for n in range(1, 5):
            cob = cob_id.pdo(kind, n, self.node_id)
            self.write(comm_base + n - 1, 1, COB_DISABLED | cob)
            if n not in wanted:
                continue
            words = wanted[n].mapping_words()
            self.write(map_base + n - 1, 0, 0)
            for sub, word in enumerate(words, start=1):
                self.write(map_base + n - 1, sub, word)
            self.write(map_base + n - 1, 0, len(words))
            self.write(comm_base + n - 1, 2, TRANSMISSION_SYNCHRONOUS)
            self.write(comm_base + n - 1, 1, cob)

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
