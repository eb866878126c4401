#!/usr/bin/env python3
"""Generate the HRP-2-class humanoid URDF and its stepopt robot config.

Reads ``hrp2like.toml`` (all dimensions, masses and limits; see its header
for the conventions) and writes, next to it:

- ``hrp2like.urdf``: 30 revolute joints, box/cylinder/sphere geometry,
  inertias of the solid shapes, fixed frames ``l_sole``, ``r_sole``,
  ``l_gripper``, ``r_gripper``, ``head_cam_left``, ``head_cam_right``;
- ``hrp2like.robot.toml``: the config read by :func:`stepopt.robot.load_robot`
  (frame names, sole size, half-sitting posture in [rad]).

The output is deterministic: running the script again reproduces both files
byte for byte. ``--check`` exits 1 (and writes nothing) when the committed
files differ from what the parameters generate.

Usage::

    python models/robot/generate.py [--params hrp2like.toml] [--out-dir DIR] [--check]

Only the standard library is used, so the script runs without the venv.
"""

from __future__ import annotations

import argparse
import math
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
SIDES: tuple[tuple[str, float], ...] = (("l", 1.0), ("r", -1.0))
AXES: dict[str, tuple[float, float, float]] = {
    "x": (1.0, 0.0, 0.0),
    "y": (0.0, 1.0, 0.0),
    "z": (0.0, 0.0, 1.0),
}
# URDF rpy of an optical frame (z forward, x right, y down) in a body frame
# (x forward, y left, z up): R = Rz(-pi/2) Rx(-pi/2).
OPTICAL_RPY: tuple[float, float, float] = (-math.pi / 2, 0.0, -math.pi / 2)
ZERO3: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Shape:
    """A primitive solid: ``kind`` in {"box", "cylinder", "sphere"} [m]."""

    kind: str
    size: tuple[float, float, float] = ZERO3  # box edges [m]
    radius: float = 0.0  # cylinder / sphere [m]
    length: float = 0.0  # cylinder, along z [m]


@dataclass(frozen=True)
class Link:
    """A URDF link: mass [kg], centre of mass [m], inertia about the CoM [kg m^2]."""

    name: str
    mass: float
    com: tuple[float, float, float]
    inertia: tuple[float, float, float]  # ixx, iyy, izz (principal, link axes)
    shape: Shape | None = None
    center: tuple[float, float, float] = ZERO3
    friction: float | None = None


@dataclass(frozen=True)
class Joint:
    """A URDF joint; angles [rad], effort [N m], velocity [rad/s]."""

    name: str
    kind: str  # "revolute" | "fixed"
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float] = ZERO3
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    lower: float = 0.0
    upper: float = 0.0
    effort: float = 0.0
    velocity: float = 0.0


def fmt(x: float) -> str:
    """Format a float deterministically: shortest round-trip repr, no ``-0``.

    Full precision matters for angles such as the optical frames' pi/2.
    """
    if x == 0.0:
        return "0"
    s = repr(float(x))
    return s[:-2] if s.endswith(".0") else s


def fmt3(v: tuple[float, float, float]) -> str:
    return " ".join(fmt(x) for x in v)


def mirror(v: list[float] | tuple[float, ...], sy: float) -> tuple[float, float, float]:
    """Mirror a left-side vector through the sagittal plane when ``sy = -1``."""
    return (float(v[0]), sy * float(v[1]), float(v[2]))


def solid_inertia(mass: float, shape: Shape) -> tuple[float, float, float]:
    """Principal inertia [kg m^2] of a homogeneous solid about its centre.

    box (a, b, c): m/12 (b^2+c^2, a^2+c^2, a^2+b^2);
    cylinder (r, h along z): (m(3r^2+h^2)/12, same, m r^2/2);
    sphere (r): 2/5 m r^2 (1, 1, 1).
    """
    if shape.kind == "box":
        a, b, c = shape.size
        return (mass * (b * b + c * c) / 12, mass * (a * a + c * c) / 12, mass * (a * a + b * b) / 12)
    if shape.kind == "cylinder":
        r, h = shape.radius, shape.length
        i = mass * (3 * r * r + h * h) / 12
        return (i, i, mass * r * r / 2)
    if shape.kind == "sphere":
        i = 0.4 * mass * shape.radius**2
        return (i, i, i)
    raise ValueError(f"unknown shape type {shape.kind!r}: use box, cylinder or sphere")


