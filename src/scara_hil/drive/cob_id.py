"""CiA 301's predefined connection set: the COB-ID of every message, written once for the host,
the emulator and the tools (a configured PDO COB-ID other than the default is not used here)."""
from __future__ import annotations

NMT, SYNC = 0x000, 0x80
EMCY, TPDO, RPDO, SDO_RESPONSE, SDO_REQUEST, HEARTBEAT = 0x80, 0x180, 0x200, 0x580, 0x600, 0x700


def pdo(kind: str, number: int, node: int) -> int:
    """The default COB-ID of RPDO or TPDO `number` (1..4) of `node`."""
    if not 1 <= number <= 4:
        raise ValueError(f"PDO number must be 1..4, got {number}")
    return {"rpdo": RPDO, "tpdo": TPDO}[kind] + 0x100 * (number - 1) + node


def heartbeat(node: int) -> int:
    """NMT error control (heartbeat, boot-up) of `node`."""
    return HEARTBEAT + node


def sent_by(node: int) -> set[int]:
    """Every COB-ID a drive `node` sends on: EMCY, its four TPDOs, SDO responses, heartbeat."""
    return {EMCY + node, SDO_RESPONSE + node, heartbeat(node)} | {pdo("tpdo", n, node) for n in range(1, 5)}


def sent_to(node: int) -> set[int]:
    """Every COB-ID the master sends to a drive `node` on: its four RPDOs and SDO requests."""
    return {SDO_REQUEST + node} | {pdo("rpdo", n, node) for n in range(1, 5)}
