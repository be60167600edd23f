"""The paper's controllers: PD baseline, nonadaptive and adaptive optimal learning."""
from .controller import Controller, TorqueComponents

__all__ = ["Controller", "TorqueComponents"]
