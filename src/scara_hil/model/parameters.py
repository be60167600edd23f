"""Physical link parameters of the arm and their map to the paper's θ1..θ10."""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

LINK_KEYS = ("mass", "length", "com", "inertia", "viscous", "coulomb")


@dataclass(frozen=True)
class Link:
    mass: float      # kg
    length: float    # m, joint axis to next joint axis
    com: float       # m, joint axis to centre of mass
    inertia: float   # kg·m², about the centre of mass, vertical axis
    viscous: float   # N·m·s/rad
    coulomb: float   # N·m


@dataclass(frozen=True)
class Arm:
    link1: Link
    link2: Link

    def theta(self) -> np.ndarray:
        """θ = (m1 lc1², m2 l1², m2 lc2², m2 l1 lc2, I1, I2, k1, k2, p1, p2), paper section 4."""
        a, b = self.link1, self.link2
        return np.array([
            a.mass * a.com**2, b.mass * a.length**2, b.mass * b.com**2, b.mass * a.length * b.com,
            a.inertia, b.inertia, a.viscous, b.viscous, a.coulomb, b.coulomb,
        ])

    def scaled(self, factor: float) -> "Arm":
        """Every mass, inertia and friction coefficient times factor; lengths kept (they are measured)."""
        def scale(link: Link) -> Link:
            return replace(link, mass=link.mass * factor, inertia=link.inertia * factor,
                           viscous=link.viscous * factor, coulomb=link.coulomb * factor)
        return Arm(scale(self.link1), scale(self.link2))
