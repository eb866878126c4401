"""Damped least squares and null-space bases from one SVD.

For a matrix ``M`` (m, r) with SVD ``M = U diag(σ) Vᵀ`` the damped
pseudo-inverse applied to ``r`` is::

    M^{+λ} r = Σ_k  σ_k / (σ_k² + λ_k²)  v_k u_kᵀ r,
    λ_k² = λ₀² + λ_s² (1 - (σ_k/ε)²)   if σ_k < ε,   λ₀²   otherwise,

i.e. a constant damping ``λ₀`` plus a singular-region damping ``λ_s`` that
fades in as a singular value drops below ``ε`` (numerical filtering,
Maciejewski & Klein 1988; Chiaverini 1997). Far from singularities the
solution is the (almost) exact pseudo-inverse; near them no gain exceeds
``1 / (2 λ_k)``.

The null space of ``M`` is spanned by the right singular vectors whose
singular value is at most ``rank_tolerance``; with an orthonormal basis ``Z``
of the admissible motions, ``J Z`` is what is decomposed and ``Z V_null`` is
the basis left to the levels below. Because ``(J P)^{+λ} = Z (J Z)^{+λ}`` for
``P = Z Zᵀ``, this is exactly the projected update of equations (3)-(5) of
the paper, computed in reduced coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DampedSvd:
    """SVD of ``M`` (m, r) with the damped inverse gains.

    Attributes:
        U: Left singular vectors (m, min(m, r)).
        sigma: Singular values, descending (min(m, r),).
        Vt: Right singular vectors, rows (r, r).
        gains: ``σ_k / (σ_k² + λ_k²)`` for the singular values above the rank tolerance.
        rank: Number of singular values above the rank tolerance.
    """

    U: np.ndarray
    sigma: np.ndarray
    Vt: np.ndarray
    gains: np.ndarray
    rank: int

    def solve(self, r: np.ndarray) -> np.ndarray:
        """``M^{+λ} r`` (r,) for ``r`` (m,)."""
        k = self.rank
        return self.Vt[:k].T @ (self.gains * (self.U[:, :k].T @ r))

    def null_basis(self) -> np.ndarray:
        """Orthonormal basis (r, r - rank) of the numerical null space of ``M``."""
        return self.Vt[self.rank :].T

    @property
    def sigma_min(self) -> float:
        """Smallest singular value (0 for an empty matrix)."""
        return float(self.sigma[-1]) if self.sigma.size else 0.0


def damped_svd(
    M: np.ndarray, damping: float, singular_damping: float, singular_threshold: float, rank_tolerance: float
) -> DampedSvd:
    """Decompose ``M`` and compute the damped gains (see the module docstring).

    Args:
        M: Matrix (m, r).
        damping: Constant damping ``λ₀`` (units of ``M``'s singular values).
        singular_damping: Extra damping ``λ_s`` at a zero singular value.
        singular_threshold: ``ε``: singular values below it get the extra damping.
        rank_tolerance: Singular values at most this are treated as zero.
    """
    m, r = M.shape
    if m == 0 or r == 0:
        return DampedSvd(np.eye(m), np.zeros(0), np.eye(r), np.zeros(0), 0)
    U, s, Vt = np.linalg.svd(M, full_matrices=m < r)  # Vt is (r, r) either way
    rank = int(np.count_nonzero(s > rank_tolerance))
    sk = s[:rank]
    lam2 = np.full(rank, damping * damping)
    if singular_threshold > 0.0 and singular_damping > 0.0:
        near = sk < singular_threshold
        lam2[near] += singular_damping**2 * (1.0 - (sk[near] / singular_threshold) ** 2)
    return DampedSvd(U, s, Vt, sk / (sk * sk + lam2), rank)
