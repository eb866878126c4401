"""The whole-body NLP from terms: a user's body term, the body block's derivatives, the cascade's levels,
``PlanStats.built``, and the pruned exact shape distances (real URDF, real kinematics, real solvers)."""

from __future__ import annotations

from collections.abc import Hashable, Mapping
from dataclasses import replace
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from numpy.typing import NDArray

from stepopt.geometry.obstacles import Box
from stepopt.scene import load_scene
from stepopt.wholebody import WholeBodyConfig, WholeBodyPlanner, WholeBodySolverCache
from stepopt.wholebody.cascade import default_levels
from stepopt.wholebody.collision import BodyCollisionModel
from stepopt.wholebody.config import BodyCapacity
from stepopt.wholebody.term import BodyFormulation, BodySymbols, BodyTerm, PostureCheck
from stepopt.wholebody.terms import ComInSupport, HandTarget, ReferencePosture, SoleOnFootprint, default_body_terms
from stepopt.wholebody.verify import verify_posture

SCENES = Path(__file__).resolve().parents[1] / "models" / "scenes"
TABLE = SCENES / "grasp_table_front.json"


class LeftHandBelow(BodyTerm):
    """A user's term, written outside the library: the left (free) hand's grasp point stays below ``z_max`` [m]."""

    name = "left_low"
    level = 2

    def __init__(self, z_max: float) -> None:
        self.z_max = z_max

    def key(self) -> Hashable:
        return super().key()

    def parameters(self, cap: BodyCapacity) -> Mapping[str, int]:
        return {"left_low.z": 1}

    def n_rows(self, cap: BodyCapacity) -> int:
        return 1

    def rows(self, b: BodySymbols) -> ca.SX:
        return b.param("left_low.z") - b.world(b.frame.grippers["left"])[2]

    def values(self, f: BodyFormulation) -> Mapping[str, NDArray[np.float64]]:
        return {"left_low.z": np.array([self.z_max])}

    def row_bounds(self, f: BodyFormulation) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return np.zeros(1), np.full(1, np.inf)

    def verify(self, check: PostureCheck) -> list[str]:
        z = float(check.grippers["left"][2])
        return [f"left hand at z = {z:.3f} m above {self.z_max} m"] if z > self.z_max + 1e-6 else []


@pytest.fixture(scope="module")
def config() -> WholeBodyConfig:
    cfg = WholeBodyConfig()
    return replace(cfg, footsteps=replace(cfg.footsteps, compile="off"))


@pytest.fixture(scope="module")
def planner(config: WholeBodyConfig) -> WholeBodyPlanner:
    return WholeBodyPlanner(config)


def _left_hand_z(planner: WholeBodyPlanner) -> float:
    """Height [m] of the left grasp point in the last plan's posture, from Pinocchio (base and joints of the plan)."""
    import pinocchio as pin

    att = planner.last_attempt
    assert att is not None and att.posture is not None
    model, data = planner.robot.model, planner.robot.model.createData()
    pin.framesForwardKinematics(model, data, np.asarray(att.posture.q))
    return float(data.oMf[planner.robot.frames.left_gripper].translation[2])


def test_a_user_body_term_is_solved_and_verified(planner: WholeBodyPlanner, config: WholeBodyConfig) -> None:
    """A body term written outside the library is built, solved and checked like the built-in ones: the plan
    keeps the left hand below 0.45 m where it hung at 0.56 m, and the term refuses the posture without it."""
    scene = load_scene(TABLE)
    free = planner.plan(scene)
    assert free.goal_error_xy <= 0.005 and _left_hand_z(planner) > 0.5
    low = WholeBodyPlanner(
        config, robot=planner.robot, body_terms=default_body_terms(config, planner.robot) + [LeftHandBelow(0.45)]
    )
    plan = low.plan(scene)
    assert plan.stats.verified and plan.goal_error_xy <= 0.005
    assert _left_hand_z(low) <= 0.45 + 1e-6
    # the same term's exact check refuses the unconstrained plan's posture
    ref = planner.last_attempt
    assert ref is not None
    lay, x, f = ref.solvers.layout, ref.result.x, ref.formulation
    qj = x[lay.z_slice()][lay.body.slices["qj"]]
    ground = np.vstack([f.support, f.poses_of(x)[: f.n]])
    v = verify_posture(
        planner.robot,
        config,
        scene.foot,
        qj,
        ref.body.reference,
        ground[f.n - 1],
        ground[f.n],
        ref.body.hand,
        ref.body.target,
        [],
        terms=[LeftHandBelow(0.45)],
    )
    assert not v.ok and "left hand" in v.violations[0]


