"""The step-count search: bisection down to a lower bound, the bound itself, and the re-laid seed."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from stepopt.bench.cold import random_scenes
from stepopt.errors import InfeasibleError, StepoptError
from stepopt.footsteps.initial import StanceTrajectory, fewest_steps, lay_footsteps, relay_footsteps
from stepopt.planner import FootstepPlanner, PlannerConfig
from stepopt.planner.formulate import request_of, unwrap_goal
from stepopt.planner.seed import cold_seed, stance_prior
from stepopt.planner.stepcount import NOTHING_VERIFIED, search_step_count


def _search(first_reaching: int, n0: int, lower: int | None) -> tuple[int, list[int]]:
    """The count found and the counts tried when exactly the counts ≥ ``first_reaching`` reach."""
    tried: list[int] = []

    def attempt(m: int) -> int:
        tried.append(m)
        return m

    got = search_step_count(
        attempt, n0, 40, lambda m: m >= first_reaching, lambda m: 0.0, lambda: math.inf, lower=lower
    )
    return got, tried


@pytest.mark.parametrize("fewest", [6, 9, 17, 23, 29])
def test_bisection_finds_the_fewest_steps_with_log_solves(fewest: int) -> None:
    got, tried = _search(fewest, n0=30, lower=5)
    assert got == fewest
    assert len(tried) <= 1 + math.ceil(math.log2(30 - 4)) + 1, tried
    linear, tried_linear = _search(fewest, n0=30, lower=None)
    assert linear == fewest
    assert len(tried_linear) == 30 - fewest + 1 + (fewest > 1)


def test_bisection_does_not_go_below_the_counts_that_failed() -> None:
    """Counts tried upwards and not reached bound the descent: no solve below them."""
    got, tried = _search(first_reaching=14, n0=12, lower=3)
    assert got == 14
    assert tried == [12, 13, 14]


def test_fewest_steps_is_a_lower_bound_of_the_planned_counts() -> None:
    """No verified plan on random scenes (turns, goals behind, obstacles) has fewer steps than the bound."""
    config = PlannerConfig()
    planner = FootstepPlanner(config)
    planner.prepare()
    checked = 0
    for scene in random_scenes(24, seed=11):
        planner.reset()
        try:
            plan = planner.plan(scene)
        except StepoptError:
            continue
        req = request_of(scene, [], config, None, None)
        bound = fewest_steps(req.stance, unwrap_goal(req.goal, float(req.stance[2])), config.bounds)
        assert len(plan.footsteps) >= bound, (len(plan.footsteps), bound)
        checked += 1
    assert checked >= 20


def test_relay_lays_soles_on_the_stances_it_is_given() -> None:
    """Stances on a straight line re-laid with fewer steps: the soles ±w/2 across, the last two the final stance."""
    stances = np.column_stack([np.linspace(0.0, 2.0, 21), np.zeros(21), np.zeros(21)])
    P = relay_footsteps(stances, 9, "left", 0.2)
    assert P.shape == (9, 3)
    np.testing.assert_allclose(P[:, 1], [0.1, -0.1] * 4 + [0.1])
    np.testing.assert_allclose(P[:, 0], np.minimum(np.arange(1, 10) / 8, 1.0) * 2.0)
    turned = stances.copy()
    turned[:, 2] = np.angle(np.exp(1j * np.linspace(0.0, 5.0, 21)))  # wrapped: it jumps at π
    Q = relay_footsteps(turned, 5, "right", 0.2)
    np.testing.assert_allclose(Q[:, 2], [1.25, 2.5, 3.75, 5.0, 5.0])  # interpolated unwrapped


def test_a_laid_seed_ends_at_the_goal_heading_the_nlp_is_given_however_the_path_winds() -> None:
    """The goal behind and to the left, the path curving on round it: the *facing* profile turns onto the
    path, follows its direction continuously and ends exactly at the goal heading the NLP compares with
    (unwrapped near the start), never 2π from it (a full turn the solver had to unwind: 30 iterations)."""
    path = np.array([[0.0, 0.0], [0.07, 0.8], [-0.18, 2.1], [-0.38, 2.25], [-1.23, 2.48]])  # random_161's
    for goal in (-0.463, 2.5, -2.9):
        tr = StanceTrajectory(path, 0.0, goal, "facing")
        S = tr.poses(np.linspace(0.0, 1.0, 201))
        assert S[-1, 2] == pytest.approx(goal, abs=1e-12)
        assert np.max(np.abs(np.diff(S[:, 2]))) < 1.0, "the heading jumps by more than the path's corners"
        P = lay_footsteps(tr, 24, "left", 0.19)
        assert 0.5 * (P[-1, 2] + P[-2, 2]) == pytest.approx(goal, abs=1e-12)
    config = PlannerConfig()
    scenes = random_scenes(200, seed=0)
    for i in (13, 34, 161):  # the bench's random scenes where the profile wound
        req = request_of(scenes[i], [], config, None, None)
        prior = stance_prior(req, config)
        seed = cold_seed(req, config, prior, prior.estimate)
        final = 0.5 * (seed.poses[-1, 2] + seed.poses[-2, 2])
        assert final == pytest.approx(seed.goal[2], abs=1e-9), (i, final, seed.goal[2])


def _counting() -> tuple[Callable[[int], int], list[int]]:
    """An attempt that returns its count, and the list of the counts it was called with."""
    tried: list[int] = []

    def attempt(m: int) -> int:
        tried.append(m)
        return m

    return attempt, tried


@pytest.mark.parametrize(("give_up", "solves"), [(3, 3), (None, 7)])
def test_an_ascent_without_a_verified_plan_gives_up_for_the_fallback(give_up: int | None, solves: int) -> None:
    """When the first counts give no verified plan, the search stops after ``give_up`` of them and says
    nothing verified (the planner's global search then runs sooner); without it the whole ascent runs."""
    attempt, tried = _counting()
    with pytest.raises(InfeasibleError, match=NOTHING_VERIFIED):
        search_step_count(
            attempt,
            10,
            40,
            lambda m: False,
            lambda m: math.inf,
            lambda: math.inf,
            verified=lambda m: False,
            give_up=give_up,
        )
    assert len(tried) == solves, tried


def test_a_verified_attempt_keeps_the_ascent_going() -> None:
    attempt, tried = _counting()
    got = search_step_count(
        attempt, 10, 40, lambda m: m >= 14, lambda m: 1.0 / m, lambda: math.inf, verified=lambda m: m >= 11, give_up=3
    )
    assert got == 14
    assert tried[:5] == [10, 11, 12, 13, 14]


def _ascent(errors: dict[int, float], stall: int | None) -> list[int]:
    """The counts tried by an ascent from 10 where count ``m`` ends ``errors[m]`` from the goal (never reaching)."""
    tried: list[int] = []

    def attempt(m: int) -> float:
        tried.append(m)
        return errors.get(m, 1.0)

    with pytest.raises(InfeasibleError, match="not reachable"):
        search_step_count(attempt, 10, 40, lambda e: False, lambda e: e, lambda: math.inf, stall=stall)
    return tried


def test_the_ascent_hands_over_when_more_steps_stop_helping() -> None:
    """A trap: every count ends 1.27 m short. With ``stall = 3`` the ascent stops after three counts (the
    caller's global search runs); while each count comes closer, it goes on."""
    stuck = {m: 1.27 + 0.01 * (m % 2) for m in range(10, 41)}
    assert _ascent(stuck, stall=3) == [10, 11, 12]
    assert len(_ascent(stuck, stall=None)) == 7  # the old rule: six counts, then no 20 % gain
    closing = {m: 1.0 * 0.7 ** (m - 10) for m in range(10, 41)}
    assert len(_ascent(closing, stall=3)) > 6
    # an unverified count (inf) does not make progress either
    assert _ascent({10: 0.3, 11: math.inf, 12: math.inf}, stall=3) == [10, 11, 12]


@pytest.mark.parametrize(("fewest", "solves"), [(13, 3), (17, 4), (20, 5)])
def test_the_ascent_skips_the_counts_a_short_plan_still_needs(fewest: int, solves: int) -> None:
    """A verified plan short of the goal says how many more steps it needs at least (``short_by``): the ascent
    goes on from there instead of one step at a time, and the search for fewer steps still ends at the fewest."""
    reached, error = (lambda m: m >= fewest), (lambda m: 0.1 * (fewest - m))
    attempt, tried = _counting()
    got = search_step_count(
        attempt, 10, 40, reached, error, lambda: math.inf, short_by=lambda m: (fewest - m + 1) // 2
    )  # half the steps missing: an underestimate
    assert got == fewest
    assert len(tried) == solves and tried == sorted(tried), tried
    plain, tried_plain = _counting()
    assert search_step_count(plain, 10, 40, reached, error, lambda: math.inf) == fewest
    assert len(tried_plain) > solves, tried_plain  # one count at a time up to n0 + 5, then by 1.4
