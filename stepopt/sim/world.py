"""The PyBullet world of a scene: floor with pits, bars, boxes and the robot.

The floor's top is the plane z = 0. Holes of the scene are *pits*: the floor
is tiled with static boxes of depth ``pit_depth`` [m] everywhere except on the
grid cells (``floor_cell`` [m] squares) that touch a hole, and a pit bottom
lies at z = -``pit_depth``. A foot put over a hole therefore finds no support
and falls in. Bars are static cylinders lying on the floor (axis along the bar,
centre at z = radius); boxes are static boxes. Bars and boxes can be moved
while simulating (:meth:`World.move_obstacle`); moving a hole rebuilds the
floor.

The ball of a hand goal is a dynamic sphere (``ball_radius``, ``ball_mass``) put
at the goal point and left to settle on what is under it (the floor or a
table box) before the robot is loaded; it does not collide with the hand and
finger links of the grasping side (the fingers' closure is not simulated), every
other link touches it. :meth:`World.ball_position` measures it.

The robot is loaded from its URDF at the reference posture ``q0`` of
:func:`stepopt.robot.load_robot`, moved in the plane so that its soles lie on
the scene's start stance. PyBullet places a body by its base *inertial* frame;
:meth:`World.base_frame` and :meth:`World.set_configuration` convert to and from
the URDF base frame used by Pinocchio.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin
import pybullet as pb
import shapely
from numpy.typing import NDArray

from stepopt.errors import StepoptError
from stepopt.geometry.obstacles import Bar, Box, CircleHole, Obstacle, PolygonHole
from stepopt.robot import Robot
from stepopt.scene import HandGoal, Scene, StanceGoal
from stepopt.sim.appearance import BandedTexture, BlotchTexture, apply_texture, ball_visual, bar_visual


class SimulationError(StepoptError):
    """The simulation cannot be set up or run as asked."""


@dataclass(frozen=True)
class WorldParams:
    """Physics and geometry of the simulated world.

    Attributes:
        time_step: Physics step [s] (1 kHz by default).
        gravity: Gravity magnitude [m/s^2], along -z.
        solver_iterations: Iterations of PyBullet's constraint solver per step
            (the cost of a step grows linearly with it; 30 keeps joint motors
            and contacts converged for this robot).
        floor_margin: The floor extends this far around the start stance, the
            goal and every obstacle [m].
        floor_cell: Grid resolution of the floor around holes [m]; a pit covers
            every cell that touches its hole, so it is at most one cell larger.
        pit_depth: Depth of the pits [m]; also the floor tiles' thickness.
        friction: Lateral friction coefficient of the floor and obstacles.
        use_inertia_from_file: Use the URDF inertias (not ones recomputed from
            the collision shapes).
        sole_friction_anchor: Bullet friction anchors on the sole boxes (positional
            friction-drift correction): without them a loaded sole creeps when its
            contact points change (the CoP moving along the sole), by up to ~3 cm
            while the robot bends to a ball on the ground.
        ball_radius: Radius of the ball of a hand goal [m] (0.05: a 10 cm ball).
        ball_mass: Its mass [kg].
        ball_settle_time: Longest the ball is simulated alone at build time to come to rest [s]
            (a ball put on a table's edge falls off and rolls on the floor for about 3 s; the
            first plan then goes to where it stops, not to where it still rolls).
        ball_rolling_friction: Rolling friction of the ball [m] (a ball on a flat top stays put).
        ball_settled_speed: Settling at build time ends once the ball is slower than this [m/s].
        textured: Texture the bars (orange and white bands) and the ball (dark blotches) so that
            stereo matching finds them (:mod:`stepopt.sim.appearance`); ``False`` keeps plain colours.
        sole_spinning_friction: Torsional friction of the sole boxes [m]: the
            contact resists a yaw torque up to this times the normal force
            (Bullet combines it with the floor's lateral friction). A sole's
            own contact points give little yaw resistance once the foot rolls
            onto an edge; without it the stance foot slips in yaw when the
            swing leg turns the body.
    """

    time_step: float = 1e-3
    gravity: float = 9.81
    solver_iterations: int = 30
    floor_margin: float = 2.0
    floor_cell: float = 0.01
    pit_depth: float = 0.5
    friction: float = 1.0
    use_inertia_from_file: bool = True
    sole_spinning_friction: float = 0.05
    sole_friction_anchor: bool = True
    ball_radius: float = 0.05
    ball_mass: float = 0.1
    ball_settle_time: float = 5.0
    ball_rolling_friction: float = 1e-3
    ball_settled_speed: float = 1e-3
    textured: bool = True

    def __post_init__(self) -> None:
        for name in (
            "time_step",
            "gravity",
            "floor_margin",
            "floor_cell",
            "pit_depth",
            "friction",
            "ball_radius",
            "ball_mass",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise SimulationError(f"world.{name}: {v} must be a finite number > 0")
        if not (math.isfinite(self.sole_spinning_friction) and self.sole_spinning_friction >= 0.0):
            raise SimulationError(f"world.sole_spinning_friction: {self.sole_spinning_friction} must be >= 0")
        for name in ("ball_settle_time", "ball_rolling_friction", "ball_settled_speed"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise SimulationError(f"world.{name}: {v} must be a finite number >= 0")
        if self.solver_iterations < 1:
            raise SimulationError(f"world.solver_iterations: {self.solver_iterations} must be >= 1")


@dataclass(frozen=True)
class FloorTile:
    """One floor box: ground rectangle ``[x0, x1] × [y0, y1]`` [m], top at z = 0."""

    x0: float
    x1: float
    y0: float
    y1: float


FLOOR_RGBA = (0.75, 0.75, 0.72, 1.0)
PIT_RGBA = (0.15, 0.15, 0.15, 1.0)
BAR_RGBA = (0.85, 0.45, 0.1, 1.0)  # orange, OpenCV hue 14 (0-180), saturation 225 (0-255): the tracked bar
BOX_RGBA = (0.35, 0.45, 0.55, 1.0)  # blue-grey, hue 105: away from the bar's and the ball's hues
BALL_RGBA = (0.9, 0.1, 0.1, 1.0)  # red, hue 0


def _scene_bounds(scene: Scene, margin: float) -> tuple[float, float, float, float]:
    """``(x0, x1, y0, y1)`` [m] covering start, goal and obstacles, plus ``margin``."""
    pts = [scene.left[:2], scene.right[:2]]
    if isinstance(scene.goal, StanceGoal):
        pts.append(np.array([scene.goal.x, scene.goal.y]))
    elif isinstance(scene.goal, HandGoal):
        pts.append(np.array(scene.goal.point[:2]))
    for o in scene.obstacles:
        x0, y0, x1, y1 = shapely.bounds(o.ground_shape())
        r = o.ground_radius
        pts += [np.array([x0 - r, y0 - r]), np.array([x1 + r, y1 + r])]
    P = np.array(pts)
    lo, hi = P.min(axis=0) - margin, P.max(axis=0) + margin
    return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])


def hole_mask(
    obstacles: Sequence[Obstacle], x_edges: NDArray[np.floating], y_edges: NDArray[np.floating]
) -> NDArray[np.bool_]:
    """Cells of the grid (``x_edges`` × ``y_edges`` [m]) that touch a hole, shape (ny, nx).

    A cell ``[x_i, x_i+1] × [y_j, y_j+1]`` touches a circular hole if the
    distance from the centre to the cell is below the radius, and a polygonal
    hole if their interiors intersect.
    """
    nx, ny = len(x_edges) - 1, len(y_edges) - 1
    mask = np.zeros((ny, nx), dtype=bool)
    for o in obstacles:
        if not isinstance(o, (CircleHole, PolygonHole)):
            continue
        bx0, by0, bx1, by1 = shapely.bounds(o.ground_shape())
        r = o.ground_radius
        i0 = max(int(np.searchsorted(x_edges, bx0 - r, side="right")) - 1, 0)
        i1 = min(int(np.searchsorted(x_edges, bx1 + r, side="left")), nx)
        j0 = max(int(np.searchsorted(y_edges, by0 - r, side="right")) - 1, 0)
        j1 = min(int(np.searchsorted(y_edges, by1 + r, side="left")), ny)
        if i0 >= i1 or j0 >= j1:
            continue
        xl, xh = x_edges[i0:i1][None, :], x_edges[i0 + 1 : i1 + 1][None, :]
        yl, yh = y_edges[j0:j1][:, None], y_edges[j0 + 1 : j1 + 1][:, None]
        if isinstance(o, CircleHole):
            dx = np.maximum(np.maximum(xl - o.x, o.x - xh), 0.0)
            dy = np.maximum(np.maximum(yl - o.y, o.y - yh), 0.0)
            touch = dx * dx + dy * dy < o.radius * o.radius
        else:
            cells = shapely.box(
                np.broadcast_to(xl, (j1 - j0, i1 - i0)),
                np.broadcast_to(yl, (j1 - j0, i1 - i0)),
                np.broadcast_to(xh, (j1 - j0, i1 - i0)),
                np.broadcast_to(yh, (j1 - j0, i1 - i0)),
            )
            touch = shapely.area(shapely.intersection(cells, o.ground_shape())) > 1e-12
        mask[j0:j1, i0:i1] |= touch
    return mask


def floor_tiles(scene: Scene, params: WorldParams) -> list[FloorTile]:
    """Rectangles tiling the floor region minus the holes' cells.

    The grid columns are cut at the edges of each hole's bounding box; in each
    column interval, rows of cells with the same runs of floor are merged. A
    floor without holes is one tile, the floor around a hole is four large
    tiles, and only inside a hole's bounding box is the floor cut into strips
    one cell high (about two per cell row of the hole).
    """
    x0, x1, y0, y1 = _scene_bounds(scene, params.floor_margin)
    c = params.floor_cell
    nx, ny = max(int(math.ceil((x1 - x0) / c)), 1), max(int(math.ceil((y1 - y0) / c)), 1)
    x_edges = x0 + c * np.arange(nx + 1)
    y_edges = y0 + c * np.arange(ny + 1)
    floor = ~hole_mask(scene.obstacles, x_edges, y_edges)
    cuts = {0, nx}
    if not floor.all():  # interval edges: where a column with hole cells starts or ends
        d = np.diff(np.concatenate([[0], (~floor.all(axis=0)).astype(np.int8), [0]]))
        cuts |= set(np.flatnonzero(d != 0).tolist())

    def runs(row: NDArray[np.bool_]) -> list[tuple[int, int]]:
        d = np.diff(np.concatenate([[0], row.astype(np.int8), [0]]))
        return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))

    tiles: list[FloorTile] = []
    edges = sorted(cuts)
    for a, b in zip(edges[:-1], edges[1:]):
        sub = floor[:, a:b]
        j = 0
        while j < ny:
            k = j + 1
            while k < ny and np.array_equal(sub[k], sub[j]):
                k += 1
            tiles += [
                FloorTile(float(x_edges[a + u]), float(x_edges[a + w]), float(y_edges[j]), float(y_edges[k]))
                for u, w in runs(sub[j])
            ]
            j = k
    return tiles


def _yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))


def bar_placement(bar: Bar) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    """Position [m] and quaternion (xyzw) of a cylinder (axis z) lying along ``bar`` on the floor."""
    x, y, yaw = bar.pose
    # Rotate the cylinder axis z onto x (pitch +90°), then yaw about world z.
    q = pb.multiplyTransforms(
        (0, 0, 0), _yaw_quaternion(float(yaw)), (0, 0, 0), pb.getQuaternionFromEuler((0.0, 0.5 * math.pi, 0.0))
    )[1]
    return (float(x), float(y), bar.radius), tuple(q)


@dataclass
class World:
    """A PyBullet world built from a scene (see :func:`build_world`).

    Attributes:
        client: PyBullet physics client id.
        robot: The robot model loaded in it.
        scene: The scene as currently simulated (updated by :meth:`move_obstacle`).
        params: World parameters.
        body: PyBullet body id of the robot.
        floor_bodies: Body ids of the floor (tiles and pit bottom).
        obstacle_bodies: Body id of each scene obstacle (``None`` for holes).
        joint_indices: PyBullet joint index of each of ``robot.joint_names``.
        link_index: Link name -> PyBullet link index (-1 for the base link).
        sole_links: PyBullet indices of the links carrying the sole boxes, (left, right).
        sole_frames: PyBullet indices of the sole frames (``l_sole``, ``r_sole``), (left, right).
        effort_limits: Joint effort limits [N m], in ``robot.joint_names`` order.
        floor_tiles: Tiles the floor is made of.
    """

    client: int
    robot: Robot
    scene: Scene
    params: WorldParams
    body: int
    floor_bodies: tuple[int, ...]
    obstacle_bodies: list[int | None]
    joint_indices: list[int]
    link_index: dict[str, int]
    sole_links: tuple[int, int]
    sole_frames: tuple[int, int]
    effort_limits: NDArray[np.float64]
    floor_tiles: list[FloorTile] = field(default_factory=list)
    _base_inertial: tuple = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
    ball_body: int | None = None

    # ------------------------------------------------------------------ time
    def step(self, n: int = 1) -> None:
        """Advance the physics by ``n`` steps of ``params.time_step`` [s]."""
        for _ in range(n):
            pb.stepSimulation(physicsClientId=self.client)

    # ------------------------------------------------------------- robot I/O
    def base_frame(self) -> pin.SE3:
        """World placement of the URDF base frame (not PyBullet's base inertial frame)."""
        com_pos, com_orn = pb.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        inv_pos, inv_orn = pb.invertTransform(*self._base_inertial)
        pos, orn = pb.multiplyTransforms(com_pos, com_orn, inv_pos, inv_orn)
        return pin.XYZQUATToSE3(np.array([*pos, *orn]))

    def set_configuration(self, q: NDArray[np.float64], v: NDArray[np.float64] | None = None) -> None:
        """Teleport the robot to the Pinocchio configuration ``q`` (37,) (xyz [m], quat xyzw, joints [rad]).

        Velocities are set to ``v`` (36,) [m/s, rad/s] or zero.
        """
        M = pin.XYZQUATToSE3(np.asarray(q[:7], dtype=float))
        C = M * pin.XYZQUATToSE3(np.array([*self._base_inertial[0], *self._base_inertial[1]]))
        xyzquat = pin.SE3ToXYZQUAT(C)
        lin = np.zeros(3) if v is None else M.rotation @ v[:3]
        ang = np.zeros(3) if v is None else M.rotation @ v[3:6]
        if v is not None:  # velocity of the inertial origin: v_c = v_b + ω × (p_c - p_b)
            lin = lin + np.cross(ang, C.translation - M.translation)
        pb.resetBasePositionAndOrientation(self.body, xyzquat[:3], xyzquat[3:], physicsClientId=self.client)
        pb.resetBaseVelocity(self.body, lin, ang, physicsClientId=self.client)
        for k, j in enumerate(self.joint_indices):
            pb.resetJointState(
                self.body, j, float(q[7 + k]), 0.0 if v is None else float(v[6 + k]), physicsClientId=self.client
            )

    # ------------------------------------------------------------- obstacles
    def move_obstacle(self, index: int, obstacle: Obstacle) -> None:
        """Replace obstacle ``index`` of the scene by ``obstacle`` (same kind) in the world.

        Bars and boxes are moved; a changed hole rebuilds the floor.

        Raises:
            SimulationError: ``index`` is out of range or the kind differs.
        """
        obs = list(self.scene.obstacles)
        if not 0 <= index < len(obs):
            raise SimulationError(f"move_obstacle: obstacle {index} not in the scene ({len(obs)} obstacles)")
        if type(obs[index]) is not type(obstacle):
            raise SimulationError(f"move_obstacle: obstacle {index} is a {obs[index].kind}, not a {obstacle.kind}")
        obs[index] = obstacle
        self.scene = self.scene.with_obstacles(tuple(obs))
        body = self.obstacle_bodies[index]
        builder = OBSTACLE_BODIES.get(obstacle.kind)
        if builder is not None and body is not None:
            builder.place(self.client, body, obstacle)
        else:
            for b in self.floor_bodies:
                pb.removeBody(b, physicsClientId=self.client)
            self.floor_bodies, self.floor_tiles = _create_floor(self.client, self.scene, self.params)

    def set_scene(self, scene: Scene) -> None:
        """Apply ``scene`` (same obstacle list, possibly moved; possibly another goal) to the world."""
        if len(scene.obstacles) != len(self.scene.obstacles):
            raise SimulationError("set_scene: obstacles cannot be added or removed while simulating; move them")
        for i, (old, new) in enumerate(zip(self.scene.obstacles, scene.obstacles)):
            if old != new:
                self.move_obstacle(i, new)
        old_goal = self.scene.goal
        self.scene = scene
        if scene.goal != old_goal and isinstance(scene.goal, HandGoal) and self.ball_body is not None:
            if not isinstance(old_goal, HandGoal) or old_goal.side != scene.goal.side:
                self.set_grasping_hand(scene.goal.side)
            self.place_ball(np.asarray(scene.goal.point, dtype=float))

    # ------------------------------------------------------------------ ball
    def place_ball(self, point: NDArray[np.float64]) -> None:
        """Put the ball (centre) at ``point`` [m], at rest; it then falls onto what is under it.

        Raises:
            SimulationError: the scene has no hand goal, so there is no ball.
        """
        if self.ball_body is None:
            raise SimulationError("place_ball: the scene has no hand goal, so the world has no ball")
        pb.resetBasePositionAndOrientation(
            self.ball_body, [float(v) for v in point], (0, 0, 0, 1), physicsClientId=self.client
        )
        pb.resetBaseVelocity(self.ball_body, (0, 0, 0), (0, 0, 0), physicsClientId=self.client)

    def set_grasping_hand(self, side: str) -> None:
        """The ball passes through the ``side`` hand and fingers only (the other hand collides again)."""
        if self.ball_body is None:
            raise SimulationError("set_grasping_hand: the scene has no hand goal, so the world has no ball")
        cfg = self.robot.config
        for s, frame in (("left", cfg.left_gripper), ("right", cfg.right_gripper)):
            for link in _hand_links(self.body, self.link_index, frame, self.client):
                pb.setCollisionFilterPair(
                    self.body, self.ball_body, link, -1, int(s != side), physicsClientId=self.client
                )

    def ball_position(self) -> NDArray[np.float64] | None:
        """Measured centre of the ball [m] (``None`` without a ball)."""
        if self.ball_body is None:
            return None
        return np.asarray(pb.getBasePositionAndOrientation(self.ball_body, physicsClientId=self.client)[0])

    def ball_speed(self) -> float:
        """Measured speed of the ball's centre [m/s] (0 without a ball)."""
        if self.ball_body is None:
            return 0.0
        return float(np.linalg.norm(pb.getBaseVelocity(self.ball_body, physicsClientId=self.client)[0]))

    def close(self) -> None:
        """Disconnect the physics client."""
        if pb.isConnected(self.client):
            pb.disconnect(self.client)

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _top_faces(tiles: Sequence[FloorTile]) -> list[list[float]]:
    """Two counter-clockwise triangles (seen from above) per tile, at z = 0 [m]."""
    v: list[list[float]] = []
    for t in tiles:
        a, b, c, d = [t.x0, t.y0, 0.0], [t.x1, t.y0, 0.0], [t.x1, t.y1, 0.0], [t.x0, t.y1, 0.0]
        v += [a, b, c, a, c, d]
    return v


MAX_COMPOUND_CHILDREN = 16
"""PyBullet keeps at most 16 children of a compound collision shape (it drops the rest silently)."""


def _create_floor(client: int, scene: Scene, params: WorldParams) -> tuple[tuple[int, ...], list[FloorTile]]:
    """Static bodies of the floor: tiles (top at z = 0), 16 per compound, and the pit bottom (top at -pit_depth)."""
    tiles = floor_tiles(scene, params)
    d = params.pit_depth
    boxes = [
        ([0.5 * (t.x1 - t.x0), 0.5 * (t.y1 - t.y0), 0.5 * d], [0.5 * (t.x0 + t.x1), 0.5 * (t.y0 + t.y1), -0.5 * d])
        for t in tiles
    ]
    bodies = []
    vis = pb.createVisualShape(
        pb.GEOM_MESH,
        vertices=_top_faces(tiles),
        indices=list(range(6 * len(tiles))),
        rgbaColor=FLOOR_RGBA,
        physicsClientId=client,
    )
    for k in range(0, len(boxes), MAX_COMPOUND_CHILDREN):
        chunk = boxes[k : k + MAX_COMPOUND_CHILDREN]
        col = pb.createCollisionShapeArray(
            [pb.GEOM_BOX] * len(chunk),
            halfExtents=[h for h, _ in chunk],
            collisionFramePositions=[p for _, p in chunk],
            physicsClientId=client,
        )
        # The visual mesh of all tiles rides on the first body.
        bodies.append(pb.createMultiBody(0.0, col, vis if k == 0 else -1, physicsClientId=client))
    if any(isinstance(o, (CircleHole, PolygonHole)) for o in scene.obstacles):
        x0, x1, y0, y1 = _scene_bounds(scene, params.floor_margin)
        half = [0.5 * (x1 - x0), 0.5 * (y1 - y0), 0.05]
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=client)
        pit = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=PIT_RGBA, physicsClientId=client)
        bodies.append(
            pb.createMultiBody(
                0.0, col, pit, basePosition=[0.5 * (x0 + x1), 0.5 * (y0 + y1), -d - 0.05], physicsClientId=client
            )
        )
    for b in bodies:
        pb.changeDynamics(b, -1, lateralFriction=params.friction, physicsClientId=client)
    return tuple(bodies), tiles


