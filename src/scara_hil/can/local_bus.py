"""python-can interface `local`: a CAN bus between processes on one machine.

Each frame is one UDP datagram to an interface-local IPv6 multicast group (ff11::/16, RFC 4291:
it never leaves the machine) in SocketCAN's 16-byte `struct can_frame` (id with its EFF / RTR
/ ERR flags, length, 8 data bytes). Every process that opens the same group and port sees every
frame, as on a wire. It does what python-can's udp_multicast does for this case at less than
half the cost per frame (no msgpack, no select before each read, no ancillary timestamps: a
cycle's three frames out and four back between two processes take 139 µs against 317 µs,
benchmarks/bench_cycle_paths.py), and it tells a process's own frames from the others': they are
dropped, or, with receive_own_messages, handed back marked as sent (is_rx False), as SocketCAN
does. Classic CAN only (no FD).
"""
from __future__ import annotations

import socket
import struct
import time

import can

FRAME = struct.Struct("=IB3x8s")         # SocketCAN's struct can_frame
EFF, RTR, ERR = 0x80000000, 0x40000000, 0x20000000
DEFAULT_GROUP, DEFAULT_PORT = "ff11::5ca:4111", 43114


class LocalBus(can.BusABC):
    def __init__(self, channel: str = DEFAULT_GROUP, port: int = DEFAULT_PORT, receive_own_messages: bool = False,
                 **kwargs):
        super().__init__(channel=channel, **kwargs)
        self.channel = channel
        self.channel_info = f"local multicast {channel} port {port}"
        self.receive_own_messages = receive_own_messages
        try:
            family, _, _, _, self._group = socket.getaddrinfo(channel, port, type=socket.SOCK_DGRAM)[0]
            self._rx = socket.socket(family, socket.SOCK_DGRAM)
            self._rx.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self._rx.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
            self._rx.bind(("", port))
            self._tx = socket.socket(family, socket.SOCK_DGRAM)      # its own port: how echoes are told apart
            if family == socket.AF_INET6:
                self._rx.setsockopt(socket.IPPROTO_IPV6, socket.IPV6_JOIN_GROUP,
                                    socket.inet_pton(family, channel) + struct.pack("@I", 0))
                self._tx.setsockopt(socket.IPPROTO_IPV6, socket.IPV6_MULTICAST_HOPS, 0)
            else:
                self._rx.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP,
                                    socket.inet_aton(channel) + struct.pack("@I", socket.INADDR_ANY))
                self._tx.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 0)
            self._tx.bind(("", 0))
            self._own = self._tx.getsockname()[1]
        except (OSError, IndexError) as exc:
            raise can.CanInitializationError(f"cannot join {channel} port {port}: {exc}") from exc
        self._timeout: float | None | str = "unset"

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if msg.is_fd:
            raise can.CanOperationError("the local bus carries classic CAN frames only")
        can_id = msg.arbitration_id | (EFF if msg.is_extended_id else 0) | (RTR if msg.is_remote_frame else 0) \
            | (ERR if msg.is_error_frame else 0)
        try:
            self._tx.sendto(FRAME.pack(can_id, msg.dlc, bytes(msg.data)), self._group)
        except OSError as exc:
            raise can.CanOperationError(f"send failed: {exc}", exc.errno) from exc

    def _recv_internal(self, timeout: float | None):
        if timeout != self._timeout:
            self._rx.settimeout(timeout)
            self._timeout = timeout
        try:
            data, sender = self._rx.recvfrom(FRAME.size)
        except (socket.timeout, BlockingIOError):
            return None, False
        except OSError as exc:
            raise can.CanOperationError(f"receive failed: {exc}", exc.errno) from exc
        own = sender[1] == self._own
        if own and not self.receive_own_messages:
            return None, False
        can_id, dlc, payload = FRAME.unpack(data)
        return can.Message(timestamp=time.time(), arbitration_id=can_id & 0x1FFFFFFF, is_extended_id=bool(can_id & EFF),
                           is_remote_frame=bool(can_id & RTR), is_error_frame=bool(can_id & ERR), dlc=dlc,
                           data=payload[:dlc], is_rx=not own, channel=self.channel, check=False), False

    def fileno(self) -> int:
        return self._rx.fileno()

    def shutdown(self) -> None:
        super().shutdown()
        self._rx.close()
        self._tx.close()
