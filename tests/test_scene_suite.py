"""Every example scene through the real planner, checked by an independent exact-geometry test.

The check below does not use ``stepopt.planner.verify`` nor stepopt's geometry: it reads the plan
JSON, builds the sole rectangles and the obstacles' ground shapes with shapely from the JSON
fields, and asserts what a user would notice on the floor: feet alternate, steps a humanoid can
take, no sole touching an obstacle or the foot it steps from, and the final stance at the goal.
Each scene is planned once (cold) and the plan is shared by the tests.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import jsonschema
import pytest
from shapely.geometry import LineString, Point, Polygon
from shapely.geometry.base import BaseGeometry

from services.protocol.schemas import load_schema
from stepopt.planner import FootstepPlanner
from stepopt.scene import load_scene

ROOT = Path(__file__).resolve().parents[1]
SUITE = sorted((ROOT / "models/scenes").glob("suite_*.json")) + [ROOT / "models/scenes/example.json"]
IDS = [p.stem for p in SUITE]

# Physically plausible steps for an HRP-2-class humanoid, in the previous foot's frame.
MAX_DX = 0.45  # [m] forward or backward
LATERAL = (0.10, 0.35)  # [m] toward the swing foot's own side
MAX_DTHETA = 0.45  # [rad]
GOAL_XY = 0.02  # [m]
GOAL_THETA = 0.05  # [rad]


@pytest.fixture(scope="module")
def plans() -> dict[str, dict]:
    """Plan JSON (as printed by ``stepopt plan``) of each suite scene, computed on first use."""
    planner = FootstepPlanner()

    class Lazy(dict):
        def __missing__(self, name: str) -> dict:
            planner.reset()  # each scene is planned cold; the NLPs are reused across scenes
            plan = planner.plan(load_scene(ROOT / "models/scenes" / f"{name}.json"))
            self[name] = json.loads(json.dumps(plan.to_json()))
            return self[name]

    return Lazy()


def scene_json(name: str) -> dict:
    return json.loads((ROOT / "models/scenes" / f"{name}.json").read_text())


def rectangle(f: dict, foot: dict) -> Polygon:
    a, b = foot["length"] / 2, foot["width"] / 2
    c, s = math.cos(f["theta"]), math.sin(f["theta"])
    return Polygon([(f["x"] + c * u - s * v, f["y"] + s * u + c * v) for u, v in ((a, b), (-a, b), (-a, -b), (a, -b))])


def obstacle_region(o: dict) -> tuple[BaseGeometry, float]:
    """Exact ground region of an obstacle as (core shape, radius): the region is ``core ⊕ disc(r)``."""
    if o["type"] == "circle_hole":
        return Point(o["x"], o["y"]), o["radius"]
    if o["type"] == "bar":
        return LineString([(o["x0"], o["y0"]), (o["x1"], o["y1"])]), o["radius"]
    if o["type"] == "polygon_hole":
        return Polygon(o["vertices"]), 0.0
    if o["type"] == "box":
        yaw = o.get("yaw", 0.0)
        return rectangle({"x": o["x"], "y": o["y"], "theta": yaw}, {"length": o["sx"], "width": o["sy"]}), 0.0
    raise AssertionError(f"unknown obstacle {o['type']}")


def ground_sequence(name: str, plan: dict) -> list[dict]:
    """The start foot the first step is taken from, then the plan's footsteps."""
    start = scene_json(name)["start"]
    first = plan["footsteps"][0]["side"]
    support = "right" if first == "left" else "left"
    return [{"side": support, **start[support]}] + plan["footsteps"]


def relative(p: dict, q: dict) -> tuple[float, float, float]:
    """``q`` in the frame of ``p``: (dx, dy, dθ)."""
    c, s = math.cos(p["theta"]), math.sin(p["theta"])
    dx, dy = q["x"] - p["x"], q["y"] - p["y"]
    return c * dx + s * dy, -s * dx + c * dy, math.remainder(q["theta"] - p["theta"], math.tau)


@pytest.mark.parametrize("name", IDS)
def test_plan_is_verified_and_matches_the_schema(name: str, plans) -> None:
    plan = plans[name]
    jsonschema.validate(plan, load_schema("plan.schema.json"))
    assert plan["stats"]["verified"] is True
    assert len(plan["footsteps"]) >= 1


@pytest.mark.parametrize("name", IDS)
def test_feet_alternate(name: str, plans) -> None:
    seq = ground_sequence(name, plans[name])
    assert all(a["side"] != b["side"] for a, b in zip(seq, seq[1:]))


@pytest.mark.parametrize("name", IDS)
def test_steps_are_physically_plausible(name: str, plans) -> None:
    seq = ground_sequence(name, plans[name])
    for i, (p, q) in enumerate(zip(seq, seq[1:])):
        dx, dy, dth = relative(p, q)
        lateral = dy if q["side"] == "left" else -dy
        assert abs(dx) <= MAX_DX, f"step {i}: dx {dx:.3f} m"
        assert LATERAL[0] <= lateral <= LATERAL[1], f"step {i}: lateral {dy:.3f} m for a {q['side']} step"
        assert abs(dth) <= MAX_DTHETA, f"step {i}: turn {dth:.3f} rad"


@pytest.mark.parametrize("name", IDS)
def test_no_sole_touches_the_foot_it_steps_from(name: str, plans) -> None:
    plan = plans[name]
    soles = [rectangle(f, plan["foot"]) for f in ground_sequence(name, plan)]
    for i, (a, b) in enumerate(zip(soles, soles[1:])):
        assert a.distance(b) > 0.0, f"step {i} touches the previous footprint"


@pytest.mark.parametrize("name", IDS)
def test_no_sole_touches_an_obstacle(name: str, plans) -> None:
    plan = plans[name]
    obstacles = scene_json(name).get("obstacles", [])
    for i, f in enumerate(plan["footsteps"]):
        sole = rectangle(f, plan["foot"])
        for k, o in enumerate(obstacles):
            core, r = obstacle_region(o)
            assert sole.distance(core) - r > 0.0, f"step {i} touches obstacles[{k}] ({o['type']})"


@pytest.mark.parametrize("name", IDS)
def test_final_stance_is_at_the_goal(name: str, plans) -> None:
    """Midpoint of the last two soles within 2 cm of the goal, their mean heading within 0.05 rad."""
    plan, scene = plans[name], scene_json(name)
    feet = [scene["start"]["left"], scene["start"]["right"]] + plan["footsteps"]
    a, b = feet[-2], feet[-1]
    mid = ((a["x"] + b["x"]) / 2, (a["y"] + b["y"]) / 2)
    heading = a["theta"] + 0.5 * math.remainder(b["theta"] - a["theta"], math.tau)
    g = scene["goal"]
    assert math.hypot(mid[0] - g["x"], mid[1] - g["y"]) <= GOAL_XY
    assert abs(math.remainder(heading - g["theta"], math.tau)) <= GOAL_THETA
    assert {a["side"], b["side"]} == {"left", "right"}
