"""ZMP preview control of the cart-table model (Kajita et al., ICRA 2003).

Cart-table model, one horizontal axis, state ``x = (c, c', c'')`` [m, m/s, m/s^2],
input the CoM jerk ``u = c'''`` [m/s^3], sampled at ``dt``::

    x_{k+1} = A x_k + B u_k,     A = [[1, dt, dt^2/2], [0, 1, dt], [0, 0, 1]],
                                 B = [dt^3/6, dt^2/2, dt]^T
    p_k     = C x_k,             C = [1, 0, -z_c/g]          (ZMP [m])

Preview servo with integral action (Katayama et al. 1985, used by Kajita 2003):
the augmented system on ``X_k = (e_k, Δx_k)`` with ``e = p - p_ref``,

    Ã = [[1, C A], [0, A]],  B̃ = [C B; B],  Q̃ = C̃^T Q_e C̃,  C̃ = [1, 0, 0, 0],

``P`` solves the discrete algebraic Riccati equation of ``(Ã, B̃, Q̃, R)`` and

    K      = (R + B̃^T P B̃)^-1 B̃^T P Ã = [G_i, G_x]
    A_c    = Ã - B̃ K
    X_1    = -A_c^T P Ĩ,  X_j = A_c^T X_{j-1},   Ĩ = [1, 0, 0, 0]^T
    G_p(1) = -G_i,  G_p(j) = (R + B̃^T P B̃)^-1 B̃^T X_{j-1}   (j = 2..N)

    u_k = -G_i Σ_{i<=k} e_i - G_x x_k - Σ_{j=1..N} G_p(j) p_ref_{k+j}.

Both axes use the same gains. :func:`preview_gains` is memoised per
:class:`GaitParams` (a pure function of them), so a Riccati equation is solved
once per parameter set however many generators are built.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.linalg import solve_discrete_are

from stepopt.walking.gait import GaitParams


@dataclass(frozen=True)
class CartTable:
    """Discrete cart-table model ``x+ = A x + B u``, ``p = C x`` (one axis)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray

    @classmethod
    def from_params(cls, params: GaitParams) -> CartTable:
        """Discretise the cart-table with period ``dt`` [s] and CoM height ``z_c`` [m]."""
        dt, zc, g = params.dt, params.com_height, params.gravity
        A = np.array([[1.0, dt, dt * dt / 2.0], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
        B = np.array([dt**3 / 6.0, dt * dt / 2.0, dt])
        C = np.array([1.0, 0.0, -zc / g])
        return cls(A, B, C)


@dataclass(frozen=True)
class PreviewGains:
    """Gains of the preview servo (see the module docstring).

    Attributes:
        model: The cart-table model they were computed for.
        Gi: Integral gain on the accumulated ZMP error [1/s^3].
        Gx: State feedback (3,) on ``(c, c', c'')``.
        Gp: Preview gains (N,) on ``p_ref_{k+1} .. p_ref_{k+N}``.
    """

    model: CartTable
    Gi: float
    Gx: np.ndarray
    Gp: np.ndarray


@lru_cache(maxsize=16)
def preview_gains(params: GaitParams) -> PreviewGains:
    """Solve the Riccati equation and build the preview gains for ``params`` (memoised).

    Only ``dt``, ``com_height``, ``gravity``, ``preview_horizon``, ``q_zmp`` and
    ``r_jerk`` matter; the cache is keyed on the whole (frozen, hashable) params.
    """
    m = CartTable.from_params(params)
    A, B, C = m.A, m.B.reshape(3, 1), m.C.reshape(1, 3)
    At = np.block([[np.eye(1), C @ A], [np.zeros((3, 1)), A]])
    Bt = np.vstack([C @ B, B])
    Ct = np.array([[1.0, 0.0, 0.0, 0.0]])
    Qt = params.q_zmp * Ct.T @ Ct
    R = np.array([[params.r_jerk]])
    P = solve_discrete_are(At, Bt, Qt, R)
    S = R + Bt.T @ P @ Bt  # (1, 1)
    K = np.linalg.solve(S, Bt.T @ P @ At)  # (1, 4)
    Ac = At - Bt @ K
    It = np.array([[1.0], [0.0], [0.0], [0.0]])
    N = params.preview_steps
    Gp = np.empty(N)
    Gp[0] = -K[0, 0]
    X = -Ac.T @ P @ It
    BtS = np.linalg.solve(S, Bt.T)  # (1, 4)
    for j in range(1, N):
        Gp[j] = (BtS @ X)[0, 0]
        X = Ac.T @ X
    return PreviewGains(model=m, Gi=float(K[0, 0]), Gx=K[0, 1:].copy(), Gp=Gp)


class PreviewController:
    """Preview servo for both horizontal axes, holding the cart-table state.

    State: ``x`` (3, 2) — rows ``(c, c', c'')``, columns the x and y axes — and
    the accumulated ZMP error ``Σe`` (2,). Only :meth:`advance` changes it, so
    changing the future ZMP reference never makes the CoM jump.
    """

    def __init__(self, params: GaitParams, com_xy: np.ndarray, p_ref_window: np.ndarray | None = None) -> None:
        """Start at rest with the CoM at ``com_xy`` [m] (ZMP = CoM).

        Args:
            params: Gait parameters (the gains are :func:`preview_gains` of them).
            com_xy: Initial CoM ``(x, y)`` [m].
            p_ref_window: ZMP references at samples 0..N-1, (N, 2) [m]: the
                preview window as seen one sample before the start.

        The closed-form law is the sum of the incremental law
        ``Δu_k = -G_i e_k - G_x Δx_k - Σ_j G_p(j) Δp_ref_{k+j}`` from ``u_{-1} = 0``;
        it implicitly assumes the previous window and state were zero. The integral
        is therefore initialised so that ``u_{-1} = 0`` with the real window:
        ``Σe_{-1} = -(G_x x_0 + Σ_j G_p(j) p_ref_{j-1}) / G_i``. This avoids a
        start-up ZMP spike and the offset of a truncated preview (``Σ G_p ≠ -G_x[0]``)
        far from the world origin.
        """
        self.gains = preview_gains(params)
        self.x = np.zeros((3, 2))
        self.x[0] = np.asarray(com_xy, dtype=float)
        if p_ref_window is None:
            p_ref_window = np.tile(self.x[0], (len(self.gains.Gp), 1))
        g = self.gains
        self.err_sum = -(g.Gx @ self.x + g.Gp @ np.asarray(p_ref_window, dtype=float)) / g.Gi

    @property
    def zmp(self) -> np.ndarray:
        """ZMP of the cart-table ``p = c - (z_c/g) c''`` (2,) [m]."""
        return self.gains.model.C @ self.x

    def advance(self, p_ref_now: np.ndarray, p_ref_future: np.ndarray) -> np.ndarray:
        """Apply one jerk input and step the model by ``dt``.

        Args:
            p_ref_now: ZMP reference at the current sample k, (2,) [m].
            p_ref_future: ZMP references at k+1..k+N, (N, 2) [m].

        Returns:
            The jerk input ``u_k`` applied, (2,) [m/s^3].
        """
        g = self.gains
        self.err_sum += self.zmp - p_ref_now
        u = -g.Gi * self.err_sum - g.Gx @ self.x - g.Gp @ p_ref_future
        self.x = g.model.A @ self.x + np.outer(g.model.B, u)
        return u
