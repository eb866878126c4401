"""The plan picture says what it shows: a legend, every obstacle's margin drawn dashed at the margin's distance,
steps fading from the first to the last (so two overlapping steps of one foot read as an order, not a collision),
and for a hand goal the target, the predicted gripper and CoM and the final posture."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pytest
import shapely
from shapely.geometry import Point

from stepopt.planner import FootstepPlanner
from stepopt.planner.config import Margins
from stepopt.plot import draw_plan, plot_plan
from stepopt.scene import load_scene

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def example():  # type: ignore[no-untyped-def]
    scene = load_scene(ROOT / "models/scenes/example.json")
    return scene, FootstepPlanner().plan(scene)


def test_the_legend_names_what_is_drawn(example) -> None:  # type: ignore[no-untyped-def]
    scene, plan = example
    fig, ax = plt.subplots()
    labels = draw_plan(ax, scene, list(plan.footsteps))
    shown = [t.get_text() for t in ax.get_legend().get_texts()]
    plt.close(fig)
    assert shown == labels
    assert any(t == "hole" for t in shown) and any("margin" in t for t in shown)
    assert any(t.startswith("left steps") for t in shown) and any(t.startswith("right steps") for t in shown)
    assert any("goal" in t for t in shown) and any("start" in t for t in shown)


def test_each_margin_is_drawn_dashed_at_the_margin_from_its_obstacle(example) -> None:  # type: ignore[no-untyped-def]
    scene, plan = example
    margins = Margins(obstacle=0.05, bar=0.03)
    fig, ax = plt.subplots()
    draw_plan(ax, scene, list(plan.footsteps), margins=margins)
    lines = [ln for ln in ax.get_lines() if ln.get_gid() == "margin"]
    plt.close(fig)
    assert len(lines) == len(scene.obstacles)
    for ln, o in zip(lines, scene.obstacles, strict=True):
        assert ln.get_linestyle() == "--"
        d = [shapely.distance(o.ground_shape(), Point(x, y)) - o.ground_radius for x, y in ln.get_xydata()]
        assert np.allclose(d, margins.obstacle, atol=2e-3), f"{o.kind}: drawn {min(d):.4f}..{max(d):.4f} m away"


def test_older_steps_are_lighter(example) -> None:  # type: ignore[no-untyped-def]
    scene, plan = example
    fig, ax = plt.subplots()
    draw_plan(ax, scene, list(plan.footsteps))
    fills = {p.get_gid(): p for p in ax.patches if (p.get_gid() or "").startswith("step ")}
    plt.close(fig)
    alpha = [fills[f"step {i + 1}"].get_alpha() for i in range(len(plan.footsteps))]
    z = [fills[f"step {i + 1}"].get_zorder() for i in range(len(plan.footsteps))]
    assert all(a < b for a, b in zip(alpha, alpha[1:])) and all(a < b for a, b in zip(z, z[1:]))


@pytest.mark.slow
def test_a_hand_goal_picture_shows_target_prediction_and_posture(tmp_path: Path) -> None:
    from stepopt.planning import GoalPlanner
    from stepopt.robot import load_robot

    scene = load_scene(ROOT / "models/scenes/grasp_table_front.json")
    plan = GoalPlanner().plan(scene)
    assert plan.wholebody is not None
    fig, ax = plt.subplots()
    labels = draw_plan(ax, scene, list(plan.footsteps), wholebody=plan.wholebody, robot=load_robot())
    marks = {ln.get_gid(): ln.get_xydata()[0] for ln in ax.get_lines() if ln.get_gid() in ("target", "hand", "com")}
    plt.close(fig)
    assert np.allclose(marks["target"], scene.goal.point[:2])  # type: ignore[union-attr]
    assert np.allclose(marks["hand"], plan.wholebody.hand[:2]) and np.allclose(marks["com"], plan.wholebody.com[:2])
    assert any("posture" in t for t in labels) and any("gripper" in t for t in labels)
    plot_plan(scene, list(plan.footsteps), tmp_path / "grasp.svg", wholebody=plan.wholebody)
    assert b"<svg" in (tmp_path / "grasp.svg").read_bytes()[:400]