def parse_shape(spec: dict) -> Shape:
    kind = spec["type"]
    if kind == "box":
        return Shape(kind, size=tuple(float(x) for x in spec["size"]))  # type: ignore[arg-type]
    if kind == "cylinder":
        return Shape(kind, radius=float(spec["radius"]), length=float(spec["length"]))
    if kind == "sphere":
        return Shape(kind, radius=float(spec["radius"]))
    raise ValueError(f"unknown shape type {kind!r}: use box, cylinder or sphere")


def make_link(name: str, spec: dict, sy: float, friction: float | None = None) -> Link:
    """Build a link from its TOML entry (``mass``, ``com``, ``shape`` or ``inertia_box``)."""
    mass = float(spec["mass"])
    if "shape" in spec:
        shape = parse_shape(spec["shape"])
        center = mirror(spec.get("center", spec.get("com", ZERO3)), sy)
        inertia = solid_inertia(mass, shape)
    else:
        shape = None
        center = ZERO3
        inertia = solid_inertia(mass, Shape("box", size=tuple(spec["inertia_box"])))  # type: ignore[arg-type]
    com = mirror(spec.get("com", center), sy)
    return Link(name, mass, com, inertia, shape, center, friction)


def make_joint(spec: dict, prefix: str, sy: float, sided_links: set[str]) -> Joint:
    """Build a revolute joint from its (left-side) TOML entry, mirrored when ``sy = -1``."""
    axis = spec["axis"]
    lo, hi = (math.radians(a) for a in spec["range"])
    if sy < 0 and axis in ("x", "z"):
        lo, hi = -hi, -lo
    parent = spec["parent"]
    parent = prefix + parent if parent in sided_links else parent
    return Joint(
        name=prefix + spec["joint"],
        kind="revolute",
        parent=parent,
        child=prefix + spec["child"],
        xyz=mirror(spec["origin"], sy),
        axis=AXES[axis],
        lower=lo,
        upper=hi,
        effort=float(spec["effort"]),
        velocity=float(spec["velocity"]),
    )


def frame_link(name: str) -> Link:
    """A massless link carrying a fixed frame (explicit zero inertial, no geometry)."""
    return Link(name, 0.0, ZERO3, ZERO3)


def foot_shape(sole: dict) -> dict:
    """Shape entry of the foot link: the sole box, bottom face on the sole plane (left side)."""
    length, width, thickness = (float(sole[k]) for k in ("length", "width", "thickness"))
    return {
        "shape": {"type": "box", "size": [length, width, thickness]},
        "center": [float(sole["ankle_x"]), float(sole["ankle_y"]), -float(sole["ankle_height"]) + thickness / 2],
    }