def test_body_block_derivatives_match_finite_differences(planner: WholeBodyPlanner) -> None:
    """∇f, the rows' Jacobian and the Lagrangian Hessian of the scattered step and body blocks at a point near a
    solution, against central differences of the objective and rows (the scatter puts each block where it
    belongs: the stance, the last link, the body variables)."""
    planner.plan(load_scene(TABLE))
    att = planner.last_attempt
    assert att is not None
    rt = att.solvers.rt
    red, rows = rt._reduce_wb(att.packed, rt.blocks)
    ev = rt.blocks.bound(att.packed.n, att.packed.reference)
    m = red.m
    rng = np.random.default_rng(0)
    x = att.result.x[red.sel] + 1e-3 * rng.normal(size=red.sel.size)
    lam = rng.normal(size=rows.size)
    e = ev.evaluate(m, x, red.P, lam)
    h = 1e-6
    cols = rng.choice(x.size, 12, replace=False)
    for i in cols:
        dx = np.zeros_like(x)
        dx[i] = h
        (fp, gp), (fm, gm) = ev.values(m, x + dx, red.P), ev.values(m, x - dx, red.P)
        assert (fp - fm) / (2 * h) == pytest.approx(e.grad[i], abs=1e-6)
        np.testing.assert_allclose((gp - gm) / (2 * h), e.J[:, i], atol=1e-5)
        ep, em = ev.evaluate(m, x + dx, red.P, lam), ev.evaluate(m, x - dx, red.P, lam)
        lag = ((ep.grad + ep.J.T @ lam) - (em.grad + em.J.T @ lam)) / (2 * h)
        np.testing.assert_allclose(lag, e.H[:, i], atol=1e-4)


def test_the_cascade_is_a_list_of_levels_of_terms(planner: WholeBodyPlanner) -> None:
    levels = default_levels(planner.step_terms, planner.body_terms)
    names = [lv.name for lv in levels]
    assert names == ["hard", "inequalities", "hand", "posture"]
    by = {lv.name: lv for lv in levels}
    assert any(isinstance(t, SoleOnFootprint) for t in by["hard"].rows)
    assert all(
        type(t).__name__ in ("Chain", "Reach", "FeetSeparation", "ObstacleSeparation") or t.level == 1
        for t in by["hard"].rows
    )
    assert any(isinstance(t, ComInSupport) for t in by["inequalities"].rows)
    assert [type(t) for t in by["hand"].costs] == [HandTarget]
    # the CoM term's cost only regularises its auxiliary variable: it sits with the posture
    assert {type(t).__name__ for t in by["posture"].costs} == {
        "StepRegularization",
        ReferencePosture.__name__,
        ComInSupport.__name__,
    }


def test_plan_stats_count_the_nlps_built_during_the_call(
    config: WholeBodyConfig, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A fresh cache (an empty disk cache) builds the step and body blocks on the first hand goal; another
    planner on the same cache, and the next replans, build nothing."""
    monkeypatch.setenv("STEPOPT_CACHE", str(tmp_path))
    scene = load_scene(TABLE)
    cache = WholeBodySolverCache(config)
    first = WholeBodyPlanner(config, solvers=cache).plan(scene)
    assert first.stats.built == 2  # the step library and the body library (on CasADi's virtual machine)
    other = WholeBodyPlanner(config, solvers=cache)
    assert other.plan(scene).stats.built == 0
    x, y, z = scene.goal.point  # type: ignore[union-attr]
    assert other.plan(scene.with_goal(type(scene.goal)((x + 0.05, y, z), "right"))).stats.built == 0


def test_pruned_shape_distances_equal_the_full_report(planner: WholeBodyPlanner) -> None:
    """The planner's pruned exact distances (bounding-sphere bounds, few pairs computed) are the full report's,
    on random postures and boxes: smallest self distance and its pair, the selected pairs', contacts, boxes."""
    shapes = planner.collision
    assert isinstance(shapes, BodyCollisionModel)
    robot = planner.robot
    sel = set(shapes.pairs_between({"r_hand"}, {"chest"})) | set(shapes.pairs_between({"l_forearm"}, {"chest"}))
    rng = np.random.default_rng(3)
    computed = []
    for _ in range(40):
        q = robot.q0.copy()
        q[7:] += rng.normal(0.0, 0.5, q.size - 7)
        q[:2] = rng.normal(0.0, 1.0, 2)
        boxes = [
            Box(
                q[0] + rng.uniform(-0.6, 0.6), q[1] + rng.uniform(-0.6, 0.6), 0.5, 0.6, 0.4, 0.8, rng.uniform(-1.0, 1.0)
            )
        ]
        rep = shapes.report(q, boxes)
        s = shapes.summary(q, boxes, 0.01, 0.01, sel)
        assert s.min_self == pytest.approx(rep.min_self, abs=1e-12)
        assert s.min_box == pytest.approx(rep.min_box, abs=1e-12)
        closest = min(rep.self_pairs, key=lambda p: p.distance)
        assert s.closest_self == (closest.a, closest.b)
        assert s.min_selected == pytest.approx(min(p.distance for p in rep.self_pairs if (p.a, p.b) in sel), abs=1e-12)
        assert sorted((p.a, p.b) for p in s.self_contacts) == sorted((p.a, p.b) for p in rep.self_contacts(0.01))
        assert sorted((p.a, p.b) for p in s.box_contacts) == sorted((p.a, p.b) for p in rep.box_contacts(0.01))
        computed.append(s.computed)
    assert np.mean(computed) < 0.25 * len(shapes.pairs)
