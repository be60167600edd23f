"""Bus load of one control cycle from CAN frame bit lengths with worst-case bit stuffing.

A classical base-format frame with n data bytes has 47 + 8n bits (SOF, 11-bit id, RTR, IDE,
r0, DLC, data, CRC 15, delimiters, ACK, EOF 7, intermission 3). Stuffing applies to the 34 + 8n
bits from SOF to the CRC and adds at most one bit per four after the first: ⌊(34 + 8n − 1)/4⌋.
"""


def frame_bits(data_bytes: int) -> int:
    """Worst-case length in bits of a base-format (11-bit id) data frame, intermission included."""
    if not 0 <= data_bytes <= 8:
        raise ValueError(f"a classical CAN frame carries 0..8 bytes, not {data_bytes}")
    return 47 + 8 * data_bytes + (34 + 8 * data_bytes - 1) // 4


def cycle_load(frame_sizes, period_s: float, bitrate: int) -> float:
    """Fraction of the bus one cycle's frames occupy, e.g. 0.28 for 28 %."""
    return sum(frame_bits(n) for n in frame_sizes) / (period_s * bitrate)
