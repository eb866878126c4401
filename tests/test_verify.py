"""stepopt.planner.verify: the exact check behind "nothing unverified is returned".

Every plan here is written by hand from the start stance ``L (0, 0.095)``, ``R (0, -0.095)``;
each refused plan differs from one the check accepts by a single step, so each test shows
which rule refuses it, and that the refusal names the step (or the footprints) at fault.
"""

from __future__ import annotations

import math
import re
from typing import Any

import numpy as np
import pytest

from stepopt.footsteps import Footstep
from stepopt.footsteps.bounds import StepBounds
from stepopt.planner.config import Margins, PlannerConfig
from stepopt.planner.formulate import formulation, request_of, sides_of, unwrap_goal
from stepopt.planner.terms import default_terms
from stepopt.planner.verify import Verification, goal_error
from stepopt.planner.verify import verify_plan as _verify_plan
from stepopt.scene import Scene, parse_scene

CONFIG = PlannerConfig()
WALK = [
    Footstep("left", 0.2, 0.095),
    Footstep("right", 0.4, -0.095),
    Footstep("left", 0.6, 0.095),
    Footstep("right", 0.6, -0.095),
]
"""Three strides of 0.2 m and a closing step: accepted in an empty scene."""


def planner_violations(steps: list[Footstep], scene: Scene, config: PlannerConfig) -> list[str] | None:
    """What the planner's own exact check says of ``steps``: every default term's ``verify`` on a
    formulation of ``len(steps)`` active steps seeded with them (as :func:`stepopt.planner.attempt.
    solve_and_verify` runs it on a solution before it may leave the planner); ``None`` for a scene whose
    bar lies across the way."""
    req = request_of(scene, [], config, previous_first=steps[0].side)  # the plan's first foot
    if req.crossed:  # a bar across the way: the formulation needs each step's side of it (not compared here)
        return None
    seed = np.array([[st.x, st.y, st.theta] for st in steps], dtype=float).reshape(-1, 3)
    f = formulation(
        req,
        config,
        config.capacity.for_steps(len(steps)),
        len(steps),
        seed,
        unwrap_goal(req.goal, float(req.stance[2])),
    )
    return [v for t in default_terms(config) for v in t.verify(f, steps)]


def verify_plan(
    steps: list[Footstep], scene: Scene, config: PlannerConfig, crossing_steps: set[int] | None = None
) -> Verification:
    """:func:`stepopt.planner.verify.verify_plan`, checked to agree with the planner's term checks
    (:func:`planner_violations`) on every plan of this file without a bar stride: a rule broken in
    either fails these tests."""
    ver = _verify_plan(steps, scene, config, crossing_steps or set())
    if not crossing_steps and steps and tuple(st.side for st in steps) == sides_of(steps[0].side, len(steps)):
        mine = planner_violations(steps, scene, config)
        assert mine is None or bool(mine) != ver.ok, (
            f"verify_plan ok={ver.ok} but the planner's terms say {mine or 'nothing'}"
        )
    return ver


def scene(*obstacles: dict[str, Any], goal: tuple[float, float, float] = (0.6, 0.0, 0.0)) -> Scene:
    return parse_scene(
        {
            "version": 1,
            "start": {"left": {"x": 0.0, "y": 0.095, "theta": 0.0}, "right": {"x": 0.0, "y": -0.095, "theta": 0.0}},
            "goal": {"x": goal[0], "y": goal[1], "theta": goal[2]},
            "obstacles": list(obstacles),
        }
    )


def replace_step(steps: list[Footstep], i: int, x: float, y: float, theta: float = 0.0) -> list[Footstep]:
    out = list(steps)
    out[i] = Footstep(steps[i].side, x, y, theta)
    return out


def naming(ver: Verification, who: str) -> list[str]:
    """The violations that start by naming ``who`` (``"step 2"``, ``"footprints 0 and 1"``)."""
    return [v for v in ver.violations if re.match(rf"{re.escape(who)}\b", v)]


def assert_refused_for(ver: Verification, who: str, words: str) -> None:
    """Refused, and every violation names ``who`` and says ``words``."""
    assert not ver.ok, f"accepted although {who} breaks a rule"
    assert ver.violations and naming(ver, who) == ver.violations, ver.violations
    assert all(words in v for v in ver.violations), ver.violations


def test_the_reference_walk_is_accepted() -> None:
    ver = verify_plan(WALK, scene(), CONFIG)
    assert ver.ok and ver.violations == []
    assert ver.min_feet_distance == pytest.approx(0.19 - 0.14)  # soles side by side, 0.19 m apart
    assert ver.min_obstacle_distance == math.inf


# ---------------------------------------------------------------- feet


