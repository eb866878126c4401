"""Whole-body planning on the real HRP-2-class URDF: reach, balance, limits, priorities."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import shapely

from stepopt.errors import InfeasibleError, PlanningTimeout
from stepopt.footsteps.step import Footstep
from stepopt.geometry.exact import footprint_polygon
from stepopt.geometry.obstacles import Box
from stepopt.planner.verify import verify_plan
from stepopt.scene import HandGoal, Scene, load_scene
from stepopt.wholebody import WholeBodyConfig, WholeBodyPlanner, WholeBodySolverCache
from stepopt.wholebody.collision import BodyCollisionModel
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
    hull = shapely.convex_hull(
        shapely.union(footprint_polygon(feet[-1], scene.foot), footprint_polygon(feet[-2], scene.foot))
    )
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
    # The real URDF shapes (coal), placed from the plan's base and posture.
    assert planner.collision is not None
    rep = planner.collision.report(q, [o for o in scene.obstacles if isinstance(o, Box)])
    assert rep.self_contacts() == [] and rep.box_contacts() == []
    check = plan_json["posture_check"]
    assert check["exact_min_self_distance"] == pytest.approx(rep.min_self)
    assert check["exact_min_selected_self_distance"] >= check["exact_min_self_distance"]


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
    cascade = WholeBodyPlanner(
        replace(WholeBodyConfig(weights=heavy, max_extra_steps=0), mode="cascade"), robot=weighted.robot
    )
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


def test_a_replan_answers_within_its_budget_cold_fallback_included(planner: WholeBodyPlanner) -> None:
    """A replan whose warm attempts run out of budget times out: its cold fallback does not get the cold
    budget (before, it did, and such replans took 100-350 ms on a 100 ms budget); the warm start stays."""
    scene = load_scene(SCENES[0].parent / "grasp_table_front.json")
    planner.reset()
    planner.plan(scene)
    warm = planner.warm_start
    moved = scene.with_goal(HandGoal((2.1, -0.05, 0.8), "right"))
    with pytest.raises(PlanningTimeout, match="budget"):
        planner.plan(moved, timeout_ms=0.01)
    assert planner.warm_start is warm
    plan = planner.plan(moved)  # the default budget: the warm replan
    assert plan.stats.warm and plan.stats.verified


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


# ----------------------------------------------------------------- exact collision shapes (coal)
@pytest.fixture(scope="module")
def shapes(planner: WholeBodyPlanner) -> BodyCollisionModel:
    assert planner.collision is not None
    return planner.collision


def _posture(planner: WholeBodyPlanner, **angles: float) -> np.ndarray:
    q = planner.robot.q0.copy()
    q[7:] = planner.posture_vector(angles)
    return q


def test_collision_pairs_skip_adjacent_links(shapes: BodyCollisionModel) -> None:
    """Non-adjacent link shapes are all checked, adjacent ones (joined by a joint) are not;
    the half-sitting posture itself has no contact."""
    pairs = set(shapes.pairs)
    assert ("l_foot_0", "r_foot_0") in pairs and ("chest_0", "r_hand_0") in pairs
    assert ("chest_0", "l_shoulder_pitch_link_0") not in pairs  # the shoulder sits on the chest
    assert ("l_thigh_0", "l_shank_0") not in pairs  # the knee
    n = len(shapes.shape_names)
    assert len(pairs) + len(shapes.reference_contacts) >= n * (n - 1) // 2 - 2 * n
    assert shapes.reference_contacts == ()
    # The NLP's hand/torso sphere pair maps to the link shapes of the hand and chest.
    assert ("chest_0", "r_hand_0") in shapes.pairs_between({"r_hand"}, {"chest"})


def test_box_distance_matches_sphere_shape_analytically(planner: WholeBodyPlanner, shapes: BodyCollisionModel) -> None:
    """A box 0.1 m in front of the shoulder sphere's centre: distance = 0.1 - radius."""
    q = planner.robot.q0
    model, data = planner.robot.model, planner.robot.model.createData()
    gm = shapes.geom
    gd = gm.createData()
    pin.updateGeometryPlacements(model, data, gm, gd, q)
    k = shapes.shape_names.index("r_shoulder_pitch_link_0")
    c = gd.oMg[k].translation
    radius = gm.geometryObjects[k].geometry.radius
    box = Box(c[0] + 0.1 + 0.25, c[1], c[2], 0.5, 0.4, 0.3)
    rep = shapes.report(q, [box])
    d = {p.a: p.distance for p in rep.box_pairs}
    assert d["r_shoulder_pitch_link_0"] == pytest.approx(0.1 - radius, abs=1e-6)
    assert rep.min_box < 0.1 - radius + 1e-9


