"""Limits, miss policies and the one fault path every failure takes to the safe state."""
from .faults import Fault

__all__ = ["Fault"]
