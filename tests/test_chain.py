"""The footstep chain (stepopt.footsteps.chain): footprints as virtual links in SE(2).

``p_i = p_{i-1} ⊕ q_i``: world poses from relative step parameters and back.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from stepopt.footsteps.bounds import StepBounds
from stepopt.footsteps.chain import chain_poses, chain_poses_sym, relative_parameters
from stepopt.geometry.se2 import compose, relative, wrap_angle


def random_steps(rng: np.random.Generator, n: int, first: str = "left") -> np.ndarray:
    """``n`` alternating steps (3n) drawn inside the HRP-2 step bounds."""
    b = StepBounds()
    q = []
    side = first
    for _ in range(n):
        lo, hi = b.box(side)  # type: ignore[arg-type]
        q.append(rng.uniform(lo, hi))
        side = "right" if side == "left" else "left"
    return np.concatenate(q)


def test_relative_parameters_invert_chain_poses() -> None:
    """q → world poses → q is the identity (30 steps, random start pose)."""
    rng = np.random.default_rng(0)
    p0 = np.array([0.7, -1.2, 2.9])
    q = random_steps(rng, 30)
    assert relative_parameters(p0, chain_poses(p0, q)) == pytest.approx(q, abs=1e-12)


def test_chain_poses_invert_relative_parameters() -> None:
    """World poses → q → world poses is the identity, headings included (even past ±π)."""
    rng = np.random.default_rng(1)
    p0 = np.array([0.0, -0.095, 0.0])
    poses = chain_poses(p0, random_steps(rng, 40))
    assert np.ptp(poses[:, 2]) > 0.5  # the chain turns
    assert chain_poses(p0, relative_parameters(p0, poses)) == pytest.approx(poses, abs=1e-12)


def test_chain_of_straight_steps_walks_along_the_heading() -> None:
    """Ten 0.2 m steps from a foot heading 90°: the sole ends 2 m further along +y."""
    p0 = np.array([1.0, 0.0, math.pi / 2])
    q = np.tile([0.2, 0.0, 0.0], 10)
    assert chain_poses(p0, q)[-1] == pytest.approx([1.0, 2.0, math.pi / 2], abs=1e-12)


def test_lateral_step_is_in_the_support_foot_frame() -> None:
    """A left step (0, 0.19, 0) from a right foot heading 90° lands 0.19 m to its left, i.e. at -x."""
    p = chain_poses(np.array([0.0, 0.0, math.pi / 2]), np.array([0.0, 0.19, 0.0]))[0]
    assert p == pytest.approx([-0.19, 0.0, math.pi / 2], abs=1e-12)


def test_symbolic_chain_matches_numeric_chain() -> None:
    """The CasADi chain used inside the NLP equals the numeric one."""
    n = 12
    p0s, qs = ca.SX.sym("p0", 3), ca.SX.sym("q", 3 * n)
    f = ca.Function("chain", [p0s, qs], [ca.horzcat(*chain_poses_sym(p0s, qs, n)).T])
    rng = np.random.default_rng(2)
    p0 = np.array([0.3, 0.2, -0.4])
    q = random_steps(rng, n, "right")
    assert np.array(f(p0, q)) == pytest.approx(chain_poses(p0, q), abs=1e-12)


def test_relative_undoes_compose() -> None:
    """``a⁻¹ ⊕ (a ⊕ b) = b`` with the angle wrapped into (-π, π]."""
    rng = np.random.default_rng(3)
    for _ in range(100):
        a = rng.uniform([-2, -2, -4], [2, 2, 4])
        b = rng.uniform([-1, -1, -3], [1, 1, 3])
        r = relative(a, compose(a, b))
        assert r[:2] == pytest.approx(b[:2], abs=1e-12)
        assert r[2] == pytest.approx(wrap_angle(b[2]), abs=1e-12)


@pytest.mark.parametrize("side", ["left", "right"])
def test_step_bounds_keep_the_swing_foot_on_its_own_side(side: str) -> None:
    """Every reachable step puts the left foot to the left of the support foot (and the right to
    the right), so the legs never cross; a step in place is reachable."""
    b = StepBounds()
    lo, hi = b.box(side)  # type: ignore[arg-type]
    sgn = 1.0 if side == "left" else -1.0
    assert min(sgn * lo[1], sgn * hi[1]) > 0
    assert np.all(lo <= b.nominal(side)) and np.all(b.nominal(side) <= hi)  # type: ignore[arg-type]
