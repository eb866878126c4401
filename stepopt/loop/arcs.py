"""Swing arcs over bars: which steps of a plan need a high arc, and how high.

A step whose swing (the convex hull of the sole rectangles it leaves and lands on)
passes within ``bar_margin`` [m] of a bar gets the arc ``clearance = 2 r +
bar_clearance``, ``height = clearance + extra_height``: the sole moves horizontally
only while its bottom is ``bar_clearance`` above the bar's top (``2 r`` for a bar of
radius ``r`` on the floor).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPoint

from stepopt.footsteps.step import Footstep
from stepopt.geometry.obstacles import Bar
from stepopt.scene import Scene
from stepopt.walking import Stance, SwingArc


@dataclass(frozen=True)
class ArcParams:
    """Swing arcs over bars (see the module docstring).

    Attributes:
        bar_clearance: Height of the sole's bottom above the bar's top while it moves over it [m].
        extra_height: Peak of the arc above the clearance [m].
        bar_margin: A swing passing within this of a bar gets the high arc [m].
    """

    bar_clearance: float = 0.05
    extra_height: float = 0.03
    bar_margin: float = 0.05


def assign_arcs(
    start: Stance, steps: Sequence[Footstep], scene: Scene, params: ArcParams = ArcParams()
) -> list[SwingArc | None]:
    """The swing arc of each of ``steps``: a high :class:`SwingArc` over or near a bar, else ``None``."""
    bars = [o for o in scene.obstacles if isinstance(o, Bar)]
    if not bars:
        return [None] * len(steps)
    last = {"left": start.left, "right": start.right}
    out: list[SwingArc | None] = []
    for f in steps:
        hull = MultiPoint(np.vstack([scene.foot.corners(last[f.side].pose), scene.foot.corners(f.pose)])).convex_hull
        top = 0.0
        for b in bars:
            d = shapely.distance(hull, LineString([(b.x0, b.y0), (b.x1, b.y1)])) - b.radius
            if d < params.bar_margin:
                top = max(top, 2.0 * b.radius)
        arc = None
        if top > 0.0:
            clearance = top + params.bar_clearance
            arc = SwingArc(height=clearance + params.extra_height, clearance=clearance, rise_fraction=0.3)
        out.append(arc)
        last[f.side] = f
    return out
