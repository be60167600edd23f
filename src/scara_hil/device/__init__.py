"""The Device interface the loop uses, and its rigs: direct simulation and CAN joint drives."""
from .base import Device, DeviceFault, JointState

__all__ = ["Device", "DeviceFault", "JointState"]