def _create_bar(client: int, o: Bar, params: WorldParams) -> int:
    col = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=o.radius, height=o.length, physicsClientId=client)
    vis = (
        bar_visual(client, o.radius, o.length)
        if params.textured
        else pb.createVisualShape(
            pb.GEOM_CYLINDER, radius=o.radius, length=o.length, rgbaColor=BAR_RGBA, physicsClientId=client
        )
    )
    pos, orn = bar_placement(o)
    body = pb.createMultiBody(0.0, col, vis, basePosition=pos, baseOrientation=orn, physicsClientId=client)
    if params.textured:
        apply_texture(client, body, BandedTexture.for_length(BAR_RGBA, o.length).path())
    return body


def _place_bar(client: int, body: int, o: Bar) -> None:
    pos, orn = bar_placement(o)
    pb.resetBasePositionAndOrientation(body, pos, orn, physicsClientId=client)


def _create_box(client: int, o: Box, params: WorldParams) -> int:
    half = [0.5 * o.sx, 0.5 * o.sy, 0.5 * o.sz]
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=client)
    vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=BOX_RGBA, physicsClientId=client)
    return pb.createMultiBody(
        0.0, col, vis, basePosition=(o.x, o.y, o.z), baseOrientation=_yaw_quaternion(o.yaw), physicsClientId=client
    )


