"""The URDF elements every robot's generator writes, in one way: numbers and vectors, inertials, visuals,
collisions, joints, and the project's colours (:mod:`ewip_bullet.robots.ewip.urdf`,
:mod:`ewip_bullet.robots.ewip2.urdf`)."""

from __future__ import annotations

import xml.etree.ElementTree as ET

#: The materials' RGBA colours.
COLORS = {
    "tyre": (0.15, 0.15, 0.17, 1.0),
    "hub": (0.95, 0.75, 0.10, 1.0),
    "rod": (0.70, 0.72, 0.75, 1.0),
    "bob": (0.85, 0.20, 0.15, 1.0),
}


def number(value: float) -> str:
    """A number as URDF writes it: 10 significant digits."""
    return format(float(value), ".10g")


def vector(*values: float) -> str:
    """Numbers as a URDF vector (``xyz``, ``rpy``)."""
    return " ".join(number(v) for v in values)


def add_inertial(link: ET.Element, mass: float, ixx: float, iyy: float, izz: float, z: float = 0.0) -> None:
    """A link's mass [kg] and principal inertia [kg m²], its centre of mass ``z`` [m] along the link's z."""
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", xyz=vector(0, 0, z), rpy=vector(0, 0, 0))
    ET.SubElement(inertial, "mass", value=number(mass))
    ET.SubElement(inertial, "inertia", ixx=number(ixx), ixy="0", ixz="0", iyy=number(iyy), iyz="0", izz=number(izz))


def _geometry(parent: ET.Element, shape: str, **attrs) -> None:
    geometry = ET.SubElement(parent, "geometry")
    ET.SubElement(geometry, shape, **{k: vector(*v) if isinstance(v, tuple) else number(v) for k, v in attrs.items()})


def add_visual(link: ET.Element, name: str, material: str, shape: str, xyz=(0, 0, 0), rpy=(0, 0, 0), **attrs) -> None:
    visual = ET.SubElement(link, "visual", name=name)
    ET.SubElement(visual, "origin", xyz=vector(*xyz), rpy=vector(*rpy))
    _geometry(visual, shape, **attrs)
    ET.SubElement(visual, "material", name=material)


def add_collision(link: ET.Element, name: str, shape: str, xyz=(0, 0, 0), **attrs: float) -> None:
    collision = ET.SubElement(link, "collision", name=name)
    ET.SubElement(collision, "origin", xyz=vector(*xyz), rpy=vector(0, 0, 0))
    _geometry(collision, shape, **attrs)


def add_joint(robot: ET.Element, name: str, kind: str, parent: str, child: str, axis, limits=None) -> None:
    joint = ET.SubElement(robot, "joint", name=name, type=kind)
    ET.SubElement(joint, "origin", xyz=vector(0, 0, 0), rpy=vector(0, 0, 0))
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)
    ET.SubElement(joint, "axis", xyz=vector(*axis))
    if limits is not None:
        lower, upper, effort, velocity = limits
        ET.SubElement(joint, "limit", lower=number(lower), upper=number(upper), effort=number(effort), velocity=number(velocity))
    ET.SubElement(joint, "dynamics", damping="0", friction="0")
