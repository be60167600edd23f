"""Direct simulation: no bus, as fast as the machine allows."""
from .simulator import SimulationResult, simulate, simulate_batch

__all__ = ["SimulationResult", "simulate", "simulate_batch"]
