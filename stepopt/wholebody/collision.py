"""Exact collision distances of the robot's URDF collision shapes (coal, through Pinocchio).

Independent of the whole-body NLP, which keeps simple spheres apart: here the real link
shapes of the URDF (boxes, cylinders, spheres) are placed by Pinocchio's forward
kinematics of the full configuration ``q`` and their distances computed by coal
(GJK/EPA; negative: minus the penetration depth) [m].

Self-collision pairs are all pairs of shapes on different links except

- *adjacent* links: link ``b``'s nearest ancestor that carries a shape is link ``a`` (a
  joint, possibly through bodies without shapes such as a 3-axis shoulder, connects them;
  their shapes touch by construction);
- pairs already in contact in the reference (half-sitting) posture: the model's own
  overlaps, listed in :attr:`BodyCollisionModel.reference_contacts`.

Box obstacles (tables, shelves) are coal boxes; every robot shape is checked against them.
"""

from __future__ import annotations

import warnings
from collections.abc import Collection, Sequence
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from stepopt.geometry.obstacles import Box
from stepopt.robot import Robot


@dataclass(frozen=True)
class PairDistance:
    """Distance [m] between two named shapes (negative: penetration depth)."""

    a: str
    b: str
    distance: float


@dataclass(frozen=True)
class CollisionReport:
    """Exact distances of one configuration.

    Attributes:
        self_pairs: Every checked self-collision pair, in model order.
        box_pairs: Every (robot shape, ``box k``) pair.
    """

    self_pairs: tuple[PairDistance, ...]
    box_pairs: tuple[PairDistance, ...]

    @property
    def min_self(self) -> float:
        return min((p.distance for p in self.self_pairs), default=float("inf"))

    @property
    def min_box(self) -> float:
        return min((p.distance for p in self.box_pairs), default=float("inf"))

    def self_contacts(self, clearance: float = 0.0) -> list[PairDistance]:
        """Self pairs closer than ``clearance`` [m]."""
        return [p for p in self.self_pairs if p.distance < clearance]

    def box_contacts(self, clearance: float = 0.0) -> list[PairDistance]:
        """Robot shape / box pairs closer than ``clearance`` [m]."""
        return [p for p in self.box_pairs if p.distance < clearance]