def test_consecutive_footprints_that_overlap_are_refused() -> None:
    # Bounds that let the right foot land 0.12 m beside the left one: the 0.14 m wide soles overlap.
    narrow = PlannerConfig(bounds=StepBounds(width_min=0.10))

    def walk(width: float) -> list[Footstep]:  # the second step lands `width` beside the first
        return [
            Footstep("left", 0.2, 0.095),
            Footstep("right", 0.4, 0.095 - width),
            Footstep("left", 0.6, 0.095 - width + 0.19),
            Footstep("right", 0.6, 0.095 - width),
        ]

    ver = verify_plan(walk(0.12), scene(), narrow)
    assert_refused_for(ver, "footprints 0 and 1", "0.0000 m apart")
    assert ver.min_feet_distance == 0.0
    assert verify_plan(walk(0.15), scene(), narrow).ok  # 0.15 m apart: a 0.01 m gap, the margin


def test_footprints_closer_than_the_feet_margin_are_refused() -> None:
    steps = [
        Footstep("left", 0.2, 0.095),
        Footstep("right", 0.4, -0.065),  # 0.16 m apart: a 0.02 m gap
        Footstep("left", 0.6, 0.125),
        Footstep("right", 0.6, -0.065),
    ]
    assert verify_plan(steps, scene(), CONFIG).ok  # default margin 0.01 m
    ver = verify_plan(steps, scene(), PlannerConfig(margins=Margins(feet=0.03)))
    assert_refused_for(ver, "footprints 0 and 1", "0.0200 m apart (< 0.03 m)")


def test_a_foot_landing_on_an_earlier_footprint_is_refused_when_every_pair_is_checked() -> None:
    # The third step lands where the first one stood; the first foot has been lifted in between.
    steps = [Footstep("left", 0.15, 0.095), Footstep("right", 0.3, -0.095), Footstep("left", 0.15, 0.095)]
    assert verify_plan(steps, scene(), CONFIG).ok, "consecutive footprints only (the default)"
    ver = verify_plan(steps, scene(), PlannerConfig(self_collision="all"))
    assert_refused_for(ver, "footprints 0 and 2", "0.0000 m apart")


# ---------------------------------------------------------------- obstacles


HOLES_UNDER_A_STEP: dict[str, tuple[dict[str, Any], int]] = {
    "circle_hole": ({"type": "circle_hole", "x": 0.4, "y": -0.095, "radius": 0.05}, 1),
    "polygon_hole": ({"type": "polygon_hole", "vertices": [[0.55, 0.05], [0.65, 0.05], [0.65, 0.14], [0.55, 0.14]]}, 2),
    "box": ({"type": "box", "x": 0.6, "y": -0.095, "z": 0.4, "sx": 0.1, "sy": 0.1, "sz": 0.8}, 3),
    "bar": ({"type": "bar", "x0": 0.2, "y0": 0.3, "x1": 0.2, "y1": -0.3, "radius": 0.02}, 0),
}


@pytest.mark.parametrize("kind", list(HOLES_UNDER_A_STEP))
def test_a_footprint_on_an_obstacle_is_refused_naming_the_step_and_the_obstacle(kind: str) -> None:
    obstacle, step = HOLES_UNDER_A_STEP[kind]
    far = {"type": "circle_hole", "x": 3.0, "y": 3.0, "radius": 0.1}  # obstacles[0]: nowhere near the walk
    ver = verify_plan(WALK, scene(far, obstacle), CONFIG)
    assert_refused_for(ver, f"step {step}", f"from obstacles[1] ({kind};")
    assert ver.min_obstacle_distance <= 0.0
    assert verify_plan(WALK, scene(far, shifted(obstacle, 3.0)), CONFIG).ok, "the same obstacle away from the walk"


def shifted(obstacle: dict[str, Any], dx: float) -> dict[str, Any]:
    """The obstacle moved by ``dx`` [m] along x."""
    out = dict(obstacle)
    for key in ("x", "x0", "x1"):
        if key in out:
            out[key] += dx
    if "vertices" in out:
        out["vertices"] = [[x + dx, y] for x, y in out["vertices"]]
    return out


@pytest.mark.parametrize(("gap", "ok"), [(0.01, False), (0.03, True)])
def test_the_obstacle_margin_is_checked_on_the_exact_distance(gap: float, ok: bool) -> None:
    # A hole of radius 0.05 m `gap` ahead of the last right footprint (its toe at x = 0.72 m).
    hole = {"type": "circle_hole", "x": 0.72 + gap + 0.05, "y": -0.095, "radius": 0.05}
    ver = verify_plan(WALK, scene(hole), CONFIG)
    assert ver.min_obstacle_distance == pytest.approx(gap)
    assert ver.ok is ok
    if not ok:
        assert_refused_for(ver, "step 3", f"is {gap:.4f} m from obstacles[0] (circle_hole; margin 0.02 m)")


