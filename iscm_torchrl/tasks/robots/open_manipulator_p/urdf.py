"""Generate the OpenManipulator-Pro URDF from its published kinematics and our primitive geometry.

Joint origins, axes, limits and link masses are ROBOTIS's published values for the
OpenManipulator-Pro with the RH-P12-RN gripper (see ``shared/REFERENCE.md``). The vendor's
inertias are placeholders, so every link's inertia here is that of its own box, computed from the
box's size and the link's mass. Collision and visual shapes are boxes only: primitives render two
orders of magnitude faster than meshes on a CPU rasteriser.

At zero joint angles the upper arm stands vertical and the forearm and tool point along the base's
+x axis; ``tcp`` lies 0.14 m beyond the gripper base along the tool axis, between the fingertips.
The gripper is modelled as two prismatic fingers (the second mimics the first in the controller);
their 0.048 m travel each gives the RH-P12-RN's ~0.1 m stroke.

``python -m iscm_torchrl.tasks.robots.open_manipulator_p.urdf`` rewrites the committed URDF;
a test checks that the file and this generator agree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

URDF_PATH = Path(__file__).with_name("open_manipulator_p.urdf")

JOINT_LIMIT = math.pi  # rad: the vendor library's limits (the vendor URDF says pi/2, which keeps a
# tool pointing down from reaching past 0.45 m)
# rad/s, each actuator's no-load speed, the fastest it turns (ROBOTIS e-manual, Dynamixel-P
# specifications: emanual.robotis.com/docs/en/dxl/p/ph54-200-s500-r/, .../ph54-100-s500-r/,
# .../ph42-020-s300-r/): PH54-200-S500-R (joints 1-2) 33.1 rev/min, PH54-100-S500-R (3-4) 33.3,
# PH42-020-S300-R (5-6) 32.7. (Their continuous speeds, under rated load, are 29.0, 29.2 and 29.2.)
RPM = 2 * math.pi / 60  # rad/s per rev/min
PH54_200_VELOCITY = 33.1 * RPM
PH54_100_VELOCITY = 33.3 * RPM
PH42_020_VELOCITY = 32.7 * RPM
FINGER_TRAVEL = 0.048  # m, each finger
TCP_OFFSET = 0.14  # m, from the gripper base along the tool axis

WHITE = (0.85, 0.85, 0.87, 1.0)
DARK = (0.15, 0.15, 0.17, 1.0)


@dataclass(frozen=True)
class Box:
    """A box shape: centre ``xyz`` in the link frame (m), edge lengths ``size`` (m), ``rgba``."""

    xyz: tuple[float, float, float]
    size: tuple[float, float, float]
    rgba: tuple[float, float, float, float] = WHITE


@dataclass(frozen=True)
class Link:
    name: str
    mass: float  # kg
    box: Box | None  # None: a frame without geometry (tcp)


@dataclass(frozen=True)
class Joint:
    name: str
    type: str  # revolute, prismatic or fixed
    parent: str
    child: str
    xyz: tuple[float, float, float]  # origin in the parent frame, m
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    lower: float = -JOINT_LIMIT
    upper: float = JOINT_LIMIT
    velocity: float = PH42_020_VELOCITY  # rad/s (m/s for a prismatic joint)
    effort: float = 100.0


# Each box spans its link from its joint towards the next joint's origin.
LINKS: tuple[Link, ...] = (
    Link("base_link", 1.0, Box((0.0, 0.0, 0.055), (0.11, 0.11, 0.11), DARK)),
    Link("link1", 0.856, Box((0.0, 0.03, 0.02), (0.07, 0.09, 0.07))),
    Link("link2", 0.947, Box((0.015, -0.006, 0.14), (0.055, 0.055, 0.22))),
    Link("link3", 1.303, Box((0.11, -0.03, 0.02), (0.17, 0.055, 0.055))),
    Link("link4", 1.160, Box((0.03, 0.0, 0.0), (0.05, 0.06, 0.06), DARK)),
    Link("link5", 0.447, Box((0.06, -0.02, 0.0), (0.10, 0.05, 0.05))),
    Link("link6", 0.433, Box((0.0, 0.0, 0.0), (0.01, 0.07, 0.07), DARK)),
    Link("end_link", 0.019, None),
    Link("gripper_link", 0.509, Box((0.04, 0.0, 0.0), (0.07, 0.11, 0.04), DARK)),
    Link("finger_left", 0.013, Box((0.03, 0.005, 0.0), (0.06, 0.01, 0.02), WHITE)),
    Link("finger_right", 0.013, Box((0.03, -0.005, 0.0), (0.06, 0.01, 0.02), WHITE)),
    Link("tcp", 0.0, None),
)

JOINTS: tuple[Joint, ...] = (
    Joint("joint1", "revolute", "base_link", "link1", (0.0, 0.0, 0.126), (0, 0, 1),
          velocity=PH54_200_VELOCITY),
    Joint("joint2", "revolute", "link1", "link2", (0.0, 0.069, 0.033), (0, 1, 0),
          velocity=PH54_200_VELOCITY),
    Joint("joint3", "revolute", "link2", "link3", (0.030, -0.0115, 0.264), (0, 1, 0),
          velocity=PH54_100_VELOCITY),
    Joint("joint4", "revolute", "link3", "link4", (0.195, -0.0575, 0.030), (1, 0, 0),
          velocity=PH54_100_VELOCITY),
    Joint("joint5", "revolute", "link4", "link5", (0.063, 0.045, 0.0), (0, 1, 0)),
    Joint("joint6", "revolute", "link5", "link6", (0.123, -0.045, 0.0), (1, 0, 0)),
    Joint("end_joint", "fixed", "link6", "end_link", (0.0, 0.0, 0.0)),
    Joint("gripper_joint", "fixed", "end_link", "gripper_link", (0.007, 0.0, 0.0)),
    Joint("finger_left_joint", "prismatic", "gripper_link", "finger_left", (0.08, 0.006, 0.0),
          (0, 1, 0), 0.0, FINGER_TRAVEL, 0.5, 50.0),
    Joint("finger_right_joint", "prismatic", "gripper_link", "finger_right", (0.08, -0.006, 0.0),
          (0, -1, 0), 0.0, FINGER_TRAVEL, 0.5, 50.0),
    Joint("tcp_joint", "fixed", "gripper_link", "tcp", (TCP_OFFSET, 0.0, 0.0)),
)


def box_inertia(mass: float, size: tuple[float, float, float]) -> tuple[float, float, float]:
    """Principal moments (kg*m^2) of a solid box of ``mass`` (kg) and edge lengths ``size`` (m)."""
    a, b, c = size
    return (mass * (b * b + c * c) / 12.0, mass * (a * a + c * c) / 12.0, mass * (a * a + b * b) / 12.0)


def _vec(v) -> str:
    return " ".join(f"{x:.6g}" for x in v)


def _link_xml(link: Link) -> str:
    if link.box is None:
        # A massless frame: PhysX needs a tiny positive mass and inertia on every link.
        mass, inertia, xyz = max(link.mass, 1e-3), (1e-6, 1e-6, 1e-6), (0.0, 0.0, 0.0)
        shapes = ""
    else:
        mass, inertia, xyz = link.mass, box_inertia(link.mass, link.box.size), link.box.xyz
        geom = (f'<origin xyz="{_vec(xyz)}" rpy="0 0 0"/>'
                f'<geometry><box size="{_vec(link.box.size)}"/></geometry>')
        shapes = (f'\n    <visual>{geom}<material name="{link.name}_mat"><color rgba="{_vec(link.box.rgba)}"/>'
                  f'</material></visual>\n    <collision>{geom}</collision>')
    ixx, iyy, izz = inertia
    return (f'  <link name="{link.name}">\n'
            f'    <inertial><origin xyz="{_vec(xyz)}" rpy="0 0 0"/><mass value="{mass:.6g}"/>'
            f'<inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/></inertial>'
            f'{shapes}\n  </link>\n')


def _joint_xml(j: Joint) -> str:
    body = (f'    <parent link="{j.parent}"/><child link="{j.child}"/>\n'
            f'    <origin xyz="{_vec(j.xyz)}" rpy="0 0 0"/>\n')
    if j.type != "fixed":
        body += (f'    <axis xyz="{_vec(j.axis)}"/>\n'
                 f'    <limit lower="{j.lower:.6g}" upper="{j.upper:.6g}" '
                 f'effort="{j.effort:.6g}" velocity="{j.velocity:.6g}"/>\n')
    return f'  <joint name="{j.name}" type="{j.type}">\n{body}  </joint>\n'


def build_urdf() -> str:
    """The robot's URDF as text."""
    return ('<?xml version="1.0"?>\n'
            '<!-- Generated by iscm_torchrl.tasks.robots.open_manipulator_p.urdf; do not edit. -->\n'
            '<robot name="open_manipulator_p">\n'
            + "".join(_link_xml(link) for link in LINKS)
            + "".join(_joint_xml(j) for j in JOINTS)
            + "</robot>\n")


if __name__ == "__main__":
    URDF_PATH.write_text(build_urdf())
    print(f"wrote {URDF_PATH}")
