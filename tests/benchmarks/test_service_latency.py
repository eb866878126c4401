"""Service latency by query from a second process (small variant of
``python -m services.bench_service latency``). Figures are reported, not asserted
as absolute limits; the test checks what a user relies on: every replan is warm
and the service adds less than the planner itself spends.

Each benchmark round is one round trip (one warm replan by query), so the times in
pytest-benchmark's table are per round trip, over 150 rounds."""

from __future__ import annotations

import json
import time
from typing import Any

import numpy as np
import pytest

from services.bench_service import SCENE_FILE, moved_goal, percentiles, planner_process

pytestmark = pytest.mark.service

ROUND_TRIPS = 150


@pytest.mark.slow
def test_one_warm_replan_by_query_per_round(benchmark) -> None:  # type: ignore[no-untyped-def]
    from services.client import PlannerClient
    from services.zenoh_session import ZenohConfig

    scene = json.loads(SCENE_FILE.read_text())
    rng = np.random.default_rng(0)
    round_trip_ms: list[float] = []
    replies: list[dict[str, Any]] = []
    with planner_process(None, workers=2) as ep, PlannerClient(ZenohConfig(connect=(ep,))) as client:
        assert client.wait_ready(60.0), f"no planner service on {ep}"
        client.plan(scene, timeout=60.0)  # the cold first plan, not timed

        def round_trip(s: dict[str, Any]) -> None:
            t0 = time.perf_counter()
            replies.append(client.plan(s, timeout=10.0))
            round_trip_ms.append(1e3 * (time.perf_counter() - t0))

        benchmark.pedantic(round_trip, setup=lambda: ((moved_goal(scene, rng),), {}), rounds=ROUND_TRIPS, iterations=1)
    rt = np.array(round_trip_ms)
    plan_ms = np.array([p["service"]["plan_ms"] for p in replies])
    solve_ms = np.array([p["stats"]["solve_ms"] for p in replies])
    figures = {
        "round_trips": len(replies),
        "round_trip_ms": percentiles(rt),
        "solve_ms": percentiles(solve_ms),
        "plan_call_ms": percentiles(plan_ms),
        "overhead_vs_plan_call_ms": percentiles(rt - plan_ms),
    }
    benchmark.extra_info.update(figures)
    print(json.dumps({k: figures[k] for k in ("round_trip_ms", "solve_ms", "overhead_vs_plan_call_ms")}, indent=1))
    assert len(replies) == ROUND_TRIPS
    assert all(p["stats"]["warm"] for p in replies), "every replan after the first is warm"
    # Ratio in the same run: transport + decode + encode cost less than the planning call itself.
    assert figures["overhead_vs_plan_call_ms"]["p50"] < figures["plan_call_ms"]["p50"]