def _place_box(client: int, body: int, o: Box) -> None:
    pb.resetBasePositionAndOrientation(body, (o.x, o.y, o.z), _yaw_quaternion(o.yaw), physicsClientId=client)


@dataclass(frozen=True)
class BodyBuilder:
    """How an obstacle kind becomes a PyBullet body: ``create(client, obstacle, params) -> body id`` and
    ``place(client, body, obstacle)`` (moves the body to a moved obstacle). A kind without a builder
    is a hole: it is cut out of the floor."""

    create: Callable[[int, Any, WorldParams], int]
    place: Callable[[int, int, Any], None]


OBSTACLE_BODIES: dict[str, BodyBuilder] = {
    "bar": BodyBuilder(_create_bar, _place_bar),
    "box": BodyBuilder(_create_box, _place_box),
}
"""Obstacle scene type -> its body builder (add one for a new kind that stands on the floor)."""


def _create_obstacle(client: int, o: Obstacle, params: WorldParams) -> int | None:
    builder = OBSTACLE_BODIES.get(o.kind)
    if builder is None:
        return None
    body = builder.create(client, o, params)
    pb.changeDynamics(body, -1, lateralFriction=params.friction, physicsClientId=client)
    return body


def _create_ball(client: int, scene: Scene, params: WorldParams) -> int:
    """The ball of a hand goal: a dynamic sphere at the goal point, simulated alone until at rest.

    Settling runs before the robot exists (at most ``ball_settle_time``), so a
    goal point a little above its support gives the ball's resting place.
    """
    assert isinstance(scene.goal, HandGoal)
    r = params.ball_radius
    col = pb.createCollisionShape(pb.GEOM_SPHERE, radius=r, physicsClientId=client)
    vis = (
        ball_visual(client, r)
        if params.textured
        else pb.createVisualShape(pb.GEOM_SPHERE, radius=r, rgbaColor=BALL_RGBA, physicsClientId=client)
    )
    ball = pb.createMultiBody(params.ball_mass, col, vis, basePosition=scene.goal.point, physicsClientId=client)
    if params.textured:
        apply_texture(client, ball, BlotchTexture(BALL_RGBA).path())
    pb.changeDynamics(
        ball,
        -1,
        lateralFriction=params.friction,
        rollingFriction=params.ball_rolling_friction,
        spinningFriction=params.ball_rolling_friction,
        physicsClientId=client,
    )
    for k in range(int(round(params.ball_settle_time / params.time_step))):
        pb.stepSimulation(physicsClientId=client)
        v = np.linalg.norm(pb.getBaseVelocity(ball, physicsClientId=client)[0])
        if k > 10 and v < params.ball_settled_speed:
            break
    return ball


