"""Compiled step blocks (stepopt.nlp.blocks, stepopt.nlp.compiled): the same plans as CasADi's virtual
machine, one library per term set in the disk cache, loaded by any later process."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stepopt.nlp.compiled import compiler
from stepopt.planner import FootstepPlanner, PlannerConfig
from stepopt.scene import StanceGoal, load_scene

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "models/scenes/suite_short.json"

pytestmark = pytest.mark.skipif(compiler() is None, reason="no C compiler (gcc) to build compiled NLPs")


def test_compiled_replans_match_the_virtual_machine(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """With compile="sync" the plans run on the compiled library, give the same footsteps as the
    uncompiled planner to 1e-8, and the library lands in $STEPOPT_CACHE."""
    monkeypatch.setenv("STEPOPT_CACHE", str(tmp_path))
    scene = load_scene(SCENE)
    g = scene.goal
    moved = scene.with_goal(StanceGoal(g.x + 0.03, g.y - 0.02, g.theta))  # type: ignore[union-attr]
    results = {}
    for mode in ("off", "sync"):
        planner = FootstepPlanner(PlannerConfig(compile=mode))
        planner.plan(scene)
        lib, _ = planner.solvers.library(planner.terms)
        assert lib.compiled == (mode == "sync")
        plan = planner.plan(moved)
        assert plan.stats.warm and plan.stats.verified
        results[mode] = np.array([f.pose for f in plan.footsteps])
    np.testing.assert_allclose(results["sync"], results["off"], atol=1e-8)
    assert len(list((tmp_path / "nlp").glob("nlp_*.so"))) == 1, "one library for every capacity of the term set"


def test_a_fresh_planner_loads_the_library_and_builds_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Once compiled, a new planner (a new process would do the same) loads the library from the disk
    cache: its plans report ``built == 0`` and no file is added."""
    monkeypatch.setenv("STEPOPT_CACHE", str(tmp_path))
    scene = load_scene(SCENE)
    first = FootstepPlanner(PlannerConfig(compile="sync"))
    assert first.plan(scene).stats.built >= 1
    made = sorted(p.name for p in (tmp_path / "nlp").glob("*.so"))
    again = FootstepPlanner(PlannerConfig(compile="sync"))
    assert again.prepare() == 0
    plan = again.plan(scene)
    assert plan.stats.built == 0 and plan.stats.verified
    assert sorted(p.name for p in (tmp_path / "nlp").glob("*.so")) == made
