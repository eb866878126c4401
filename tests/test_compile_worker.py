"""Background compilation in a child process (services.compile_worker): the planner serves on CasADi's
virtual machine meanwhile, then on the compiled library, which is the one a sync build makes; a user's
term survives (the child receives the built functions, never a recipe)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from services.compile_worker import ChildProcessCompiler
from stepopt.nlp.compiled import compiler
from stepopt.planner import FootstepPlanner, PlannerConfig, SolverCache, default_terms
from stepopt.scene import StanceGoal, load_scene
from tests.user_terms import FacePoint

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "models/scenes/suite_short.json"

pytestmark = pytest.mark.skipif(compiler() is None, reason="no C compiler (gcc) to build compiled NLPs")


def test_background_compilation_serves_then_switches_to_the_same_library(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("STEPOPT_CACHE", str(tmp_path))
    scene = load_scene(SCENE)
    g = scene.goal
    moved = scene.with_goal(StanceGoal(g.x + 0.03, g.y - 0.02, g.theta))  # type: ignore[union-attr]
    config = PlannerConfig(compile="background")
    errors: list[str] = []
    child = ChildProcessCompiler(on_error=errors.append)
    terms = default_terms(config) + [FacePoint(np.array([g.x + 1.0, g.y + 1.0]), max_angle=1.0)]  # type: ignore[union-attr]
    planner = FootstepPlanner(config, SolverCache(config, child), terms=terms)
    first = planner.plan(scene)  # served on the virtual machine while the child compiles
    assert first.stats.verified and first.stats.built == 1
    child.wait(timeout=600)
    assert not errors
    lib, _ = planner.solvers.library(planner.terms)
    assert lib.compiled
    plan = planner.plan(moved)
    assert plan.stats.warm and plan.stats.verified and plan.stats.built == 0
    made = sorted(p.name for p in (tmp_path / "nlp").glob("*.so"))
    assert len(made) == 1
    sync = FootstepPlanner(dataclasses.replace(config, compile="sync"), terms=terms)
    sync.plan(scene)
    assert sorted(p.name for p in (tmp_path / "nlp").glob("*.so")) == made  # the same key: loaded, not rebuilt
    again = sync.plan(moved)
    np.testing.assert_allclose([f.pose for f in again.footsteps], [f.pose for f in plan.footsteps], atol=1e-8)
