"""Level 2: body spheres off the box obstacles (tables, shelves).

Each box slot holds a box as parameters ``(x, y, z, h_x, h_y, h_z, ψ)`` (centre [m], half sizes
[m], yaw [rad]); a sphere of radius ``r_s`` centred at ``s`` (world: ``oM_A · s_A(q_j)``) is off the
box when the largest of its six face gaps, in the box's frame ``u = Rz(-ψ) (s - b)``,

    max(u_x - h_x, -u_x - h_x, u_y - h_y, -u_y - h_y, u_z - h_z, -u_z - h_z) - r_s ≥ margin_box,

which is a lower bound of the sphere's distance to the box. The row uses the smooth lower bound
of the max (:func:`~stepopt.geometry.smooth.smooth_max_lower`, sharpness ``k``), so it implies the
exact one. One row per slot and sphere; empty slots are parked rows (a box far away). The
exact check measures every sphere's Euclidean distance to every box of the scene, in slots or not.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from stepopt.geometry.obstacles import Box
from stepopt.geometry.smooth import smooth_max_lower
from stepopt.wholebody.config import BodyCapacity
from stepopt.wholebody.term import BodyFormulation, BodySymbols, BodyTerm, PostureCheck

SLOT = 7  # x, y, z, h_x, h_y, h_z, ψ
EMPTY = (1e3, 1e3, 0.0, 0.5, 0.5, 0.5, 0.0)
"""An empty slot's placeholder: a box far away (its rows are parked anyway)."""
TOL = 1e-6


def box_distance(point: NDArray[np.float64], box: Box) -> float:
    """Euclidean distance [m] of a point to a solid box (negative inside: minus the depth)."""
    c, s = np.cos(box.yaw), np.sin(box.yaw)
    d = point - np.array([box.x, box.y, box.z])
    local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]])
    h = 0.5 * np.array([box.sx, box.sy, box.sz])
    out = np.abs(local) - h
    if np.all(out <= 0):
        return float(out.max())
    return float(np.linalg.norm(np.maximum(out, 0.0)))


class BodyBoxSeparation(BodyTerm):
    """Body spheres off the boxes in the box slots (see the module docstring).

    Args:
        spheres: ``(name, radius [m])`` of the spheres kept off boxes.
        margin: Clearance [m].
        k: Sharpness of the smooth max [1/m].
    """

    name = "boxes"
    level = 2

    def __init__(self, spheres: Sequence[tuple[str, float]], margin: float, k: float) -> None:
        self.spheres = tuple((str(n), float(r)) for n, r in spheres)
        self.margin = margin
        self.k = k

    def key(self) -> tuple[Hashable, ...]:
        return (*super().key(), self.spheres, self.k)

    def parameters(self, cap: BodyCapacity) -> Mapping[str, int]:
        return {"boxes.slots": SLOT * cap.boxes}

    def n_rows(self, cap: BodyCapacity) -> int:
        return cap.boxes * len(self.spheres)

    def rows(self, b: BodySymbols) -> ca.SX | None:
        if not self.n_rows(b.cap):
            return None
        slots = b.param("boxes.slots")
        world = {name: b.world(b.frame.spheres[name]) for name, _r in self.spheres}
        out = []
        for j in range(b.cap.boxes):
            bx, by, bz, hx, hy, hz, yaw = (slots[SLOT * j + i] for i in range(SLOT))
            c, s = ca.cos(yaw), ca.sin(yaw)
            for name, radius in self.spheres:
                w = world[name]
                dx, dy = w[0] - bx, w[1] - by
                lx, ly, lz = c * dx + s * dy, -s * dx + c * dy, w[2] - bz
                gaps = [lx - hx, -lx - hx, ly - hy, -ly - hy, lz - hz, -lz - hz]
                out.append(smooth_max_lower(gaps, self.k) - radius)
        return ca.vertcat(*out)

    def values(self, f: BodyFormulation) -> Mapping[str, NDArray[np.float64]]:
        v = np.tile(np.array(EMPTY), f.cap.boxes)
        for j, o in enumerate(f.boxes):
            v[SLOT * j : SLOT * (j + 1)] = [o.x, o.y, o.z, 0.5 * o.sx, 0.5 * o.sy, 0.5 * o.sz, o.yaw]
        return {"boxes.slots": v}

    def row_bounds(self, f: BodyFormulation) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        lb = np.full((f.cap.boxes, len(self.spheres)), -np.inf)
        lb[: len(f.boxes)] = self.margin
        return lb.reshape(-1), np.full(lb.size, np.inf)

    def distances(self, check: PostureCheck) -> NDArray[np.float64]:
        """Exact distances (boxes × spheres) [m] of the spheres to every box of the scene."""
        if not check.boxes or not self.spheres:
            return np.zeros((len(check.boxes), len(self.spheres)))
        S = np.array([check.centres[n] for n, _r in self.spheres])  # spheres × 3
        r = np.array([r for _n, r in self.spheres])
        B = np.array([[o.x, o.y, o.z, 0.5 * o.sx, 0.5 * o.sy, 0.5 * o.sz, o.yaw] for o in check.boxes])
        c, s = np.cos(B[:, 6])[:, None], np.sin(B[:, 6])[:, None]
        d = S[None, :, :] - B[:, None, :3]
        local = np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1], d[..., 2]], axis=-1)
        out = np.abs(local) - B[:, None, 3:6]
        inside = np.all(out <= 0.0, axis=-1)
        dist = np.where(inside, out.max(axis=-1), np.linalg.norm(np.maximum(out, 0.0), axis=-1))
        return dist - r[None, :]

    def verify(self, check: PostureCheck) -> list[str]:
        d = self.distances(check)
        check.metrics["min_box_distance"] = float(d.min(initial=np.inf))
        return [
            f"body sphere {self.spheres[j][0]} is {d[k, j] * 1e3:.1f} mm from box {k} (< {self.margin * 1e3:.0f} mm)"
            for k, j in zip(*np.nonzero(d < self.margin - TOL), strict=True)
        ]