def build(params: dict) -> tuple[list[Link], list[Joint]]:
    """Expand the parameters into the links and joints of the whole robot."""
    links: list[Link] = []
    joints: list[Joint] = []
    base = params["base"]
    links.append(make_link(base["link"], base, 1.0))
    for spec in params["torso"]:
        joints.append(make_joint(spec, "", 1.0, set()))
        links.append(make_link(spec["child"], spec, 1.0))
    cam = params["cameras"]
    for name, sy in ((cam["left"], 1.0), (cam["right"], -1.0)):
        cx, cy, cz = cam["origin"]
        xyz = (float(cx), float(cy) + sy * float(cam["baseline"]) / 2, float(cz))
        joints.append(Joint(name + "_joint", "fixed", cam["parent"], name, xyz, rpy=OPTICAL_RPY))
        links.append(frame_link(name))
    sole = params["sole"]
    friction = float(params["friction"]["lateral"])
    for limb in ("leg", "arm"):
        sided = {spec["child"] for spec in params[limb]}
        for prefix, sy in ((p + "_", s) for p, s in SIDES):
            for spec in params[limb]:
                joints.append(make_joint(spec, prefix, sy, sided))
                if limb == "leg" and spec is params[limb][-1]:
                    links.append(make_link(prefix + spec["child"], spec | foot_shape(sole), sy, friction))
                else:
                    links.append(make_link(prefix + spec["child"], spec, sy))
            if limb == "leg":
                foot = prefix + params["leg"][-1]["child"]
                xyz = (float(sole["ankle_x"]), sy * float(sole["ankle_y"]), -float(sole["ankle_height"]))
                joints.append(Joint(prefix + "sole_joint", "fixed", foot, prefix + "sole", xyz))
                links.append(frame_link(prefix + "sole"))
            else:
                grip = params["gripper_frame"]
                joints.append(
                    Joint(prefix + "gripper_joint", "fixed", prefix + grip["parent"], prefix + "gripper", mirror(grip["origin"], sy))
                )
                links.append(frame_link(prefix + "gripper"))
    return links, joints


def geometry_xml(shape: Shape) -> str:
    if shape.kind == "box":
        return f'<box size="{fmt3(shape.size)}"/>'
    if shape.kind == "cylinder":
        return f'<cylinder radius="{fmt(shape.radius)}" length="{fmt(shape.length)}"/>'
    return f'<sphere radius="{fmt(shape.radius)}"/>'


def link_xml(link: Link) -> list[str]:
    ixx, iyy, izz = link.inertia
    out = [
        f'  <link name="{link.name}">',
        "    <inertial>",
        f'      <origin xyz="{fmt3(link.com)}" rpy="0 0 0"/>',
        f'      <mass value="{fmt(link.mass)}"/>',
        f'      <inertia ixx="{fmt(ixx)}" ixy="0" ixz="0" iyy="{fmt(iyy)}" iyz="0" izz="{fmt(izz)}"/>',
        "    </inertial>",
    ]
    if link.shape is not None:
        geom = geometry_xml(link.shape)
        origin = f'<origin xyz="{fmt3(link.center)}" rpy="0 0 0"/>'
        out += [
            "    <visual>",
            f"      {origin}",
            f"      <geometry>{geom}</geometry>",
            '      <material name="grey"/>',
            "    </visual>",
            "    <collision>",
            f"      {origin}",
            f"      <geometry>{geom}</geometry>",
            "    </collision>",
        ]
    if link.friction is not None:
        out += [f'    <contact><lateral_friction value="{fmt(link.friction)}"/></contact>']
    out.append("  </link>")
    return out


def joint_xml(joint: Joint) -> list[str]:
    out = [
        f'  <joint name="{joint.name}" type="{joint.kind}">',
        f'    <parent link="{joint.parent}"/>',
        f'    <child link="{joint.child}"/>',
        f'    <origin xyz="{fmt3(joint.xyz)}" rpy="{fmt3(joint.rpy)}"/>',
    ]
    if joint.kind == "revolute":
        out += [
            f'    <axis xyz="{fmt3(joint.axis)}"/>',
            f'    <limit lower="{fmt(joint.lower)}" upper="{fmt(joint.upper)}" '
            f'effort="{fmt(joint.effort)}" velocity="{fmt(joint.velocity)}"/>',
        ]
    out.append("  </joint>")
    return out


