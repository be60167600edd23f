"""Physics shared by the controller, the simulated plant and firmware_sim."""
from .parameters import Arm, Link
from .scara import ScaraModel
from .trajectory import Trajectory

__all__ = ["Arm", "Link", "ScaraModel", "Trajectory"]