# ---------------------------------------------------------------- reach


def test_a_stride_longer_than_the_box_bound_is_refused_unless_it_crosses_a_bar() -> None:
    steps = replace_step(WALK, 1, 0.5, -0.095)  # 0.3 m > dx_max = 0.25 m
    box_only = PlannerConfig(bounds=StepBounds(coupled=False))
    ver = verify_plan(steps, scene(), box_only)
    assert_refused_for(ver, "step 1", "outside bounds")
    assert verify_plan(steps, scene(), box_only, crossing_steps={1}).ok, "dx_max_crossing = 0.42 m holds for step 1"
    assert_refused_for(verify_plan(steps, scene(), box_only, crossing_steps={2}), "step 1", "outside bounds")
    assert not verify_plan(steps, scene(), CONFIG).ok  # refused by the coupled reach as well


def test_a_right_foot_landing_left_of_the_support_is_refused() -> None:
    steps = replace_step(WALK, 1, 0.4, 0.3)  # crossing the legs: dy = +0.205 m for a right step
    ver = verify_plan(steps, scene(), CONFIG)
    assert not ver.ok
    assert any(v.startswith("step 1: relative step") and "outside bounds" in v for v in ver.violations), ver.violations


def test_a_step_long_and_wide_at_once_is_refused_by_the_coupled_reach() -> None:
    # Step 1: dx = 0.2 m (≤ 0.25) and |dy| = 0.27 m (≤ 0.30), each within its bound, not both at once.
    steps = [
        Footstep("left", 0.2, 0.095),
        Footstep("right", 0.4, -0.175),
        Footstep("left", 0.6, 0.015),
        Footstep("right", 0.6, -0.175),
    ]
    ver = verify_plan(steps, scene(), CONFIG)
    assert_refused_for(ver, "step 1", "too long and too wide at once (coupled reach 1.527 > 1)")
    assert verify_plan(steps, scene(), PlannerConfig(bounds=StepBounds(coupled=False))).ok


def test_a_long_step_that_also_turns_is_refused_by_the_stride_turn_coupling() -> None:
    # Step 3: dx = 0.22 m and an outward turn of 0.3 rad, each within its bound; 0.88 + 0.75 > 1.25.
    steps = replace_step(WALK, 3, 0.82, -0.095, -0.3)
    ver = verify_plan(steps, scene(), CONFIG)
    assert_refused_for(ver, "step 3", "turns too much for its length (1.630 > 1.25)")
    assert verify_plan(steps, scene(), PlannerConfig(bounds=StepBounds(turn_coupling=2.0))).ok


# ---------------------------------------------------------------- sides


def test_sides_that_do_not_alternate_are_refused() -> None:
    steps = [Footstep("left", 0.2, 0.095), Footstep("left", 0.4, -0.095), *WALK[2:]]
    ver = verify_plan(steps, scene(), CONFIG)
    assert not ver.ok
    assert "step 1: side left, expected right (feet alternate)" in ver.violations
    assert "step 2: side left, expected left (feet alternate)" not in ver.violations


def test_the_empty_plan_breaks_no_rule() -> None:
    assert verify_plan([], scene(), CONFIG).ok


# ---------------------------------------------------------------- goal


def test_goal_error_is_zero_on_the_goal_stance() -> None:
    assert goal_error(WALK, scene(goal=(0.6, 0.0, 0.0))) == pytest.approx((0.0, 0.0), abs=1e-12)


@pytest.mark.parametrize(
    ("goal", "expected"),
    [
        ((0.7, 0.0, 0.0), (0.1, 0.0)),
        ((0.6, 0.03, 0.04), (0.03, 0.04)),
        ((0.6, -0.04, 2 * math.pi - 0.05), (0.04, 0.05)),  # heading error wrapped to [-π, π]
        ((3.6, 4.0, 0.0), (5.0, 0.0)),
    ],
)
def test_a_missed_goal_is_reported_with_its_distance_and_heading_error(
    goal: tuple[float, float, float], expected: tuple[float, float]
) -> None:
    assert goal_error(WALK, scene(goal=goal)) == pytest.approx(expected, abs=1e-12)


def test_goal_error_of_a_single_step_uses_the_standing_start_foot() -> None:
    step = Footstep("left", 0.2, 0.095, 0.2)  # stance: this step and the start right foot (0, -0.095, 0)
    exy, eth = goal_error([step], scene(goal=(0.1, 0.0, 0.1)))
    assert exy == pytest.approx(0.0, abs=1e-12) and eth == pytest.approx(0.0, abs=1e-12)
    exy, _ = goal_error([step], scene(goal=(0.0, 0.0, 0.1)))
    assert exy == pytest.approx(0.1)
