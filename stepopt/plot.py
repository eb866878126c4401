"""Top view of a plan: footprints, obstacles, start and goal (matplotlib, Agg backend)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stepopt.footsteps.step import Footstep
from stepopt.geometry.obstacles import Bar, Box, CircleHole, PolygonHole
from stepopt.scene import Scene, StanceGoal

COLORS = {"left": "#1f77b4", "right": "#d62728"}


def plot_plan(scene: Scene, footsteps: list[Footstep], path: str | Path, title: str = "") -> None:
    """Draw ``footsteps`` in ``scene`` and save a PNG to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Polygon

    fig, ax = plt.subplots(figsize=(8, 6), dpi=110)
    for o in scene.obstacles:
        if isinstance(o, CircleHole):
            ax.add_patch(Circle((o.x, o.y), o.radius, color="0.25", alpha=0.8))
        elif isinstance(o, (PolygonHole, Box)):
            verts = np.array(o.vertices) if isinstance(o, PolygonHole) else o.corners()
            ax.add_patch(Polygon(verts, closed=True, color="0.25" if isinstance(o, PolygonHole) else "#8c564b",
                                 alpha=0.8))
        elif isinstance(o, Bar):
            ax.plot([o.x0, o.x1], [o.y0, o.y1], color="#ff7f0e", lw=max(2.0, 300 * o.radius),
                    solid_capstyle="round", alpha=0.8)
    for side, pose in (("left", scene.left), ("right", scene.right)):
        ax.add_patch(Polygon(scene.foot.corners(pose), closed=True, fill=False, ls="--", ec=COLORS[side]))
    for i, f in enumerate(footsteps):
        ax.add_patch(Polygon(scene.foot.corners(f.pose), closed=True, alpha=0.35, fc=COLORS[f.side],
                             ec=COLORS[f.side]))
        ax.text(f.x, f.y, str(i + 1), ha="center", va="center", fontsize=7)
    if isinstance(scene.goal, StanceGoal):
        g = scene.goal
        ax.plot(g.x, g.y, "k*", ms=12)
        ax.arrow(g.x, g.y, 0.2 * np.cos(g.theta), 0.2 * np.sin(g.theta), head_width=0.04, color="k")
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.grid(True, alpha=0.3)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title or f"{len(footsteps)} steps (blue left, red right; dashed: start)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
