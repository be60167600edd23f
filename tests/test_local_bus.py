"""The `local` python-can interface (scara_hil/can/local_bus.py): a bus every process on the
machine that opens the same group and port shares, with python-can's own-message semantics."""
import random

import can
import pytest

GROUP = "ff11::5ca:4111"


@pytest.fixture
def open_bus():
    port, made = random.randint(40000, 60000), []

    def make(**kwargs):
        made.append(can.Bus(interface="local", channel=GROUP, port=kwargs.pop("port", port), **kwargs))
        return made[-1]
    yield make
    for bus in made:
        bus.shutdown()


def test_every_other_node_gets_the_frame_as_sent(open_bus):
    a, b, c = open_bus(), open_bus(), open_bus()
    a.send(can.Message(arbitration_id=0x181, data=b"\x27\x06\x00\x10\x00\x00", is_extended_id=False))
    a.send(can.Message(arbitration_id=0x1ABCDEF, is_extended_id=True, is_remote_frame=True, dlc=3))
    for bus in (b, c):
        first, second = bus.recv(1.0), bus.recv(1.0)
        assert (first.arbitration_id, bytes(first.data), first.is_extended_id, first.is_rx) == (
            0x181, b"\x27\x06\x00\x10\x00\x00", False, True)
        assert (second.arbitration_id, second.is_extended_id, second.is_remote_frame, second.dlc) == (
            0x1ABCDEF, True, True, 3)
    assert a.recv(0.0) is None                      # its own frames: not handed back


def test_own_frames_come_back_marked_as_sent_when_asked(open_bus):
    a, b = open_bus(receive_own_messages=True), open_bus()
    b.send(can.Message(arbitration_id=0x281, data=b"\x01", is_extended_id=False))
    a.send(can.Message(arbitration_id=0x201, data=b"\x0f\x00\x10\x00", is_extended_id=False))
    got = [a.recv(1.0), a.recv(1.0)]
    assert sorted((m.arbitration_id, m.is_rx) for m in got) == [(0x201, False), (0x281, True)]


def test_another_port_is_another_bus_and_fd_frames_are_refused(open_bus):
    a, other = open_bus(), open_bus(port=random.randint(20000, 39999))
    a.send(can.Message(arbitration_id=0x80, data=b"", is_extended_id=False))
    assert other.recv(0.05) is None
    with pytest.raises(can.CanOperationError, match="classic CAN"):
        a.send(can.Message(arbitration_id=0x80, data=bytes(12), is_fd=True, is_extended_id=False))
