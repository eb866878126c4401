"""What the simulated robot's sensors tell: pose, joints, contact forces, ZMP, falls, as an
:class:`~stepopt.loop.observation.Observation`.

Everything here is read from PyBullet, never from the plan:

- base pose: the URDF base frame (PyBullet reports the base's inertial frame;
  :meth:`World.base_frame` converts);
- joints: positions [rad] and velocities [rad/s] in ``robot.joint_names`` order;
- soles: poses of the sole frames and the contact wrench each sole box gets;
- measured ZMP (centre of pressure) of all contacts of the robot, for flat
  ground ``p = Σ_i f_z,i p_i / Σ_i f_z,i`` over the contact points ``p_i``
  with normal-force components ``f_z,i`` [N] (the friction forces of contacts
  on the plane z = 0 have no moment about the plane's points);
- support polygon: convex hull of the sole rectangles (measured sole poses)
  of the soles that carry at least ``contact_force`` [N];
- fall: the base frame below ``fall_height`` [m], or any robot link other than
  the soles touching the floor (including pit walls and bottoms);
- the gripper frames' positions and the ball (ground truth: a motion-capture system's view;
  the cameras' view is :mod:`stepopt.perception`).

The ZMP is averaged over the physics steps of a control cycle
(:meth:`Sensors.accumulate` after each physics step, :meth:`Sensors.measure`
once per cycle), which is what a force sensor sampled at 1 kHz and filtered
to the control rate gives.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pybullet as pb
import shapely
import shapely.geometry
from numpy.typing import NDArray

from stepopt.footsteps.step import Side
from stepopt.loop.observation import ObjectObservation, Observation, SoleState
from stepopt.sim.world import World

_NORMAL_FORCE = 9  # index of the normal force in a getContactPoints tuple
_LINK_A = 3
_BODY_B = 2
_POS_ON_B = 6
_NORMAL_ON_B = 7


@dataclass(frozen=True)
class SensorParams:
    """Thresholds of the measurements.

    Attributes:
        contact_force: A sole is in contact when its normal force is at least this [N].
        fall_height: The robot has fallen when its base frame is below this height [m]. Standing
            (half-sitting), the base is at 0.65 m; a whole-body grasp of a ball on the floor bends it
            down to 0.50 m (``sim_grasp_ground_moved``: 0.5004 m, the ZMP inside throughout, no other
            link on the ground); a fallen robot's base lies under 0.3 m, and a link on the floor is
            caught by the contact rule.
        zmp_margin: The ZMP counts as inside the support polygon when it lies at
            least this far inside its boundary [m]; a ZMP on an edge means the
            sole is tipping about that edge.
    """

    contact_force: float = 20.0
    fall_height: float = 0.35
    zmp_margin: float = 0.005


def support_polygon(corners: NDArray[np.float64]) -> NDArray[np.float64]:
    """Convex hull (k, 2) [m] of the sole corners in contact, counter-clockwise (shapely); (0, 2) for none."""
    if len(corners) == 0:
        return np.zeros((0, 2))
    hull = shapely.convex_hull(shapely.multipoints(corners))
    if hull.geom_type != "Polygon":
        return np.asarray(shapely.get_coordinates(hull), dtype=float).reshape(-1, 2)
    ring = shapely.geometry.polygon.orient(hull, 1.0).exterior
    return np.asarray(ring.coords, dtype=float)[:-1]


def signed_distance_inside(polygon: NDArray[np.float64], p: NDArray[np.float64]) -> float:
    """Distance [m] from ``p`` to the boundary of ``polygon``: > 0 inside, < 0 outside (shapely);
    ``-inf`` for a degenerate polygon (fewer than 3 vertices)."""
    if len(polygon) < 3:
        return -math.inf
    poly = shapely.Polygon(polygon)
    pt = shapely.Point(float(p[0]), float(p[1]))
    d = float(shapely.distance(poly.exterior, pt))
    return d if poly.contains(pt) else -d


class Sensors:
    """Reads a :class:`World`'s robot; one instance per world (it holds the ZMP accumulator).

    Example::

        sensors = Sensors(world)
        for _ in range(5):
            world.step()
            sensors.accumulate()
        m = sensors.measure(t)
    """

    def __init__(self, world: World, params: SensorParams = SensorParams()) -> None:
        self.world = world
        self.params = params
        c, b = world.client, world.body
        n = pb.getNumJoints(b, physicsClientId=c)
        self._links = list(range(n))
        self._masses = np.array([pb.getDynamicsInfo(b, j, physicsClientId=c)[0] for j in [-1, *self._links]])
        self._mass = float(self._masses.sum())
        self._sole_links = world.sole_links
        self._obstacles = {o for o in world.obstacle_bodies if o is not None}
        cfg = world.robot.config
        hl, hw = 0.5 * cfg.sole_length, 0.5 * cfg.sole_width
        self._sole_corners = np.array([[hl, hw, 0.0], [-hl, hw, 0.0], [-hl, -hw, 0.0], [hl, -hw, 0.0]])
        self._grippers: dict[Side, str] = {"left": cfg.left_gripper, "right": cfg.right_gripper}
        self._reset_accumulator()

    @property
    def total_mass(self) -> float:
        """Mass of the robot [kg]."""
        return self._mass

    def _reset_accumulator(self) -> None:
        self._n = 0
        self._fz = 0.0  # Σ f_z [N]
        self._moment = np.zeros(2)  # Σ f_z p_xy [N m]
        self._sole_force = np.zeros((2, 3))
        self._bad_contact = ""
        self._obstacle_contact = False

    def accumulate(self) -> None:
        """Add the contacts of the current physics step to the cycle's averages."""
        w = self.world
        self._n += 1
        for cp in pb.getContactPoints(bodyA=w.body, physicsClientId=w.client):
            fn = cp[_NORMAL_FORCE]
            # Normal on B points from B to A (towards the robot).
            f = fn * np.asarray(cp[_NORMAL_ON_B])
            link, other = cp[_LINK_A], cp[_BODY_B]
            if link == self._sole_links[0]:
                self._sole_force[0] += f
            elif link == self._sole_links[1]:
                self._sole_force[1] += f
            elif other in w.floor_bodies and not self._bad_contact:
                self._bad_contact = self._link_name(link)
            if other in self._obstacles:
                self._obstacle_contact = True
            p = cp[_POS_ON_B]
            self._fz += f[2]
            self._moment += f[2] * np.array(p[:2])

    def _link_name(self, link: int) -> str:
        if link < 0:
            return self.world.robot.config.root_link
        return pb.getJointInfo(self.world.body, link, physicsClientId=self.world.client)[12].decode()

    def configuration(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Pinocchio ``q`` (37,) and ``v`` (36,) of the robot now."""
        w = self.world
        M = w.base_frame()
        lin, ang = pb.getBaseVelocity(w.body, physicsClientId=w.client)
        com_pos = pb.getBasePositionAndOrientation(w.body, physicsClientId=w.client)[0]
        # Velocity of the base frame origin: v_b = v_c + ω × (p_b - p_c).
        v_b = np.asarray(lin) + np.cross(ang, M.translation - np.asarray(com_pos))
        js = pb.getJointStates(w.body, w.joint_indices, physicsClientId=w.client)
        q = np.concatenate([pin.SE3ToXYZQUAT(M), [s[0] for s in js]])
        v = np.concatenate([M.rotation.T @ v_b, M.rotation.T @ np.asarray(ang), [s[1] for s in js]])
        return q, v

    def measure(self, t: float) -> Observation:
        """State now, with contact quantities averaged since the last call; resets the averages.

        If :meth:`accumulate` was not called since the last measurement, the
        contacts of the current physics step are used.
        """
        if self._n == 0:
            self.accumulate()
        w, P = self.world, self.params
        q, v = self.configuration()
        states = pb.getLinkStates(w.body, self._links, computeForwardKinematics=True, physicsClientId=w.client)
        base_com = np.asarray(pb.getBasePositionAndOrientation(w.body, physicsClientId=w.client)[0])
        coms = np.vstack([base_com, np.array([s[0] for s in states])])
        com = self._masses @ coms / self._mass
        soles = []
        for k in range(2):
            s = states[w.sole_frames[k]]
            pose = pin.XYZQUATToSE3(np.array([*s[4], *s[5]]))
            force = self._sole_force[k] / self._n
            fz = float(force[2])
            soles.append(SoleState(pose, force, fz, fz >= P.contact_force))
        zmp = self._moment / self._fz if self._fz > 1e-6 else None
        corners = [
            (sole.pose.rotation @ self._sole_corners.T).T[:, :2] + sole.pose.translation[:2]
            for sole in soles
            if sole.in_contact
        ]
        support = support_polygon(np.vstack(corners)) if corners else np.zeros((0, 2))
        inside = zmp is not None and signed_distance_inside(support, zmp) >= P.zmp_margin
        reason = None
        if q[2] < P.fall_height:
            reason = f"base frame at z = {q[2]:.3f} m, below {P.fall_height} m"
        elif self._bad_contact:
            reason = f"link {self._bad_contact} touches the floor"
        grippers = {
            side: np.asarray(states[w.link_index[frame]][4], dtype=float) for side, frame in self._grippers.items()
        }
        ball = None
        if w.ball_body is not None:
            ball = ObjectObservation(np.asarray(w.ball_position(), dtype=float), w.ball_speed())
        m = Observation(
            t=t,
            q=q,
            v=v,
            com=com,
            left=soles[0],
            right=soles[1],
            zmp=zmp,
            support=support,
            zmp_in_support=bool(inside),
            fall_reason=reason,
            obstacle_contact=self._obstacle_contact,
            grippers=grippers,
            ball=ball,
        )
        self._reset_accumulator()
        return m