def urdf_text(params: dict) -> str:
    """The URDF, links and joints in depth-first order, siblings sorted by joint name.

    Sorting siblings by joint name makes the file order equal to the order in
    which both Pinocchio (urdfdom keeps joints in a name-ordered map) and
    PyBullet number the joints.
    """
    links, joints = build(params)
    by_name = {link.name: link for link in links}
    children: dict[str, list[Joint]] = {}
    for joint in joints:
        children.setdefault(joint.parent, []).append(joint)
    name = params["robot"]["name"]
    lines = [
        '<?xml version="1.0"?>',
        f"<!-- Generated by models/robot/generate.py from {name}.toml; do not edit. -->",
        f'<robot name="{name}">',
        '  <material name="grey"><color rgba="0.7 0.7 0.75 1"/></material>',
    ]

    def visit(link_name: str) -> None:
        lines.extend(link_xml(by_name[link_name]))
        for joint in sorted(children.get(link_name, []), key=lambda j: j.name):
            lines.extend(joint_xml(joint))
            visit(joint.child)

    visit(params["robot"]["root_link"])
    lines.append("</robot>")
    if sum(1 for j in joints if j.kind == "revolute") != 30:
        raise ValueError("an HRP-2-class robot has 30 revolute joints; check the [[leg]], [[arm]], [[torso]] tables")
    return "\n".join(lines) + "\n"


def half_sitting(params: dict) -> list[tuple[str, float]]:
    """Half-sitting posture: (joint name, angle [rad]) for every revolute joint, URDF order."""
    ref = params["half_sitting_deg"]
    out: dict[str, float] = {}
    for spec in params["torso"]:
        out[spec["joint"]] = math.radians(ref.get(spec["joint"], 0.0))
    for limb in ("leg", "arm"):
        for prefix, sy in SIDES:
            for spec in params[limb]:
                angle = math.radians(ref.get(spec["joint"], 0.0))
                if sy < 0 and spec["axis"] in ("x", "z"):
                    angle = -angle + 0.0  # no "-0.0"
                out[prefix + "_" + spec["joint"]] = angle
    return sorted(out.items())


def robot_config_text(params: dict) -> str:
    """The stepopt robot config (TOML) naming frames, sole size and reference posture."""
    name = params["robot"]["name"]
    cam = params["cameras"]
    sole = params["sole"]
    lines = [
        f"# Generated by models/robot/generate.py from {name}.toml; do not edit.",
        "# Robot config read by stepopt.robot.load_robot: any humanoid URDF with",
        "# such a file can be used. Paths are relative to this file.",
        f'urdf = "{name}.urdf"',
        f'root_link = "{params["robot"]["root_link"]}"',
        "",
        "[frames]",
        'left_sole = "l_sole"           # sole centre, on the sole plane, z up, x forward',
        'right_sole = "r_sole"',
        'left_gripper = "l_gripper"     # grasp point',
        'right_gripper = "r_gripper"',
        f'left_camera = "{cam["left"]}"  # optical frame: z forward, x right, y down',
        f'right_camera = "{cam["right"]}"',
        "",
        "[sole]",
        f"length = {float(sole['length'])!r}                 # [m] along the sole x axis",
        f"width = {float(sole['width'])!r}                  # [m] along the sole y axis",
        "",
        "# Half-sitting reference posture [rad]; joints not listed are 0.",
        "[reference_posture]",
    ]
    lines += [f"{joint} = {angle!r}" for joint, angle in half_sitting(params)]
    return "\n".join(lines) + "\n"


def outputs(params_path: Path) -> dict[str, str]:
    """File name -> content of every generated file."""
    params = tomllib.loads(params_path.read_text())
    name = params["robot"]["name"]
    return {f"{name}.urdf": urdf_text(params), f"{name}.robot.toml": robot_config_text(params)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--params", type=Path, default=HERE / "hrp2like.toml")
    parser.add_argument("--out-dir", type=Path, default=None, help="default: next to the parameter file")
    parser.add_argument("--check", action="store_true", help="exit 1 if the files on disk are out of date")
    args = parser.parse_args(argv)
    out_dir = args.out_dir if args.out_dir is not None else args.params.resolve().parent
    stale = []
    for file_name, text in outputs(args.params).items():
        path = out_dir / file_name
        if args.check:
            if not path.exists() or path.read_text() != text:
                stale.append(str(path))
        else:
            path.write_text(text)
    if stale:
        print("out of date (run models/robot/generate.py): " + ", ".join(stale), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