def _hand_links(body: int, links: dict[str, int], gripper: str, client: int) -> list[int]:
    """PyBullet links of the hand that carries ``gripper``: its parent link and that link's children."""
    hand = int(pb.getJointInfo(body, links[gripper], physicsClientId=client)[16])
    out = [hand]
    for j in range(pb.getNumJoints(body, physicsClientId=client)):
        if int(pb.getJointInfo(body, j, physicsClientId=client)[16]) == hand:
            out.append(j)
    return out


def build_world(scene: Scene, robot: Robot, params: WorldParams = WorldParams(), gui: bool = False) -> World:
    """Connect PyBullet (DIRECT, or GUI if ``gui``) and build the world of ``scene``.

    The robot stands at ``robot.standing_at(scene.left, scene.right)`` with its joint motors
    holding ``q0`` at the URDF effort limits.

    Raises:
        SimulationError: PyBullet cannot connect or load the robot.
    """
    client = pb.connect(pb.GUI if gui else pb.DIRECT)
    if client < 0:
        raise SimulationError("cannot connect to PyBullet" + (" GUI: is there a display? drop --gui" if gui else ""))
    try:
        pb.setPhysicsEngineParameter(
            fixedTimeStep=params.time_step,
            numSolverIterations=params.solver_iterations,
            numSubSteps=0,
            physicsClientId=client,
        )
        pb.setGravity(0.0, 0.0, -params.gravity, physicsClientId=client)
        floor, tiles = _create_floor(client, scene, params)
        bodies = [_create_obstacle(client, o, params) for o in scene.obstacles]
        ball = _create_ball(client, scene, params) if isinstance(scene.goal, HandGoal) else None
        flags = pb.URDF_USE_INERTIA_FROM_FILE if params.use_inertia_from_file else 0
        body = pb.loadURDF(str(robot.config.urdf_path), flags=flags, physicsClientId=client)
        if body < 0:
            raise SimulationError(f"PyBullet cannot load {robot.config.urdf_path}")
        names = {
            pb.getJointInfo(body, j, physicsClientId=client)[1].decode(): j
            for j in range(pb.getNumJoints(body, physicsClientId=client))
        }
        links = {
            pb.getJointInfo(body, j, physicsClientId=client)[12].decode(): j
            for j in range(pb.getNumJoints(body, physicsClientId=client))
        }
        links[robot.config.root_link] = -1
        missing = [n for n in robot.joint_names if n not in names]
        if missing:
            raise SimulationError(
                f"joints {missing} of the Pinocchio model are not in PyBullet's {robot.config.urdf_path.name}"
            )
        joints = [names[n] for n in robot.joint_names]
        sole_frames = (links[robot.config.left_sole], links[robot.config.right_sole])
        # The sole frames are massless fixed children of the links that carry the sole boxes.
        sole_links = tuple(int(pb.getJointInfo(body, f, physicsClientId=client)[16]) for f in sole_frames)
        efforts = np.array([pb.getJointInfo(body, j, physicsClientId=client)[10] for j in joints])
        for link in sole_links:
            pb.changeDynamics(
                body,
                link,
                spinningFriction=params.sole_spinning_friction,
                frictionAnchor=int(params.sole_friction_anchor),
                physicsClientId=client,
            )
        world = World(
            client=client,
            robot=robot,
            scene=scene,
            params=params,
            body=body,
            floor_bodies=floor,
            obstacle_bodies=bodies,
            joint_indices=joints,
            link_index=links,
            sole_links=sole_links,  # type: ignore[arg-type]
            sole_frames=sole_frames,
            effort_limits=efforts,
            floor_tiles=tiles,
            _base_inertial=tuple(pb.getDynamicsInfo(body, -1, physicsClientId=client)[3:5]),
            ball_body=ball,
        )
        if ball is not None and isinstance(scene.goal, HandGoal):
            world.set_grasping_hand(scene.goal.side)
        q = robot.standing_at(scene.left, scene.right)
        world.set_configuration(q)
        pb.setJointMotorControlArray(
            body,
            joints,
            pb.POSITION_CONTROL,
            targetPositions=q[7:].tolist(),
            forces=efforts.tolist(),
            physicsClientId=client,
        )
        return world
    except BaseException:
        pb.disconnect(client)
        raise
