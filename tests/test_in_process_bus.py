"""InProcessBus: python-can's virtual-bus semantics (every other receiver on the channel gets its
own copy, own frames only when asked, marked as sent) at less cost, interoperating with plain
virtual buses on the same channel."""
import uuid

import can
import pytest

from scara_hil.can.in_process import InProcessBus


@pytest.fixture
def channel():
    return f"in-process-{uuid.uuid4().hex[:8]}"


def frame(data=b"\x01\x02\x03"):
    return can.Message(arbitration_id=0x181, data=bytearray(data), is_extended_id=False)


def test_every_other_bus_on_the_channel_gets_the_frame_and_not_the_sender(channel):
    with InProcessBus(channel) as a, InProcessBus(channel) as b, can.Bus(interface="virtual", channel=channel) as plain:
        sent = frame()
        a.send(sent)
        for bus in (b, plain):
            got = bus.recv(1.0)
            assert (got.arbitration_id, bytes(got.data), got.is_rx, got.channel) == (0x181, b"\x01\x02\x03", True, channel)
            assert got is not sent and got.data is not sent.data
            assert bus.recv(0.0) is None
        assert a.recv(0.0) is None


def test_a_receivers_copy_is_its_own(channel):
    """A sender that reuses its message (a cyclic task's modify_data) must not change what was
    already delivered, nor one receiver's edit another's frame."""
    with InProcessBus(channel) as a, InProcessBus(channel) as b, InProcessBus(channel) as c:
        sent = frame()
        a.send(sent)
        sent.data[0] = 0xFF
        got_b, got_c = b.recv(1.0), c.recv(1.0)
        got_b.data[1] = 0xEE
        assert bytes(got_c.data) == b"\x01\x02\x03"
        assert got_b.data[0] == 0x01


def test_own_frames_come_back_marked_as_sent_when_asked(channel):
    with InProcessBus(channel, receive_own_messages=True) as a, InProcessBus(channel) as b:
        a.send(frame())
        echo, other = a.recv(1.0), b.recv(1.0)
        assert echo.is_rx is False and other.is_rx is True


def test_a_plain_virtual_bus_reaches_it(channel):
    with can.Bus(interface="virtual", channel=channel) as plain, InProcessBus(channel) as lean:
        plain.send(frame(b"\x09"))
        got = lean.recv(1.0)
        assert bytes(got.data) == b"\x09" and got.is_rx


def test_a_full_plain_receiver_is_a_send_error(channel):
    with InProcessBus(channel) as lean, can.Bus(interface="virtual", channel=channel, rx_queue_size=1) as plain:
        lean.send(frame())
        with pytest.raises(can.CanOperationError):
            lean.send(frame(), timeout=0.01)
        assert plain.recv(0.0) is not None


def test_a_shut_bus_leaves_the_channel_and_refuses_to_send(channel):
    a, b = InProcessBus(channel), InProcessBus(channel)
    b.shutdown()
    a.send(frame())              # nobody left to receive: nothing raised
    with pytest.raises(can.CanOperationError):
        b.send(frame())
    a.shutdown()
