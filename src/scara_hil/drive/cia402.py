"""The CiA 402 drive state machine: statusword decoding and controlword commands (both sides)."""
from __future__ import annotations

import functools
from enum import Enum


class State(Enum):
    NOT_READY_TO_SWITCH_ON = "not ready to switch on"
    SWITCH_ON_DISABLED = "switch on disabled"
    READY_TO_SWITCH_ON = "ready to switch on"
    SWITCHED_ON = "switched on"
    OPERATION_ENABLED = "operation enabled"
    QUICK_STOP_ACTIVE = "quick stop active"
    FAULT_REACTION_ACTIVE = "fault reaction active"
    FAULT = "fault"


# (mask, value) of the statusword for each state (CiA 402 table 30).
_STATUS = {
    State.NOT_READY_TO_SWITCH_ON: (0x4F, 0x00),
    State.SWITCH_ON_DISABLED: (0x4F, 0x40),
    State.READY_TO_SWITCH_ON: (0x6F, 0x21),
    State.SWITCHED_ON: (0x6F, 0x23),
    State.OPERATION_ENABLED: (0x6F, 0x27),
    State.QUICK_STOP_ACTIVE: (0x6F, 0x07),
    State.FAULT_REACTION_ACTIVE: (0x4F, 0x0F),
    State.FAULT: (0x4F, 0x08),
}
VOLTAGE_ENABLED = 1 << 4
REMOTE = 1 << 9

# Controlword commands (bits 0-3 and 7).
SHUTDOWN = 0x06
SWITCH_ON = 0x07
ENABLE_OPERATION = 0x0F
DISABLE_VOLTAGE = 0x00
QUICK_STOP = 0x02
DISABLE_OPERATION = 0x07
FAULT_RESET = 0x80

CST = 10                      # 0x6060 mode of operation: cyclic synchronous torque


def supported_modes(bits) -> tuple[int, ...]:
    """The modes of operation 0x6502 declares: bit m − 1 set for mode m (1..32); none where it
    gives no number (an EDS without its default, a read that returned no integer)."""
    if not isinstance(bits, int):
        return ()
    return tuple(m for m in range(1, 33) if bits >> (m - 1) & 1)


def supported_modes_bits(modes) -> int:
    """0x6502 for these modes (supported_modes' inverse)."""
    return sum(1 << (m - 1) for m in modes if 1 <= m <= 32)

# Cyclic synchronous modes: a target received before SYNC k acts from SYNC k on, while the
# state reported at SYNC k was sampled before it: a command acts one cycle later than under a
# plain zero-order hold.
CYCLIC_SYNC_INPUT_DELAY = 1


@functools.cache        # every cycle, per drive: a lookup instead of walking the table
def state_of(statusword: int) -> State | None:
    for state, (mask, value) in _STATUS.items():
        if statusword & mask == value:
            return state
    return None


def statusword_of(state: State) -> int:
    word = _STATUS[state][1] | REMOTE
    if state in (State.READY_TO_SWITCH_ON, State.SWITCHED_ON, State.OPERATION_ENABLED,
                 State.QUICK_STOP_ACTIVE):
        word |= VOLTAGE_ENABLED
    return word


def next_state(state: State, controlword: int, previous: int, quick_stop_option: int = 2) -> State:
    """The drive's transition for a controlword (CiA 402 figure 9; automatic ones excluded).

    Quick stop active returns to operation enabled (transition 16) only when the quick-stop
    option code 0x605A is 5..8 ("stay in quick stop"); otherwise the stop runs to its end.
    """
    if state is State.FAULT:
        rising_reset = controlword & FAULT_RESET and not previous & FAULT_RESET
        return State.SWITCH_ON_DISABLED if rising_reset else state
    if state in (State.NOT_READY_TO_SWITCH_ON, State.FAULT_REACTION_ACTIVE):
        return state
    if controlword & FAULT_RESET:
        return state
    low = controlword & 0x0F
    if not low & 0x02:                                   # disable voltage: xx0x
        return State.SWITCH_ON_DISABLED
    if low & 0x06 == 0x02:                               # quick stop: x01x
        if state is State.OPERATION_ENABLED:
            return State.QUICK_STOP_ACTIVE
        return State.SWITCH_ON_DISABLED if state is not State.QUICK_STOP_ACTIVE else state
    if low & 0x07 == 0x06:                               # shutdown: x110
        return State.READY_TO_SWITCH_ON if state is not State.QUICK_STOP_ACTIVE else state
    if low == 0x07:                                      # switch on / disable operation
        if state in (State.READY_TO_SWITCH_ON, State.OPERATION_ENABLED):
            return State.SWITCHED_ON
        return state
    if low == 0x0F:                                      # enable operation (switch on + enable)
        if state is State.SWITCHED_ON or (state is State.QUICK_STOP_ACTIVE and 5 <= quick_stop_option <= 8):
            return State.OPERATION_ENABLED
        if state is State.READY_TO_SWITCH_ON:
            return State.SWITCHED_ON
        return state
    return state
