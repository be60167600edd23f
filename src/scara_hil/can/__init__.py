"""CANopen / CiA 402 host side: drive set-up by SDO and NMT, and the cyclic PDO exchange."""
