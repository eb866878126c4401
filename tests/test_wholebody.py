"""Whole-body planning on the real HRP-2-class URDF: reach, balance, limits, priorities."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import shapely

from stepopt.errors import InfeasibleError
from stepopt.footsteps.step import Footstep
from stepopt.geometry.exact import footprint_polygon
from stepopt.geometry.obstacles import Box
from stepopt.planner.verify import verify_plan
from stepopt.scene import HandGoal, Scene, load_scene
from stepopt.wholebody import WholeBodyConfig, WholeBodyPlanner
from stepopt.wholebody.config import WholeBodyWeights
from stepopt.wholebody.verify import box_distance

SCENES = sorted((Path(__file__).resolve().parents[1] / "models" / "scenes").glob("grasp_*.json"))


@pytest.fixture(scope="module")
def planner() -> WholeBodyPlanner:
    return WholeBodyPlanner()


def _check_independently(planner: WholeBodyPlanner, scene: Scene, plan_json: dict) -> None:
    """Rebuild the robot from the plan's base and posture and check it with Pinocchio alone."""
    robot = planner.robot
    model, data = robot.model, robot.model.createData()
    q = np.concatenate([plan_json["base"], [plan_json["posture"][n] for n in robot.joint_names]])
    pin.framesForwardKinematics(model, data, q)
    com = pin.centerOfMass(model, data, q)
    goal = scene.goal
    assert isinstance(goal, HandGoal)
    gid = robot.frames.right_gripper if goal.side == "right" else robot.frames.left_gripper
    assert np.linalg.norm(data.oMf[gid].translation - np.array(goal.point)) <= 0.005
    feet = [scene.left, scene.right] + [np.array([f["x"], f["y"], f["theta"]]) for f in plan_json["footsteps"]]
    last = plan_json["footsteps"][-1]["side"]
    pose_of = {last: feet[-1], ("left" if last == "right" else "right"): feet[-2]}
    for side, fid in (("left", robot.frames.left_sole), ("right", robot.frames.right_sole)):
        M = data.oMf[fid]
        p = pose_of[side]
        assert np.allclose(M.translation, [p[0], p[1], 0.0], atol=1e-4)
        assert np.allclose(M.rotation[:, 2], [0, 0, 1], atol=1e-4)
    hull = shapely.convex_hull(shapely.union(footprint_polygon(feet[-1], scene.foot),
                                             footprint_polygon(feet[-2], scene.foot)))
    assert hull.contains(shapely.Point(com[:2]).buffer(0.019))
    lo, hi = model.lowerPositionLimit[7:], model.upperPositionLimit[7:]
    assert np.all(q[7:] >= lo - 1e-6) and np.all(q[7:] <= hi + 1e-6)
    cfg = planner.config
    for o in scene.obstacles:
        if isinstance(o, Box):
            for name in cfg.box_spheres:
                s = cfg.sphere(name)
                c = data.oMf[model.getFrameId(s.frame)].act(np.array(s.offset))
                assert box_distance(c, o) - s.radius >= cfg.margins.box - 1e-6
    steps = [Footstep(f["side"], f["x"], f["y"], f["theta"]) for f in plan_json["footsteps"]]
    assert verify_plan(steps, scene, cfg.footsteps).ok


@pytest.mark.parametrize("path", SCENES, ids=[p.stem for p in SCENES])
def test_grasp_scene_reaches_target_verified(planner: WholeBodyPlanner, path: Path) -> None:
    scene = load_scene(path)
    planner.reset()
    plan = planner.plan(scene).to_json()
    assert plan["stats"]["verified"]
    assert plan["posture_check"]["hand_error"] <= 0.005
    assert set(plan["posture"]) == set(planner.robot.joint_names)
    _check_independently(planner, scene, plan)


def test_cascade_lower_level_cannot_degrade_hand() -> None:
    """With a posture weight that dominates, the weighted sum gives up reach; the cascade does not."""
    scene = load_scene(SCENES[0].parent / "grasp_table_front.json")
    heavy = WholeBodyWeights(hand=1.0, posture=10.0, step=1.0)
    weighted = WholeBodyPlanner(WholeBodyConfig(weights=heavy, max_extra_steps=0))
    cascade = WholeBodyPlanner(replace(WholeBodyConfig(weights=heavy, max_extra_steps=0), mode="cascade"),
                               robot=weighted.robot)
    with pytest.raises(InfeasibleError):
        weighted.plan(scene)  # the posture pulls the gripper more than 5 mm off: refused
    plan = cascade.plan(scene).to_json()
    r = plan["residuals"]
    tol = cascade.config.cascade_tolerance
    assert r["hand"] <= r["hand_level3"] + np.sqrt(3) * tol + 1e-9
    assert r["level2"] <= tol + 1e-6
    assert plan["posture_check"]["hand_error"] <= 0.005


def test_warm_replan_when_target_moves(planner: WholeBodyPlanner) -> None:
    scene = load_scene(SCENES[0].parent / "grasp_table_front.json")
    planner.reset()
    first = planner.plan(scene)
    moved = scene.with_goal(HandGoal((2.1, -0.05, 0.8), "right"))
    plan = planner.plan(moved)
    assert plan.stats.warm and plan.stats.verified
    assert len(plan.footsteps) == len(first.footsteps)
    assert plan.goal_error_xy <= 0.005


def test_frozen_posture_moves_only_footsteps(planner: WholeBodyPlanner) -> None:
    scene = load_scene(SCENES[0].parent / "grasp_shelf_side.json")
    planner.reset()
    base = planner.plan(scene).to_json()
    posture = base["posture"]
    planner.reset()
    x, y, z = scene.goal.point  # type: ignore[union-attr]
    moved = scene.with_goal(HandGoal((x + 0.3, y - 0.2, z), "right"))
    plan = planner.plan(moved, frozen_posture=posture).to_json()
    assert plan["posture"] == pytest.approx(posture, abs=1e-9)
    assert plan["posture_check"]["hand_error"] <= 0.005
    assert plan["footsteps"] != base["footsteps"]
