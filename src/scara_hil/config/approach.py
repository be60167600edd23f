"""`approach:`: how the arm gets from where it rests to the trajectory's start, and to a park pose."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .yaml_reader import Section


@dataclass(frozen=True)
class ApproachSpec:
    enabled: bool                      # False: trial 1 starts wherever the arm is (the paper's assumption)
    max_velocity: np.ndarray | None    # rad/s per joint; None: 1.1 × the trajectory's own peak
    max_acceleration: np.ndarray | None  # rad/s² per joint; None: 1.1 × the trajectory's peak
    torque_share: float                # the move's predicted torque stays below this share of the limit
    min_duration: float                # s
    whole_periods: bool                # the approach lasts whole trajectory periods (see loop/moves.py)
    stiffness: np.ndarray | None       # N·m/rad per joint; None: from the damping, critically damped
    damping: np.ndarray | None         # N·m·s/rad per joint; None: half the delayed loop's limit
    tolerance: float                   # rad: |e| allowed at the hand-over to trial 1 (or at the park pose)
    velocity_tolerance: float          # rad/s: |ė| allowed there
    park: np.ndarray | None            # rad: the pose `--park` (or park_after) brings the arm to
    park_after: bool                   # park after the last trial without being asked


def read_approach(section: Section) -> ApproachSpec:
    def optional(name, **checks):
        return section.array(name, (2,), **checks) if section.has(name) else None
    spec = ApproachSpec(
        enabled=section.boolean("enabled", True),
        max_velocity=optional("max_velocity", positive=True),
        max_acceleration=optional("max_acceleration", positive=True),
        torque_share=section.number("torque_share", 0.5, positive=True, maximum=1.0),
        min_duration=section.number("min_duration", 1.0, positive=True),
        whole_periods=section.boolean("whole_periods", True),
        stiffness=optional("stiffness", positive=True),
        damping=optional("damping", positive=True),
        tolerance=section.number("tolerance", 0.01, positive=True),
        velocity_tolerance=section.number("velocity_tolerance", 0.1, positive=True),
        park=optional("park"),
        park_after=section.boolean("park_after", False),
    )
    if spec.park_after and spec.park is None:
        raise section.error("park_after", "needs approach.park, the pose to park at")
    section.finish()
    return spec
