"""Service latency by query from a second process (small variant of
``python -m services.bench_service latency``). Figures are reported, not asserted
as absolute limits; the test checks what a user relies on: every replan is warm
and the service adds less than the planner itself spends."""

from __future__ import annotations

import json

import pytest

from services.bench_service import run_latency

pytestmark = pytest.mark.service


@pytest.mark.slow
def test_warm_replan_round_trip_by_query(benchmark) -> None:
    res = benchmark.pedantic(run_latency, kwargs={"n": 150}, rounds=1, iterations=1)
    benchmark.extra_info.update({k: v for k, v in res.items() if k != "machine"})
    print(json.dumps({k: res[k] for k in ("round_trip_ms", "solve_ms", "overhead_vs_plan_call_ms")}, indent=1))
    assert res["warm"] == res["n"], "every replan after the first is warm"
    # Ratio in the same run: transport + decode + encode cost less than the planning call itself.
    assert res["overhead_vs_plan_call_ms"]["p50"] < res["plan_call_ms"]["p50"]
