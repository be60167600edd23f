"""The Device interface the loop uses, and its rigs: direct simulation and CAN joint drives."""
from ..errors import DeviceFault
from .base import Device, JointState

__all__ = ["Device", "DeviceFault", "JointState"]
