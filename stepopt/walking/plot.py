"""Top view of a walk: footprints, ZMP reference, ZMP and CoM (matplotlib, no pyplot)."""

from __future__ import annotations

from typing import TYPE_CHECKING, overload

import numpy as np

from stepopt.geometry.footprint import FootSize
from stepopt.walking.batch import WalkTrajectory

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure, SubFigure

SIDE_COLOURS = {"left": "tab:blue", "right": "tab:red"}


@overload
def plot_walk(traj: WalkTrajectory, ax: None = None, sole: FootSize = FootSize()) -> Figure: ...


@overload
def plot_walk(traj: WalkTrajectory, ax: Axes, sole: FootSize = FootSize()) -> Figure | SubFigure: ...


def plot_walk(traj: WalkTrajectory, ax: Axes | None = None, sole: FootSize = FootSize()) -> Figure | SubFigure:
    """Draw the walk from above on ``ax`` (a new Agg figure if ``None``) and return its figure
    (``ax.figure``: a subfigure for an axes placed in one).

    Start stance dashed, footprints filled and numbered, ZMP reference dashed,
    cart-table ZMP and CoM solid. Axes in [m], equal aspect.
    """
    from matplotlib.figure import Figure
    from matplotlib.patches import Polygon

    fig: Figure | SubFigure
    if ax is None:
        fig = Figure(figsize=(8, 6))
        ax = fig.add_subplot(1, 1, 1)
    fig = ax.figure
    for f in (traj.start.left, traj.start.right):
        ax.add_patch(Polygon(sole.corners(f.pose), closed=True, fill=False, ls="--", ec=SIDE_COLOURS[f.side]))
    for i, f in enumerate(traj.footsteps):
        ax.add_patch(
            Polygon(sole.corners(f.pose), closed=True, alpha=0.25, fc=SIDE_COLOURS[f.side], ec=SIDE_COLOURS[f.side])
        )
        ax.annotate(str(i), (f.x, f.y), ha="center", va="center", fontsize=8)
    ax.plot(traj.zmp_ref[:, 0], traj.zmp_ref[:, 1], "k--", lw=1, label="ZMP reference")
    ax.plot(traj.zmp[:, 0], traj.zmp[:, 1], "g-", lw=1, label="ZMP")
    ax.plot(traj.com[:, 0], traj.com[:, 1], "m-", lw=2, label="CoM")
    pts = np.vstack([traj.zmp_ref, traj.com[:, :2], *[sole.corners(f.pose) for f in traj.footsteps]])
    lo, hi = pts.min(axis=0) - 0.1, pts.max(axis=0) + 0.1
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="best", fontsize=8)
    return fig
