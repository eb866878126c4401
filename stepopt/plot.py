"""Top view of a plan: footprints in order, obstacles and their margins, start, goal (matplotlib, Agg backend).

What the picture shows (all in the world frame, [m]):

- the obstacles, each drawn by its kind (:meth:`~stepopt.geometry.obstacles.Obstacle.draw`), and
  dashed around each the region the plan keeps out of: the exact region grown by its margin
  (``PlannerConfig.margins``: ``bar`` for bars, ``obstacle`` for the others);
- the start soles dashed, the steps filled, blue left and red right, numbered in order and
  fading from the first (light) to the last (dark), so that two steps of the same foot that
  overlap read as one foot placed twice, not as a collision;
- a stance goal as a star and an arrow; a hand goal as the target (its height written beside
  it) and, when the plan is a whole-body one, the predicted gripper, the predicted centre of
  mass (its ground projection) and the final base heading; with ``robot``, the final posture
  seen from above (segments between the joint origins).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from stepopt.footsteps.step import Footstep
from stepopt.geometry.obstacles import Obstacle
from stepopt.scene import HandGoal, Scene, StanceGoal

if TYPE_CHECKING:
    from stepopt.planner.config import Margins
    from stepopt.planner.plan import WholeBodyResult
    from stepopt.robot import Robot

COLORS = {"left": "#1f77b4", "right": "#d62728"}
ALPHA_FIRST, ALPHA_LAST = 0.12, 0.55
"""Fill opacity of the first and of the last step (older steps are lighter)."""


def step_alphas(n: int) -> np.ndarray:
    """Fill opacity of ``n`` steps, rising linearly from :data:`ALPHA_FIRST` to :data:`ALPHA_LAST`."""
    return np.linspace(ALPHA_FIRST, ALPHA_LAST, n) if n > 1 else np.full(n, ALPHA_LAST)


def margin_of(obstacle: Obstacle, margins: Margins) -> float:
    """The clearance [m] the planner keeps from ``obstacle``: ``margins.bar`` for a bar, else ``margins.obstacle``."""
    return margins.bar if obstacle.kind == "bar" else margins.obstacle


def plot_plan(
    scene: Scene,
    footsteps: list[Footstep],
    path: str | Path,
    title: str = "",
    *,
    margins: Margins | None = None,
    wholebody: WholeBodyResult | None = None,
    robot: Robot | None = None,
) -> None:
    """Draw ``footsteps`` in ``scene`` (:func:`draw_plan`) and save the picture to ``path`` (PNG, SVG, PDF by suffix).

    Raises:
        OSError: ``path`` cannot be written (missing folder, no permission).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9.5, 6), dpi=110)
    try:
        draw_plan(ax, scene, footsteps, title, margins=margins, wholebody=wholebody, robot=robot)
        fig.tight_layout()
        fig.savefig(path, bbox_inches="tight")
    finally:
        plt.close(fig)


