"""CoM, ZMP and the support polygon drawn in 3D: planned as lines, measured as points."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from stepopt.record import foxglove as fx

COM_COLOR: fx.Color = (0.17, 0.63, 0.17, 1.0)
ZMP_COLOR: fx.Color = (0.58, 0.4, 0.74, 1.0)
SUPPORT_COLOR: fx.Color = (0.1, 0.1, 0.1, 1.0)
GROUND_Z = 0.003
"""Height at which ground curves (ZMP, support polygon) are drawn, above the soles' top [m]."""


def _points(a: ArrayLike, dim: int, name: str) -> np.ndarray:
    p = np.asarray(a, dtype=float)
    if p.ndim != 2 or p.shape[1] < dim or not np.all(np.isfinite(p)):
        raise ValueError(f"{name}: expected a finite (N, {dim}) array, got shape {p.shape}")
    return p


def planned_balance_entity(t_ns: int, com: ArrayLike, zmp: ArrayLike) -> dict[str, Any]:
    """Entity ``planned``: the planned CoM (N, 3) at its height and ZMP (M, 2) on the ground, as line strips [m]."""
    c = _points(com, 3, "com")
    z = _points(zmp, 2, "zmp")
    ground = np.column_stack([z[:, :2], np.full(len(z), GROUND_Z)])
    return fx.entity(t_ns, "planned", lines=[fx.line(c[:, :3], COM_COLOR, 0.008), fx.line(ground, ZMP_COLOR, 0.008)])


def measured_balance_entity(t_ns: int, com: ArrayLike, zmp: ArrayLike | None, support: ArrayLike) -> dict[str, Any]:
    """Entity ``measured``: CoM (3,) as a sphere and its ground projection, ZMP (2,) as a sphere on the
    ground (absent when ``None``: nothing touches the robot), support polygon (k, 2) as a loop [m]."""
    c = np.asarray(com, dtype=float).reshape(3)
    spheres = [fx.sphere(fx.pose(*c), 0.05, COM_COLOR), fx.sphere(fx.pose(c[0], c[1], GROUND_Z), 0.02, COM_COLOR)]
    if zmp is not None:
        z = np.asarray(zmp, dtype=float).reshape(2)
        spheres.append(fx.sphere(fx.pose(z[0], z[1], GROUND_Z), 0.03, ZMP_COLOR))
    poly = np.asarray(support, dtype=float).reshape(-1, 2)
    lines = [fx.line(np.column_stack([poly, np.full(len(poly), GROUND_Z)]), SUPPORT_COLOR, 0.006, fx.LINE_LOOP)]
    return fx.entity(t_ns, "measured", spheres=spheres, lines=lines if len(poly) else [])


def com_zmp_scene(*entities: dict[str, Any]) -> dict[str, Any]:
    """A ``foxglove.SceneUpdate`` of the given balance entities (topic ``/stepopt/viz/com_zmp``)."""
    return fx.scene_update(list(entities))
