"""The whole-body NLP composed from terms: the footstep NLP of a capacity plus one body block.

Variables ``x = (q (3N), p (3N), z)``: the footstep NLP's links and poses
(:mod:`stepopt.nlp.problem`), then the body variables ``z = (q_j, aux)``: the joint angles and the
body terms' auxiliary variables (:meth:`~stepopt.wholebody.term.BodyTerm.variables`). Rows: the
footstep rows ``i·nr + t`` of every step, then the body rows. The body block is one function of
the final stance (:mod:`stepopt.wholebody.term`)

    body(s_A, q_{n-1}, z, P_body) -> (rows_body, residuals_body),

``s_A = p_{n-2}`` (the start support ``p0`` when ``n = 1``), evaluated once, not per step; which
step is final is a parameter, so the active step count changes no structure. The body is placed
by sole ``A``, whose foot alternates with ``n``: there is one body function per foot of ``A``
(:attr:`WholeBodyPacked.reference` says which a solve uses).

    min_x  Σ_i ‖r_i‖² + ‖r_body‖²   s.t.  footstep rows and bounds,  lb_body ≤ rows_body ≤ ub_body,
                                           lbz ≤ z ≤ ubz

The parameter vector is ``P = (P_steps, P_body, e)``: the footstep NLP's, the body terms' blocks,
and ``e`` (N), one-hot on the final step ``n-1`` (used by the inlined problem for IPOPT,
:func:`build_wholebody_problem`, which selects ``s_A = Σ_i e_i p_{i-1}``; the real-time solver
indexes the final stance directly, :mod:`stepopt.wholebody.blocks`).
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from stepopt.footsteps.step import Side
from stepopt.nlp.capacity import Capacity
from stepopt.nlp.formulation import Formulation
from stepopt.nlp.params import ParamLayout
from stepopt.nlp.problem import Packed, ProblemLayout, SymbolicProblem, build_problem
from stepopt.nlp.term import Term
from stepopt.wholebody.body import SoleFrameKinematics
from stepopt.wholebody.config import BodyCapacity
from stepopt.wholebody.term import BodyFormulation, BodySymbols, BodyTerm

BODY_VERSION = 1
"""Bumped whenever the composed body expressions change for the same terms (invalidates compiled caches)."""


class BodyLayout:
    """The structure of the body block, without its expressions.

    Args:
        terms: The body terms, in order (their rows and residuals follow each other).
        cap: Body capacity.
        n_joints: Number of joint angles ``q_j``.
        robot_key: What fixes the robot's kinematics (model, frames, body spheres): joins the key.

    Raises:
        ValueError: two terms declare the same variable or parameter block.
    """

    def __init__(self, terms: Sequence[BodyTerm], cap: BodyCapacity, n_joints: int, robot_key: str) -> None:
        self.terms = tuple(terms)
        self.cap = cap
        self.n_joints = int(n_joints)
        self.robot_key = robot_key
        variables: dict[str, int] = {"qj": self.n_joints}
        params: dict[str, int] = {}
        for t in self.terms:
            for table, blocks, what in (
                (variables, t.variables(cap), "variable"),
                (params, t.parameters(cap), "parameter"),
            ):
                for name, size in blocks.items():
                    if name in table:
                        raise ValueError(
                            f"body term {t!r}: {what} block {name!r} already declared; prefix it with the term's name"
                        )
                    table[name] = int(size)
        self.variables = ParamLayout.of(variables)
        self.params = ParamLayout.of(params)
        self.nz = self.variables.size
        self.row_slices: list[slice] = []
        self.residual_slices: list[slice] = []
        r = e = 0
        for t in self.terms:
            m, k = t.n_rows(cap), t.n_residuals(cap)
            self.row_slices.append(slice(r, r + m))
            self.residual_slices.append(slice(e, e + k))
            r, e = r + m, e + k
        self.n_rows = r
        self.n_residuals = e

    @property
    def slices(self) -> dict[str, slice]:
        """Where each body variable block lies in ``z``."""
        return {name: slice(off, off + size) for name, off, size in self.variables.blocks}

    @property
    def key(self) -> str:
        """Digest of the body terms' keys, the capacity, the joints and the robot."""
        text = repr((BODY_VERSION, self.cap, self.n_joints, self.robot_key, tuple(t.key() for t in self.terms)))
        return hashlib.sha256(text.encode()).hexdigest()[:20]

    def formulation_slices(self, f: BodyFormulation) -> BodyFormulation:
        """``f`` with this layout's variable slices."""
        from dataclasses import replace

        return replace(f, slices=self.slices)

    def pack(
        self, f: BodyFormulation
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``(P_body, lbz, ubz, lb_rows, ub_rows)`` of the solve ``f``.

        Raises:
            ValueError: ``f`` has more boxes than the capacity, or a term gives a block of the wrong size.
        """
        if len(f.boxes) > self.cap.boxes:
            raise ValueError(f"{len(f.boxes)} boxes for {self.cap.boxes} body box slots")
        f = self.formulation_slices(f)
        values: dict[str, NDArray[np.float64]] = {}
        lbz, ubz = np.full(self.nz, -np.inf), np.full(self.nz, np.inf)
        lb, ub = np.empty(self.n_rows), np.empty(self.n_rows)
        for t, sl in zip(self.terms, self.row_slices, strict=True):
            values.update(t.values(f))
            lo, hi = t.row_bounds(f)
            lb[sl], ub[sl] = lo, hi
            t.variable_bounds(f, lbz, ubz)
        return self.params.pack(values), lbz, ubz, lb, ub

    def initial(self, f: BodyFormulation, q_joints: NDArray[np.float64]) -> NDArray[np.float64]:
        """A cold start of ``z``: the joint angles given, the terms' own variables at their initial values."""
        f = self.formulation_slices(f)
        z = np.zeros(self.nz)
        z[f.slices["qj"]] = q_joints
        for t in self.terms:
            t.initial(f, z)
        return z


def body_function(layout: BodyLayout, kinematics: SoleFrameKinematics) -> ca.Function:
    """``body(stance (3), link (3), z (nz), params) -> (rows, residuals)`` with the body placed by the sole
    of ``kinematics.reference``."""
    stance, link = ca.SX.sym("stance", 3), ca.SX.sym("link", 3)
    z, P = ca.SX.sym("z", layout.nz), ca.SX.sym("params", layout.params.size)
    variables = {name: z[off : off + size] for name, off, size in layout.variables.blocks}
    params = {name: P[off : off + size] for name, off, size in layout.params.blocks}
    qj = variables["qj"]
    b = BodySymbols(layout.cap, stance, link, qj, kinematics.at(qj), variables, params)
    rows: list[ca.SX] = []
    res: list[ca.SX] = []
    for t, rs, es in zip(layout.terms, layout.row_slices, layout.residual_slices, strict=True):
        for kind, expr, sl in (("rows", t.rows(b), rs), ("residuals", t.residuals(b), es)):
            m = sl.stop - sl.start
            if (0 if expr is None else expr.numel()) != m:
                got = 0 if expr is None else expr.numel()
                raise ValueError(f"body term {t!r} declares {m} {kind} but builds {got}")
            if expr is not None:
                (rows if kind == "rows" else res).append(expr)
    g = ca.vertcat(*rows) if rows else ca.SX(0, 1)
    r = ca.vertcat(*res) if res else ca.SX(0, 1)
    return ca.Function(
        f"stepopt_body_{kinematics.reference}",
        [stance, link, z, P],
        [g, r],
        ["stance", "link", "z", "params"],
        ["rows", "residuals"],
    )


@dataclass(frozen=True)
class WholeBodyPacked(Packed):
    """The numbers of one whole-body solve (:class:`~stepopt.nlp.problem.Packed` over ``x = (q, p, z)``).

    Attributes:
        reference: Foot of footprint ``A`` (which body function the solve uses).
    """

    reference: Side = "left"


class WholeBodyLayout:
    """The structure of a composed whole-body NLP: a footstep layout and a body layout.

    Args:
        steps: The footstep terms' layout (of one capacity).
        body: The body block's layout.
    """

    def __init__(self, steps: ProblemLayout, body: BodyLayout) -> None:
        self.steps = steps
        self.body = body
        self.cap: Capacity = steps.cap
        N = self.cap.steps
        self.nx = steps.nx + body.nz
        self.n_rows = steps.n_rows + body.n_rows
        self.n_step_params = steps.n_params
        self.n_params = steps.n_params + body.params.size + N

    @property
    def key(self) -> str:
        """Digest of both layouts' keys."""
        return hashlib.sha256(f"{self.steps.key}|{self.body.key}".encode()).hexdigest()[:20]

    def z_slice(self) -> slice:
        """Where ``z`` lies in ``x``."""
        return slice(self.steps.nx, self.nx)

    def body_rows(self) -> slice:
        """Where the body rows lie in ``g``."""
        return slice(self.steps.n_rows, self.n_rows)

    def pack(self, f: Formulation, b: BodyFormulation) -> WholeBodyPacked:
        """Parameters and bounds of the solve ``(f, b)``.

        Raises:
            ValueError: ``f`` is for another capacity, a term gives a block of the wrong size, or there
                are more boxes than box slots.
        """
        ps = self.steps.pack(f)
        Pb, lbz, ubz, lb, ub = self.body.pack(b)
        e = np.zeros(self.cap.steps)
        e[f.n - 1] = 1.0
        return WholeBodyPacked(
            np.concatenate([ps.P, Pb, e]),
            np.concatenate([ps.lbx, lbz]),
            np.concatenate([ps.ubx, ubz]),
            np.concatenate([ps.lbg, lb]),
            np.concatenate([ps.ubg, ub]),
            ps.n,
            b.reference,
        )


@dataclass
class WholeBodySymbolic:
    """The inlined whole-body NLP of one capacity and foot of ``A`` (for IPOPT): ``x``, ``P``, ``f``, ``g``, ``r``.

    ``x = (q, p, z, w)`` with ``w = (s_A, q_{n-1})`` six auxiliary variables tied to the final stance by
    linear rows ``w = (Σ_i e_i p_{i-1}, Σ_i e_i q_i)``, so that the body block (and its Hessian) depends
    on ``(w, z)`` only; ``g = (g_steps, g_body, w rows)``, ``r = (r_steps, r_body)``.
    :meth:`extend` and :meth:`strip` convert a solve's numbers of ``(q, p, z)``.
    """

    layout: WholeBodyLayout
    reference: Side
    x: ca.SX
    P: ca.SX
    f: ca.SX
    g: ca.SX
    r: ca.SX
    steps: SymbolicProblem

    N_AUX = 6

    def as_dict(self) -> dict[str, ca.SX]:
        """``{"x", "p", "f", "g"}`` for ``nlpsol``."""
        return {"x": self.x, "p": self.P, "f": self.f, "g": self.g}

    def auxiliary(self, packed: Packed, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """``w = (s_A, q_{n-1})`` of a point ``x = (q, p, z)``."""
        N, n = self.layout.cap.steps, packed.n
        stance = x[3 * N + 3 * (n - 2) : 3 * N + 3 * (n - 1)] if n >= 2 else packed.P[:3]
        return np.concatenate([stance, x[3 * (n - 1) : 3 * n]])

    def extend(self, packed: WholeBodyPacked, x0: NDArray[np.float64]) -> tuple[WholeBodyPacked, NDArray[np.float64]]:
        """The numbers and start of this problem from those of ``(q, p, z)``."""
        a = self.N_AUX
        inf = np.full(a, np.inf)
        return (
            WholeBodyPacked(
                packed.P,
                np.concatenate([packed.lbx, -inf]),
                np.concatenate([packed.ubx, inf]),
                np.concatenate([packed.lbg, np.zeros(a)]),
                np.concatenate([packed.ubg, np.zeros(a)]),
                packed.n,
                packed.reference,
            ),
            np.concatenate([x0, self.auxiliary(packed, x0)]),
        )

    def strip(self, v: NDArray[np.float64], rows: bool = False) -> NDArray[np.float64]:
        """``v`` (over ``x``, or over ``g`` with ``rows``) without the auxiliary part."""
        return np.asarray(v)[: (self.layout.n_rows if rows else self.layout.nx)]


def build_wholebody_problem(
    layout: WholeBodyLayout, step_terms: Sequence[Term], kinematics: SoleFrameKinematics
) -> WholeBodySymbolic:
    """Compose the whole-body NLP of ``layout`` with the body placed by ``kinematics.reference`` (pure)."""
    sp = build_problem(step_terms, layout.cap)
    N, nz = layout.cap.steps, layout.body.nz
    z = ca.SX.sym("z", nz)
    w = ca.SX.sym("w", WholeBodySymbolic.N_AUX)
    Pb = ca.SX.sym("P_body", layout.body.params.size)
    e = ca.SX.sym("final", N)
    q = ca.reshape(sp.x[: 3 * N], 3, N)
    p = ca.reshape(sp.x[3 * N :], 3, N)
    p0 = sp.P[layout.steps.shared.slice("p0")]
    ground = ca.horzcat(p0, p[:, : N - 1])  # p_{i-1} of every step i
    g_b, r_b = body_function(layout.body, kinematics)(w[:3], w[3:], z, Pb)
    x = ca.vertcat(sp.x, z, w)
    P = ca.vertcat(sp.P, Pb, e)
    g = ca.vertcat(sp.g, g_b, w - ca.vertcat(ca.mtimes(ground, e), ca.mtimes(q, e)))
    r = ca.vertcat(sp.r, r_b)
    return WholeBodySymbolic(layout, kinematics.reference, x, P, ca.sumsqr(r), g, r, sp)
