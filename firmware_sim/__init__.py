"""Emulated firmware of the SCARA's joint drives: CANopen slaves (CiA 301 + CiA 402, CST mode)
around the SCARA dynamics. The other side of the wire: it shares only scara_hil.model (physics)
and scara_hil.drive (the drive description), never the controller, loop or device code (of the
loop's process set-up, only the timer slack its own threads want too)."""
from .arm import ArmEmulator
from .drive import JointDrive

__all__ = ["ArmEmulator", "JointDrive"]
