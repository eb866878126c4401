"""The robot in the 3D panel: ``/tf`` of every link from Pinocchio, and the links drawn as primitives.

Viewers can draw a URDF only from a URL, a file path or a ROS parameter/``std_msgs/String``
topic, none of which an MCAP of JSON channels carries portably, and the URDF of
stepopt's robot is made of boxes, cylinders and spheres: :func:`robot_links_scene`
draws those visuals as SceneUpdate primitives, one frame-locked entity per link,
sent once; :func:`frame_transforms` moves the link frames.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from stepopt.record import foxglove as fx

WORLD = "world"
"""Frame id of the world (the scene's frame)."""


def link_frames(model: pin.Model) -> list[int]:
    """Pinocchio frame ids of the URDF links (BODY frames), in model order."""
    return [i for i, f in enumerate(model.frames) if f.type == pin.FrameType.BODY]


def frame_names(model: pin.Model, frames: Sequence[int]) -> list[str]:
    """Names of the frame ids ``frames`` (to pass to :func:`frame_transforms` at every call)."""
    return [model.frames[f].name for f in frames]


def frame_transforms(
    t_ns: int, model: pin.Model, data: pin.Data, frames: Sequence[int], names: Sequence[str] | None = None
) -> dict[str, Any]:
    """``world -> link`` for each frame id in ``frames`` as a ``foxglove.FrameTransforms`` (topic ``/tf``).

    Reads ``data.oMf``: call ``pin.framesForwardKinematics(model, data, q)`` first.
    A flat tree (every link a child of ``world``) is exact and costs one lookup per link.
    ``names`` (:func:`frame_names`) saves looking them up: indexing ``model.frames`` or
    ``data.oMf`` copies an element each time (~3 µs); this takes ~1 µs per link.
    """
    stamp = fx.stamp(t_ns)
    placements = data.oMf.tolist()
    names = frame_names(model, frames) if names is None else names
    out = []
    for f, name in zip(frames, names, strict=True):
        x, y, z, qx, qy, qz, qw = pin.SE3ToXYZQUAT(placements[f]).tolist()
        out.append(
            {
                "timestamp": stamp,
                "parent_frame_id": WORLD,
                "child_frame_id": name,
                "translation": {"x": x, "y": y, "z": z},
                "rotation": {"x": qx, "y": qy, "z": qz, "w": qw},
            }
        )
    return {"transforms": out}


def _primitive(geometry: Any, p: dict[str, Any], c: fx.Color) -> tuple[str, dict[str, Any]] | None:
    kind = type(geometry).__name__
    if kind == "Box":
        sx, sy, sz = (float(v) for v in 2.0 * np.asarray(geometry.halfSide))
        return "cubes", fx.cube(p, (sx, sy, sz), c)
    if kind == "Cylinder":
        return "cylinders", fx.cylinder(p, 2.0 * float(geometry.radius), 2.0 * float(geometry.halfLength), c)
    if kind == "Sphere":
        return "spheres", fx.sphere(p, 2.0 * float(geometry.radius), c)
    return None


def robot_links_scene(t_ns: int, model: pin.Model, visual: pin.GeometryModel) -> dict[str, Any]:
    """The visual geometry of every link as primitives in the link's frame (topic ``/stepopt/viz/robot``).

    ``visual``: ``pin.buildGeomFromUrdf(model, urdf, pin.GeometryType.VISUAL)``. A geometry
    object's placement is relative to its parent *joint*; in its parent frame ``F`` (placement
    ``M_F`` in that joint) it is ``M_F⁻¹ M_g``. Boxes, cylinders (along z, as in URDF) and
    spheres are drawn; other shapes (meshes) are listed in the entity metadata ``skipped``.
    """
    per_link: dict[str, dict[str, list]] = {}
    skipped: list[str] = []
    for g in visual.geometryObjects:
        frame = model.frames[g.parentFrame]
        M = frame.placement.inverse() * g.placement
        p = fx.pose_xyzquat(pin.SE3ToXYZQUAT(M))
        rgba = tuple(float(v) for v in g.meshColor)
        prim = _primitive(g.geometry, p, (rgba[0], rgba[1], rgba[2], rgba[3]))
        if prim is None:
            skipped.append(g.name)
            continue
        per_link.setdefault(frame.name, {}).setdefault(prim[0], []).append(prim[1])
    entities = [
        fx.entity(
            t_ns,
            f"link/{name}",
            name,
            frame_locked=True,
            metadata={"skipped": ",".join(skipped)} if skipped else None,
            **prims,
        )
        for name, prims in per_link.items()
    ]
    return fx.scene_update(entities)