def test_colliding_posture_is_detected(planner: WholeBodyPlanner, shapes: BodyCollisionModel) -> None:
    """Crossed thighs and a forearm in the chest are reported by name, and a plan standing in
    such a posture fails the verification; a box through the shins too."""
    crossed = _posture(planner, l_hip_roll=-0.3, r_hip_roll=0.3)
    rep = shapes.report(crossed, [])
    contacts = {(p.a, p.b) for p in rep.self_contacts()}
    assert ("l_thigh_0", "r_thigh_0") in contacts
    arm = _posture(planner, r_shoulder_yaw=1.0, r_elbow=-2.2)  # forearm and hand folded into the chest
    assert {("chest_0", "r_forearm_0"), ("chest_0", "r_hand_0")} <= {
        (p.a, p.b) for p in shapes.report(arm, []).self_contacts()
    }
    assert shapes.report(planner.robot.q0, []).self_contacts() == []
    shin_box = Box(0.0, 0.0, 0.25, 0.1, 0.6, 0.1)
    touched = {p.a for p in shapes.report(planner.robot.q0, [shin_box]).box_contacts()}
    assert {"l_shank_0", "r_shank_0"} <= touched

    # The same posture through the plan verification (standing on its own soles).
    from stepopt.wholebody.verify import verify_posture

    model, data = planner.robot.model, planner.robot.model.createData()
    pin.framesForwardKinematics(model, data, planner.robot.q0)
    scene = load_scene(SCENES[0].parent / "grasp_table_front.json")
    pl, pr = (data.oMf[f].translation for f in (planner.robot.frames.left_sole, planner.robot.frames.right_sole))
    gid = planner.robot.frames.right_gripper
    pin.framesForwardKinematics(model, data, crossed)
    target = data.oMf[gid].translation.copy()
    kw = dict(
        foot=scene.foot,
        side_a="left",
        pose_a=np.array([pl[0], pl[1], 0.0]),
        pose_b=np.array([pr[0], pr[1], 0.0]),
        hand_side="right",
        target=target,
        boxes=[],
    )
    v = verify_posture(planner.robot, planner.config, q_joints=crossed[7:], collision=shapes, **kw)
    assert not v.ok
    assert any("l_thigh_0 and r_thigh_0" in s for s in v.violations)
    assert v.exact is not None and v.exact.min_self < 0.0


def test_bench_reports_table_columns_and_baseline() -> None:
    """One base grasp, one small move: the row has Table I's columns, a cold baseline on the same
    problem (more iterations than the warm replan), the real-time solver's time split and no build."""
    from stepopt.wholebody.bench import BenchConfig, format_table, run_wholebody_bench

    res = run_wholebody_bench(BenchConfig(tests=1, distances=(0.02,), compile="off", timing_samples=1, walk_repeats=1))
    (row,) = res["rows"]
    assert row["success_rate"] == 1.0 and row["verified_rate"] == 1.0
    assert row["max_hand_error_m"] <= 0.005
    assert row["iterations_mean"] < row["baseline"]["iterations_mean"]
    assert 0.0 < row["qp_mean_ms"] < row["solve_mean_ms"] and row["built"] == 0
    assert 0.0 < row["eval_mean_ms"] < row["solve_mean_ms"] <= row["mean_ms"]
    assert res["walk_and_grasp"]["p50"] > 0.0
    assert "p99" in format_table(res)


def test_planners_sharing_a_solver_cache_build_each_nlp_once() -> None:
    """A second client's planner on a shared cache plans its first hand goal without building an NLP."""
    scene = load_scene(SCENES[0].parent / "grasp_table_front.json")
    cache = WholeBodySolverCache(WholeBodyConfig())
    first = WholeBodyPlanner(solvers=cache).plan(scene)
    built = len(cache)
    assert built >= 1
    second = WholeBodyPlanner(solvers=cache).plan(scene)
    assert len(cache) == built
    assert second.stats.verified and len(second.footsteps) == len(first.footsteps)
    np.testing.assert_allclose(
        [[f.x, f.y, f.theta] for f in second.footsteps], [[f.x, f.y, f.theta] for f in first.footsteps], atol=1e-9
    )
    with pytest.raises(ValueError, match="another WholeBodyConfig"):
        WholeBodyPlanner(replace(WholeBodyConfig(), ipopt_max_iter=7), solvers=cache)