def draw_plan(
    ax: Any,
    scene: Scene,
    footsteps: list[Footstep],
    title: str = "",
    *,
    margins: Margins | None = None,
    wholebody: WholeBodyResult | None = None,
    robot: Robot | None = None,
) -> list[str]:
    """Draw the plan on the matplotlib axes ``ax`` (see the module docstring); return the legend's labels.

    Args:
        ax: The axes.
        scene: The scene planned.
        footsteps: The steps, in order.
        title: Title (default: the step count).
        margins: Obstacle margins drawn dashed (default ``PlannerConfig().margins``).
        wholebody: The whole-body result of a hand-goal plan (predicted hand, CoM, base).
        robot: Draw the final posture of ``wholebody`` seen from above with this robot's model.
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch, Polygon

    if margins is None:
        from stepopt.planner.config import Margins

        margins = Margins()
    legend: dict[str, Any] = {}
    for o in scene.obstacles:
        artist = o.draw(ax, zorder=1)
        if o.label not in legend and artist is not None:
            legend[o.label] = Patch(facecolor=_face(artist), alpha=0.8, label=o.label)
        grown = o.ground_shape().buffer(o.ground_radius + margin_of(o, margins), quad_segs=16)
        xy = np.asarray(getattr(grown, "exterior", grown).coords)
        ax.plot(xy[:, 0], xy[:, 1], ls="--", lw=0.8, color="0.35", zorder=1, gid="margin")
    if scene.obstacles:
        legend["margin"] = Line2D(
            [],
            [],
            ls="--",
            lw=0.8,
            color="0.35",
            label=f"margin ({margins.obstacle * 100:g} cm; bars {margins.bar * 100:g} cm)",
        )
    for side, pose in (("left", scene.left), ("right", scene.right)):
        ax.add_patch(Polygon(scene.foot.corners(pose), closed=True, fill=False, ls="--", ec=COLORS[side], zorder=2))
    legend["start"] = Patch(fill=False, ls="--", ec="k", label="start soles")
    alphas = step_alphas(len(footsteps))
    for i, f in enumerate(footsteps):
        c = COLORS[f.side]
        ax.add_patch(
            Polygon(
                scene.foot.corners(f.pose),
                closed=True,
                fc=c,
                alpha=float(alphas[i]),
                ec="none",
                zorder=3 + i,
                gid=f"step {i + 1}",
            )
        )
        ax.add_patch(Polygon(scene.foot.corners(f.pose), closed=True, fill=False, ec=c, lw=0.9, zorder=3 + i))
        ax.text(f.x, f.y, str(i + 1), ha="center", va="center", fontsize=7, zorder=4 + len(footsteps))
    for side in ("left", "right"):
        legend[side] = Patch(
            fc=COLORS[side], alpha=ALPHA_LAST, ec=COLORS[side], label=f"{side} steps (numbered; older lighter)"
        )
    top = 5 + len(footsteps)
    if isinstance(scene.goal, StanceGoal):
        g = scene.goal
        ax.plot(g.x, g.y, "k*", ms=12, zorder=top)
        ax.arrow(g.x, g.y, 0.2 * np.cos(g.theta), 0.2 * np.sin(g.theta), head_width=0.04, color="k", zorder=top)
        legend["goal"] = Line2D([], [], marker="*", ls="", color="k", ms=10, label="goal stance (centre, heading)")
    elif isinstance(scene.goal, HandGoal):
        t = scene.goal.point
        ax.plot(t[0], t[1], marker="*", ls="", color="#2ca02c", ms=14, mec="k", zorder=top, gid="target")
        ax.annotate(f"z = {t[2]:.2f} m", (t[0], t[1]), xytext=(8, 8), textcoords="offset points", fontsize=8)
        legend["target"] = Line2D(
            [], [], marker="*", ls="", color="#2ca02c", mec="k", ms=11, label=f"hand target ({scene.goal.side} hand)"
        )
        if wholebody is not None:
            _draw_wholebody(ax, wholebody, robot, top, legend)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.margins(0.08)
    ax.grid(True, alpha=0.3)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title or f"{len(footsteps)} steps")
    ax.legend(handles=list(legend.values()), loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    return [h.get_label() for h in legend.values()]


def _face(artist: Any) -> Any:
    get = getattr(artist, "get_facecolor", None)
    return get() if get is not None else "0.25"


def _draw_wholebody(ax: Any, wb: WholeBodyResult, robot: Robot | None, z: int, legend: dict[str, Any]) -> None:
    """Predicted gripper, CoM projection, final base heading and (with ``robot``) the posture from above."""
    from matplotlib.lines import Line2D

    if robot is not None:
        segments = posture_segments(robot, wb)
        for a, b in segments:
            ax.plot([a[0], b[0]], [a[1], b[1]], color="0.15", lw=1.2, alpha=0.7, zorder=z)
        if segments:
            legend["posture"] = Line2D([], [], color="0.15", lw=1.2, alpha=0.7, label="final posture (top view)")
    h, c = wb.hand, wb.com
    ax.plot(h[0], h[1], marker="x", ls="", color="k", ms=9, mew=2, zorder=z + 1, gid="hand")
    ax.plot(c[0], c[1], marker="o", ls="", mfc="none", mec="#9467bd", ms=9, mew=2, zorder=z + 1, gid="com")
    legend["hand"] = Line2D(
        [], [], marker="x", ls="", color="k", ms=8, mew=2, label=f"predicted gripper ({1e3 * wb.hand_error:.1f} mm off)"
    )
    legend["com"] = Line2D(
        [], [], marker="o", ls="", mfc="none", mec="#9467bd", ms=8, mew=2, label=f"predicted CoM (z = {c[2]:.2f} m)"
    )
    if len(wb.base) >= 7:
        x, y, qx, qy, qz, qw = wb.base[0], wb.base[1], *wb.base[3:7]
        yaw = float(np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz)))
        ax.arrow(x, y, 0.15 * np.cos(yaw), 0.15 * np.sin(yaw), head_width=0.03, color="#9467bd", zorder=z + 1)
        legend["base"] = Line2D([], [], color="#9467bd", marker=">", label="final base heading")


def posture_segments(robot: Robot, wb: WholeBodyResult) -> list[tuple[np.ndarray, np.ndarray]]:
    """Segments [m] from each joint's parent joint origin to its own, at the final posture of ``wb``."""
    import pinocchio as pin

    q = np.array(robot.q0, dtype=float)
    if len(wb.base) >= 7:
        q[:7] = np.asarray(wb.base[:7], dtype=float)
    for k, name in enumerate(robot.joint_names):
        if name in wb.posture:
            q[7 + k] = float(wb.posture[name])
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, q)
    return [
        (np.asarray(data.oMi[robot.model.parents[j]].translation), np.asarray(data.oMi[j].translation))
        for j in range(2, robot.model.njoints)
    ]