def _no_cached_guess(request: coal.DistanceRequest) -> None:
    """GJK from its default initial guess, not the previous call's (``enable_cached_gjk_guess``: deprecated
    in coal, still what Pinocchio's geometry data set)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        request.enable_cached_gjk_guess = False
    request.gjk_initial_guess = coal.GJKInitialGuess.DefaultGuess


def _transform(M: pin.SE3) -> coal.Transform3s:
    return coal.Transform3s(np.asarray(M.rotation), np.asarray(M.translation))


class BodyCollisionModel:
    """The URDF's collision shapes with the self-collision pairs to check.

    Args:
        robot: The loaded robot (its URDF is read again for the collision geometry).
    """

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        self.geom = pin.buildGeomFromUrdf(robot.model, str(robot.config.urdf_path), pin.COLLISION)
        if self.geom.ngeoms == 0:
            raise ValueError(f"{robot.config.urdf_path} has no <collision> geometry to check")
        model = robot.model
        self.shape_names: tuple[str, ...] = tuple(o.name for o in self.geom.geometryObjects)
        self.shape_links: tuple[str, ...] = tuple(model.frames[o.parentFrame].name for o in self.geom.geometryObjects)
        candidates = [
            (i, j) for i in range(self.geom.ngeoms) for j in range(i + 1, self.geom.ngeoms) if not self._adjacent(i, j)
        ]
        self.geom.removeAllCollisionPairs()
        for i, j in candidates:
            self.geom.addCollisionPair(pin.CollisionPair(i, j))
        ref = self._self_distances(robot.q0)
        self.reference_contacts: tuple[PairDistance, ...] = tuple(p for p in ref if p.distance <= 0.0)
        keep = [pair for pair, p in zip(candidates, ref) if p.distance > 0.0]
        self.geom.removeAllCollisionPairs()
        for i, j in keep:
            self.geom.addCollisionPair(pin.CollisionPair(i, j))
        self.pairs: tuple[tuple[str, str], ...] = tuple((self.shape_names[i], self.shape_names[j]) for i, j in keep)
        self._gdata = self._deterministic(self.geom.createData())
        self._data = model.createData()
        self._request = coal.DistanceRequest()
        _no_cached_guess(self._request)

    @staticmethod
    def _deterministic(gdata: pin.GeometryData) -> pin.GeometryData:
        """``gdata`` with GJK started from its default guess for every pair: the distances of a configuration
        then do not depend on the configurations checked before it (a cached guess changes them by ~1e-6 m)."""
        for req in gdata.distanceRequests:
            _no_cached_guess(req)
        return gdata

    def _adjacent(self, i: int, j: int) -> bool:
        """Same body, or one body is the nearest shape-carrying ancestor of the other."""
        model = self.robot.model
        ji, jj = self.geom.geometryObjects[i].parentJoint, self.geom.geometryObjects[j].parentJoint
        if ji == jj:
            return True
        with_shape = {o.parentJoint for o in self.geom.geometryObjects}

        def shape_parent(joint: int) -> int:
            p = model.parents[joint]
            while p > 0 and p not in with_shape:
                p = model.parents[p]
            return p

        return shape_parent(ji) == jj or shape_parent(jj) == ji

    def _self_distances(self, q: np.ndarray) -> list[PairDistance]:
        model = self.robot.model
        data, gdata = model.createData(), self._deterministic(self.geom.createData())
        return self._distances(model, data, gdata, q)

    def _distances(
        self, model: pin.Model, data: pin.Data, gdata: pin.GeometryData, q: np.ndarray
    ) -> list[PairDistance]:
        pin.computeDistances(model, data, self.geom, gdata, q)
        out = []
        for cp, res in zip(self.geom.collisionPairs, gdata.distanceResults):
            out.append(PairDistance(self.shape_names[cp.first], self.shape_names[cp.second], float(res.min_distance)))
        return out

    def pairs_between(self, links_a: set[str], links_b: set[str]) -> list[tuple[str, str]]:
        """Checked pairs with one shape on a link of ``links_a`` and the other on ``links_b``."""
        link = dict(zip(self.shape_names, self.shape_links))
        return [
            (a, b)
            for a, b in self.pairs
            if (link[a] in links_a and link[b] in links_b) or (link[a] in links_b and link[b] in links_a)
        ]

    def report(self, q: np.ndarray, boxes: list[Box]) -> CollisionReport:
        """Exact distances [m] of configuration ``q`` (Pinocchio ``nq``, free-flyer first)."""
        q = np.asarray(q, float)
        if q.shape != (self.robot.model.nq,):
            raise ValueError(f"configuration of size {q.size}, the model needs nq = {self.robot.model.nq}")
        self_pairs = self._distances(self.robot.model, self._data, self._gdata, q)
        # computeDistances placed the shapes (oMg) for q.
        box_pairs = []
        for k, b in enumerate(boxes):
            shape = coal.Box(float(b.sx), float(b.sy), float(b.sz))
            Mb = pin.SE3(pin.utils.rpyToMatrix(0.0, 0.0, float(b.yaw)), np.array([b.x, b.y, b.z], float))
            Tb = _transform(Mb)
            for g, obj in enumerate(self.geom.geometryObjects):
                res = coal.DistanceResult()
                d = coal.distance(obj.geometry, _transform(self._gdata.oMg[g]), shape, Tb, self._request, res)
                box_pairs.append(PairDistance(self.shape_names[g], f"box {k}", float(d)))
        return CollisionReport(tuple(self_pairs), tuple(box_pairs))

    # ------------------------------------------------------------------ the planner's check, pruned
    def _bounds(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Every shape's bounding sphere in its own frame: centre (g×3) and radius (g) [m] (made once)."""
        got = getattr(self, "_spheres", None)
        if got is None:
            centres, radii = [], []
            for obj in self.geom.geometryObjects:
                geo = obj.geometry
                geo.computeLocalAABB()
                centres.append(np.asarray(geo.aabb_center, dtype=float))
                radii.append(float(geo.aabb_radius))
            got = self._spheres = (np.array(centres), np.array(radii))
            pairs = np.array([(cp.first, cp.second) for cp in self.geom.collisionPairs], dtype=np.int64)
            self._pair_index = pairs.reshape(-1, 2)
        return got

    def _selected_mask(self, selected: frozenset[tuple[str, str]]) -> NDArray[np.bool_]:
        """Which checked pairs are in ``selected`` (either order), kept per set."""
        masks = self.__dict__.setdefault("_masks", {})
        got = masks.get(selected)
        if got is None:
            names = self.shape_names
            got = masks[selected] = np.array(
                [(names[a], names[b]) in selected or (names[b], names[a]) in selected for a, b in self._pair_index],
                dtype=bool,
            )
        return got

    def summary(
        self,
        q: np.ndarray,
        boxes: Sequence[Box],
        self_clearance: float = 0.0,
        box_clearance: float = 0.0,
        selected: Collection[tuple[str, str]] = (),
    ) -> CollisionSummary:
        """The exact distances the plan verification needs [m], computing few pairs (the same numbers as
        :meth:`report`).

        Every shape's bounding sphere gives a lower bound of each pair's distance,
        ``‖c_a - c_b‖ - r_a - r_b``; pairs are computed exactly (coal, as :meth:`report`) in increasing order
        of that bound until it exceeds both the smallest distance found and the clearance: the smallest
        distance (of all self pairs, of the ``selected`` ones, of the shapes to the boxes) is exact, and so
        is every pair closer than its clearance.
        """
        q = np.asarray(q, float)
        if q.shape != (self.robot.model.nq,):
            raise ValueError(f"configuration of size {q.size}, the model needs nq = {self.robot.model.nq}")
        model, data, gdata = self.robot.model, self._data, self._gdata
        local_c, radius = self._bounds()
        pin.framesForwardKinematics(model, data, q)
        pin.updateGeometryPlacements(model, data, self.geom, gdata)
        R = np.array([np.asarray(M.rotation) for M in gdata.oMg])
        C = np.einsum("gij,gj->gi", R, local_c) + np.array([np.asarray(M.translation) for M in gdata.oMg])
        ix = self._pair_index
        lb = np.linalg.norm(C[ix[:, 0]] - C[ix[:, 1]], axis=1) - radius[ix[:, 0]] - radius[ix[:, 1]]
        names = self.shape_names
        sel = self._selected_mask(frozenset(selected))
        exact: dict[int, float] = {}

        def pair(k: int) -> float:
            if k not in exact:
                a, b = int(ix[k, 0]), int(ix[k, 1])
                res = coal.DistanceResult()
                exact[k] = float(
                    coal.distance(
                        self.geom.geometryObjects[a].geometry,
                        _transform(gdata.oMg[a]),
                        self.geom.geometryObjects[b].geometry,
                        _transform(gdata.oMg[b]),
                        gdata.distanceRequests[k],
                        res,
                    )
                )
            return exact[k]

        def smallest(candidates: NDArray[np.int64], clearance: float) -> tuple[float, int]:
            best, best_k = float("inf"), -1
            for k in candidates[np.argsort(lb[candidates], kind="stable")]:
                if lb[k] > best and lb[k] >= clearance:
                    break
                d = pair(int(k))
                if d < best:
                    best, best_k = d, int(k)
            return best, best_k

        min_self, k_self = smallest(np.arange(len(ix)), self_clearance)
        min_sel, _ = smallest(np.nonzero(sel)[0], -np.inf)
        contacts = [
            PairDistance(names[ix[k, 0]], names[ix[k, 1]], d) for k, d in sorted(exact.items()) if d < self_clearance
        ]
        box_min, box_contacts = float("inf"), []
        for j, b in enumerate(boxes):
            shape = coal.Box(float(b.sx), float(b.sy), float(b.sz))
            Mb = pin.SE3(pin.utils.rpyToMatrix(0.0, 0.0, float(b.yaw)), np.array([b.x, b.y, b.z], float))
            Tb = _transform(Mb)
            c, s = np.cos(b.yaw), np.sin(b.yaw)
            local = C - np.array([b.x, b.y, b.z])
            local = np.column_stack(
                [c * local[:, 0] + s * local[:, 1], -s * local[:, 0] + c * local[:, 1], local[:, 2]]
            )
            out = np.abs(local) - 0.5 * np.array([b.sx, b.sy, b.sz])
            glb = np.linalg.norm(np.maximum(out, 0.0), axis=1) - radius  # lower bound of each shape's distance
            for g in (int(i) for i in np.argsort(glb, kind="stable")):
                if glb[g] > box_min and glb[g] >= box_clearance:
                    break
                res = coal.DistanceResult()
                d = float(
                    coal.distance(
                        self.geom.geometryObjects[g].geometry, _transform(gdata.oMg[g]), shape, Tb, self._request, res
                    )
                )
                box_min = min(box_min, d)
                if d < box_clearance:
                    box_contacts.append(PairDistance(names[g], f"box {j}", d))
        closest = None if k_self < 0 else (names[ix[k_self, 0]], names[ix[k_self, 1]])
        return CollisionSummary(min_self, closest, min_sel, tuple(contacts), box_min, tuple(box_contacts), len(exact))


@dataclass(frozen=True)
class CollisionSummary:
    """What the plan verification needs of the exact distances of one configuration [m]
    (:meth:`BodyCollisionModel.summary`).

    Attributes:
        min_self: Smallest distance between two checked link shapes.
        closest_self: That pair's shape names.
        min_selected: Smallest distance of the selected pairs (the NLP's sphere pairs' link shapes).
        self_contacts: Self pairs closer than the clearance.
        min_box: Smallest distance of a link shape to a box.
        box_contacts: Shape–box pairs closer than the clearance.
        computed: Self pairs computed exactly (the others are farther than the bound says).
    """

    min_self: float
    closest_self: tuple[str, str] | None
    min_selected: float
    self_contacts: tuple[PairDistance, ...]
    min_box: float
    box_contacts: tuple[PairDistance, ...]
    computed: int
