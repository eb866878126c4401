"""Compiled NLP derivatives (stepopt.planner.compiled): same plans as the virtual machine, cached on disk."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stepopt.planner import FootstepPlanner, PlannerConfig
from stepopt.planner.compiled import compiler
from stepopt.scene import StanceGoal, load_scene

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "models/scenes/suite_short.json"

pytestmark = pytest.mark.skipif(compiler() is None, reason="no C compiler (gcc) to build compiled NLPs")


def test_compiled_replans_match_the_virtual_machine(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """With compile="sync" the warm replan runs on the compiled solver, gives the same footsteps
    as the uncompiled planner to 1e-8, and the library lands in $STEPOPT_CACHE."""
    monkeypatch.setenv("STEPOPT_CACHE", str(tmp_path))
    scene = load_scene(SCENE)
    g = scene.goal
    moved = scene.with_goal(StanceGoal(g.x + 0.03, g.y - 0.02, g.theta))  # type: ignore[union-attr]
    results = {}
    for mode in ("off", "sync"):
        planner = FootstepPlanner(PlannerConfig(compile=mode))
        planner.plan(scene)
        assert planner.wait_compiled() == (mode == "sync")
        plan = planner.plan(moved)
        assert plan.stats.warm and plan.stats.verified
        results[mode] = np.array([f.pose for f in plan.footsteps])
    assert results["sync"] == pytest.approx(results["off"], abs=1e-8)
    assert list((tmp_path / "nlp").glob("nlp_*.so")), "compiled libraries are cached on disk"


def test_background_compilation_in_a_child_process_builds_the_same_libraries(tmp_path: Path,
                                                                              monkeypatch: pytest.MonkeyPatch) -> None:
    """compile="background" generates and compiles in another process: the plan is served uncompiled
    meanwhile, then by the compiled solver, and the libraries are byte-for-byte the ones an
    in-process ("sync") compilation makes (the same cache files, none added)."""
    monkeypatch.setenv("STEPOPT_CACHE", str(tmp_path))
    scene = load_scene(SCENE)
    g = scene.goal
    moved = scene.with_goal(StanceGoal(g.x + 0.03, g.y - 0.02, g.theta))  # type: ignore[union-attr]
    background = FootstepPlanner(PlannerConfig(compile="background"))
    background.plan(scene)
    assert background.wait_compiled()
    plan = background.plan(moved)
    assert plan.stats.warm and plan.stats.verified
    made = sorted(p.name for p in (tmp_path / "nlp").glob("nlp_*.so"))
    assert len(made) == 2  # the SQP and the IPOPT libraries of the plan's layout
    sync = FootstepPlanner(PlannerConfig(compile="sync"))
    sync.plan(scene)
    assert sync.wait_compiled()
    assert sorted(p.name for p in (tmp_path / "nlp").glob("nlp_*.so")) == made
    again = sync.plan(moved)
    np.testing.assert_allclose([f.pose for f in again.footsteps], [f.pose for f in plan.footsteps], atol=1e-8)
