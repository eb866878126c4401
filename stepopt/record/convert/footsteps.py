"""Footsteps drawn in 3D: the current plan (committed and planned) and the executed footprints."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from stepopt.footsteps.step import Footstep, Side
from stepopt.geometry.footprint import FootSize
from stepopt.record import foxglove as fx

SOLE_THICKNESS = 0.01
"""Height of the drawn sole boxes [m]."""
COMMITTED_ALPHA = 0.9
PLANNED_ALPHA = 0.35
EXECUTED_ALPHA = 0.6


def sole_cube(x: float, y: float, theta: float, foot: FootSize, c: fx.Color, z: float = 0.0) -> dict[str, Any]:
    """A ``foot.length × foot.width × SOLE_THICKNESS`` box on the ground at the sole pose ``(x, y, θ)`` [m, rad]."""
    return fx.cube(fx.pose(x, y, z + 0.5 * SOLE_THICKNESS, theta), (foot.length, foot.width, SOLE_THICKNESS), c)


def footsteps_scene(
    t_ns: int,
    footsteps: Sequence[Footstep],
    foot: FootSize,
    committed: int = 0,
    request_id: str = "",
    numbers: bool = True,
) -> dict[str, Any]:
    """The plan ``footsteps`` as a ``foxglove.SceneUpdate`` (topic ``/stepopt/viz/footsteps``).

    Two entities, replaced by each new plan: ``plan/committed`` (the first ``committed``
    steps, opaque) and ``plan/planned`` (the others, translucent); blue left, red right;
    ``numbers`` adds the step number above each sole.
    """
    if not 0 <= committed <= len(footsteps):
        raise ValueError(f"committed = {committed}: must be in [0, {len(footsteps)}] (the plan's step count)")
    meta = {"request_id": request_id, "steps": str(len(footsteps)), "committed": str(committed)}
    groups: dict[str, tuple[list, list]] = {"plan/committed": ([], []), "plan/planned": ([], [])}
    for i, s in enumerate(footsteps):
        cubes, texts = groups["plan/committed" if i < committed else "plan/planned"]
        alpha = COMMITTED_ALPHA if i < committed else PLANNED_ALPHA
        cubes.append(sole_cube(s.x, s.y, s.theta, foot, fx.side_color(s.side, alpha)))
        if numbers:
            texts.append(fx.text(fx.pose(s.x, s.y, 0.04), str(i + 1), size=0.06))
    return fx.scene_update(
        [fx.entity(t_ns, eid, cubes=cubes, texts=texts, metadata=meta) for eid, (cubes, texts) in groups.items()]
    )


def executed_step_scene(t_ns: int, index: int, side: Side, pose: Sequence[float], foot: FootSize) -> dict[str, Any]:
    """A landed step ``index`` at its measured sole pose ``(x, y, θ)`` (topic ``/stepopt/viz/executed``).

    Entity ``executed/<index>``: each landed step stays drawn for the whole session.
    """
    x, y, theta = (float(v) for v in pose)
    c = fx.side_color(side, EXECUTED_ALPHA)
    c = (0.5 * c[0], 0.5 * c[1], 0.5 * c[2], c[3])  # darker than the plan
    return fx.scene_update(
        [
            fx.entity(
                t_ns,
                f"executed/{index}",
                cubes=[sole_cube(x, y, theta, foot, c, z=0.001)],
                metadata={"index": str(index), "side": side},
            )
        ]
    )
