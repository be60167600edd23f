"""The arm as URDF, from the configuration's own link parameters.

Two links in the horizontal plane, joint axes vertical: joint1 at the base, joint2 at link 1's
length along its x axis, the tool at link 2's length. Link and joint names are the ones the logs
use (`/joint_states`, `/tf`), so Foxglove's 3D panel moves the model by them. The inertials are
the paper's: mass, centre of mass along x, inertia about the vertical axis through it; joint
dynamics carry the viscous and Coulomb friction and the actuator limits. pinocchio loads the
file and reproduces the model's D(q) (tests/test_foxglove.py). The shipped scara.urdf is the
paper's arm: `python -m scara_hil.viz.urdf` regenerates it.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..log.schemas import FRAMES, JOINTS
from ..model.parameters import Arm, Link

URDF_FILE = Path(__file__).with_name("scara.urdf")      # the paper's arm (configs/paper.yaml)

COLOURS = {"base": "0.5 0.5 0.5 1", "link1": "0.16 0.38 0.67 1", "link2": "0.85 0.45 0.12 1", "tool": "0.2 0.2 0.2 1"}
HEIGHT = 0.05                  # m: each link's visual slab, link 2 above link 1


def experiment_urdf(experiment) -> str:
    """The URDF of a configuration's arm (its true plant: what the emulated drives move)."""
    return urdf(experiment.robot, experiment.torque_limit, experiment.safety.soft_velocity)


def urdf(arm: Arm, torque_limit: np.ndarray, velocity_limit: np.ndarray | None = None, name: str = "scara") -> str:
    base, link1, link2, tool = FRAMES
    velocity = velocity_limit if velocity_limit is not None else np.full(2, 10.0)
    parts = [f'<?xml version="1.0"?>\n<robot name="{name}">',
             f'  <link name="{base}">\n{_visual(_cylinder(0.08, 0.3), (0, 0, -0.15), "base")}\n  </link>',
             _link(link1, arm.link1, 0.0), _link(link2, arm.link2, HEIGHT),
             f'  <link name="{tool}">\n{_visual(_cylinder(0.015, 0.12), (0, 0, HEIGHT), "tool")}\n  </link>']
    for j, (parent, child, offset) in enumerate(((base, link1, 0.0), (link1, link2, arm.link1.length))):
        dynamics = (arm.link1, arm.link2)[j]
        parts.append(
            f'  <joint name="{JOINTS[j]}" type="continuous">\n'
            f'    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
            f'    <origin xyz="{offset:.6g} 0 0" rpy="0 0 0"/>\n    <axis xyz="0 0 1"/>\n'
            f'    <limit effort="{float(torque_limit[j]):.6g}" velocity="{float(velocity[j]):.6g}"/>\n'
            f'    <dynamics damping="{dynamics.viscous:.6g}" friction="{dynamics.coulomb:.6g}"/>\n'
            f'  </joint>')
    parts.append(f'  <joint name="tool_joint" type="fixed">\n    <parent link="{link2}"/>\n    <child link="{tool}"/>\n'
                 f'    <origin xyz="{arm.link2.length:.6g} 0 0" rpy="0 0 0"/>\n  </joint>')
    parts.append("</robot>\n")
    return "\n".join(parts)


def _link(name: str, link: Link, z: float) -> str:
    # ixx = iyy = izz keeps the tensor physically valid; only izz acts (the arm is planar)
    inertia = f'ixx="{link.inertia:.6g}" iyy="{link.inertia:.6g}" izz="{link.inertia:.6g}" ixy="0" ixz="0" iyz="0"'
    box = f'<box size="{link.length:.6g} 0.06 {HEIGHT * 0.8:.6g}"/>'
    return (f'  <link name="{name}">\n'
            f'    <inertial>\n      <origin xyz="{link.com:.6g} 0 0" rpy="0 0 0"/>\n'
            f'      <mass value="{link.mass:.6g}"/>\n      <inertia {inertia}/>\n    </inertial>\n'
            f'{_visual(box, (link.length / 2, 0, z), name)}\n'
            f'{_visual(_cylinder(0.04, HEIGHT), (0, 0, z), name)}\n  </link>')


def _visual(geometry: str, xyz, colour: str) -> str:
    x, y, z = xyz
    return (f'    <visual>\n      <origin xyz="{x:.6g} {y:.6g} {z:.6g}" rpy="0 0 0"/>\n'
            f'      <geometry>{geometry}</geometry>\n'
            f'      <material name="{colour}"><color rgba="{COLOURS[colour]}"/></material>\n    </visual>')


def _cylinder(radius: float, length: float) -> str:
    return f'<cylinder radius="{radius:.6g}" length="{length:.6g}"/>'


if __name__ == "__main__":
    from ..config import load_experiment
    URDF_FILE.write_text(experiment_urdf(load_experiment("paper")))
    print(URDF_FILE)