def test_a_warm_replan_past_its_soft_deadline_returns_its_first_verified_feasible_iterate() -> None:
    """``warm_soft_ms``: past it, the warm SQP stops at the first iterate that meets every row within
    ``accept_viol``, and that iterate is the plan when it passes the exact checks, a little above the optimum's
    cost; when it does not (here a reach tolerance of 0.15 mm that only the converged posture meets), the solve
    goes on from it and converges.
    ``1e-6`` ms puts the soft deadline before the first iteration: deterministic, no timing."""
    scene = load_scene(next(p for p in SCENES if p.stem == "grasp_table_front"))
    assert isinstance(scene.goal, HandGoal)
    moved = scene.with_goal(HandGoal(tuple(np.asarray(scene.goal.point) + [0.0, 0.1, 0.0]), scene.goal.side))
    out = {}
    for soft in (0.0, 1e-6):
        planner = WholeBodyPlanner(WholeBodyConfig(warm_soft_ms=soft))
        planner.plan(scene)
        plan = planner.plan(moved)
        out[soft] = plan.stats
        assert plan.stats.warm and plan.stats.verified and plan.goal_error_xy <= planner.config.reach_tolerance
    assert out[0.0].status == "converged" and out[1e-6].status == "soft"
    assert out[1e-6].iterations < out[0.0].iterations
    # the first iterate within accept_viol (1e-5) of every row: after 2 iterations here, 2.3 % above the optimum
    assert out[0.0].cost <= out[1e-6].cost <= 1.05 * out[0.0].cost
    # the soft stop's feasibility is accept_viol, not the convergence's 1e-6: tightened to it, the stop comes later
    strict = WholeBodyConfig(warm_soft_ms=1e-6)
    strict = replace(strict, sqp=replace(strict.sqp, accept_viol=strict.sqp.tol_viol))
    planner = WholeBodyPlanner(strict)
    planner.plan(scene)
    assert planner.plan(moved).stats.iterations > out[1e-6].iterations
    planner = WholeBodyPlanner(WholeBodyConfig(warm_soft_ms=1e-6, reach_tolerance=1.5e-4))
    planner.plan(scene)
    plan = planner.plan(moved)
    assert plan.stats.status == "converged" and plan.stats.solves == 2  # the soft iterate refused, then resumed
    assert plan.goal_error_xy <= 1.5e-4
    with pytest.raises(ValueError, match="warm_soft_ms"):
        WholeBodyConfig(warm_soft_ms=-1.0)


def test_an_unconverged_cold_plan_is_polished() -> None:
    """With a tight iteration limit the cold SQP stops unconverged; the plan is then solved once more from itself
    and kept only if it verifies at a lower cost (``polish``); off, the unconverged plan is the answer."""
    scene = load_scene(next(p for p in SCENES if p.stem == "grasp_shelf_behind"))
    out = {}
    for polish in (False, True):
        cfg = WholeBodyConfig(polish=polish)
        # 24: the first step count stops unconverged but verified, and its polish converges. From 16-20 iterations the
        # polish itself may stop unverified (then the plan is kept as it was), depending on the last digits of the
        # path; fewer than 16: the SQP verifies nothing and IPOPT answers
        cfg = replace(cfg, sqp=replace(cfg.sqp, max_iter=24))
        planner = WholeBodyPlanner(cfg)
        plan = planner.plan(scene)
        assert planner.last_attempt is not None
        out[polish] = (plan.stats.cost, plan.stats.solves, plan.stats.status)
    (c0, s0, st0), (c1, s1, _) = out[False], out[True]
    assert st0 == "max_iter"
    assert s1 == s0 + 1
    assert c1 < c0


def test_a_target_the_exact_check_refuses_at_every_step_count_fails_without_ipopt(planner: WholeBodyPlanner) -> None:
    """A ball estimate 2.5 cm too low on a table: at every step count the SQP converges to a posture whose hand shape
    (the URDF's, checked exactly) enters the table. The answer is "not reachable" at once: the IPOPT search that
    used to follow (1-4 s; a plan in 1 of 25 such searches of perturbed grasp targets) is not run, since the seeds
    were not the trouble."""
    scene = load_scene(SCENES[0].parent / "sim_grasp_side_left.json")
    with pytest.raises(InfeasibleError, match=r"every step count converged; IPOPT not tried\): .*link shape l_hand_0"):
        planner.plan(scene.with_goal(HandGoal((0.2, 1.9, 0.775), "left")))
