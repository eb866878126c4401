"""The whole-body NLP: the footstep chain plus the final posture, split by task level.

Decision variables ``x = (q, p, q_j, λ)``:

- ``q`` (3n) relative step parameters and ``p`` (3n) lifted footprint poses, exactly the
  variables and constraints of :func:`stepopt.planner.nlp.build_nlp` (reused as is);
- ``q_j`` the joint angles [rad] of the final posture; the free-flyer is not a variable:
  sole ``A`` lies on the last-but-one footprint ``p_A = ground[n-1] = (x_A, y_A, θ_A)``
  (``ground = (p_0, p_1, …, p_n)``) and every body point is ``oM_A · AM_f(q_j)``;
- ``λ ∈ [0, 1]`` the position of the CoM's nearest point on the segment between the soles.

Tasks by level (``q_n = (dx, dy, dθ)`` is the last footprint in the frame of ``A``):

1. hard: step bounds, joint limits (variable bounds), the chain and footprint
   collision / obstacle separations of the footstep NLP, and the other sole ``B`` lying on
   its footprint: ``AM_B(q_j) = (dx, dy, 0, Rz(dθ))``, written as the 6 equations
   ``p_B = (dx, dy, 0)``, ``R_B[2,0] = R_B[2,1] = 0``, ``R_B[1,0] cos dθ - R_B[0,0] sin dθ = 0``;
2. inequalities ``g_2(x) ≥ 0``:
   CoM:   ``ρ - sqrt(‖c_xy - λ (dx, dy)‖² + ε²) ≥ 0``, ``ρ = w_sole/2 - margin_com``: the CoM
          projection lies in a capsule of radius ρ around the segment between the sole
          centres, which lies inside the support polygon (convex hull of both soles) by at
          least ``margin_com``;
   boxes: ``smax_k(±(R_z(-ψ)(s - b))_i - h_i) - r_s - margin_box ≥ 0`` per sphere ``s`` and box
          (the largest face gap is a lower bound of the distance to the box);
   self:  ``(‖s_a - s_b‖² - R²) / (2R) ≥ 0``, ``R = r_a + r_b + margin_self``;
3. hand: ``e_3 = h(x) - t`` [m], ``h = oM_A · A p_gripper(q_j)``;
4. posture and steps: ``e_4 = (√w_post (q_j - q_ref), √w_step (q - q̄))``.

Parameters ``P = (P_footsteps, t (3), boxes (7 each: x, y, z, h_x, h_y, h_z, ψ), w_2* (n_2),
e_3* (3))``: the last two are the optimal residuals of the earlier cascade levels.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from stepopt.footsteps.step import Side
from stepopt.geometry.footprint import FootSize
from stepopt.geometry.obstacles import Box
from stepopt.geometry.se2 import transform_point
from stepopt.geometry.smooth import smooth_max_lower
from stepopt.planner.nlp import NlpLayout, build_nlp, pack_parameters
from stepopt.wholebody.body import SoleFrameKinematics
from stepopt.wholebody.config import WholeBodyConfig

COM_EPS = 1e-4  # [m] smoothing of the CoM distance (conservative: sqrt(d² + ε²) ≥ d)


@dataclass(frozen=True)
class WholeBodyLayout:
    """What fixes the NLP structure.

    Attributes:
        n: Number of steps (≥ 1).
        first: Foot that moves first.
        polygons: Vertex counts of the obstacles kept away from the footprints.
        n_boxes: Number of box obstacles kept away from the body spheres.
        hand: Gripper of the hand task.
    """

    n: int
    first: Side
    polygons: tuple[int, ...]
    n_boxes: int
    hand: Side

    @property
    def footsteps(self) -> NlpLayout:
        return NlpLayout(self.n, self.first, self.polygons)


@dataclass(frozen=True)
class Problem:
    """One NLP of a level: ``min f(x, P)`` s.t. ``lbg ≤ g(x, P) ≤ ubg``; ``x`` may carry slacks."""

    x: ca.SX
    p: ca.SX
    f: ca.SX
    g: ca.SX
    lbg: np.ndarray
    ubg: np.ndarray
    n_slack: int = 0

    def as_dict(self) -> dict:
        return {"x": self.x, "p": self.p, "f": self.f, "g": self.g}


@dataclass
class WholeBodyNlp:
    """The symbolic blocks of one layout (see the module docstring)."""

    layout: WholeBodyLayout
    x: ca.SX
    p: ca.SX
    g1: ca.SX
    lbg1: np.ndarray
    ubg1: np.ndarray
    g2: ca.SX
    e3: ca.SX
    e_post: ca.SX
    e_step: ca.SX
    n_fs_params: int
    n_joints: int
    outputs: ca.Function  # x -> (hand world [3], com world [3], g2, e3) for reporting, with P

    @property
    def n2(self) -> int:
        return int(self.g2.numel())

    @property
    def nx(self) -> int:
        return int(self.x.numel())

    def slices(self) -> dict[str, slice]:
        """Slices of ``x``: ``q``, ``p``, ``qj``, ``lam``."""
        n, nj = self.layout.n, self.n_joints
        return {"q": slice(0, 3 * n), "p": slice(3 * n, 6 * n), "qj": slice(6 * n, 6 * n + nj),
                "lam": slice(6 * n + nj, 6 * n + nj + 1)}

    def _p_offsets(self) -> tuple[int, int, int]:
        o_w2 = self.n_fs_params + 3 + 7 * self.layout.n_boxes
        return o_w2, o_w2 + self.n2, o_w2 + self.n2 + 3

    def weighted(self, config: WholeBodyConfig) -> Problem:
        """Weighted sum: ``min w_h ‖e_3‖² + ‖e_4‖²`` s.t. levels 1 and 2 as hard constraints."""
        w = config.weights
        f = w.hand * ca.sumsqr(self.e3) + w.posture * ca.sumsqr(self.e_post) + w.step * ca.sumsqr(self.e_step)
        g = ca.vertcat(self.g1, self.g2)
        return Problem(self.x, self.p, f, g, np.concatenate([self.lbg1, np.zeros(self.n2)]),
                       np.concatenate([self.ubg1, np.full(self.n2, np.inf)]))

    def level(self, k: int, config: WholeBodyConfig) -> Problem:
        """Level ``k`` ∈ {2, 3, 4} of the strict cascade.

        - 2: ``min ‖w‖² + 1e-6 ‖e_4‖²`` s.t. level 1, ``g_2(x) + w ≥ 0``, ``w ≥ 0`` (slacks appended to ``x``);
        - 3: ``min ‖e_3‖² + 1e-6 ‖e_post‖²`` s.t. level 1, ``g_2(x) ≥ -w_2* - δ``
          (the tiny posture term only regularises the null space);
        - 4: ``min ‖e_4‖²`` s.t. level 1, ``g_2 ≥ -w_2* - δ``, ``|e_3(x) - e_3*| ≤ δ``.
        """
        w = config.weights
        o_w2, o_e3, _ = self._p_offsets()
        w2s = self.p[o_w2: o_w2 + self.n2]
        e3s = self.p[o_e3: o_e3 + 3]
        d = config.cascade_tolerance
        inf2 = np.full(self.n2, np.inf)
        if k == 2:
            s = ca.SX.sym("w2", self.n2)
            g = ca.vertcat(self.g1, self.g2 + s)
            reg = 1e-6 * (ca.sumsqr(self.e_post) + ca.sumsqr(self.e_step))
            return Problem(ca.vertcat(self.x, s), self.p, ca.sumsqr(s) + reg, g,
                           np.concatenate([self.lbg1, np.zeros(self.n2)]),
                           np.concatenate([self.ubg1, inf2]), n_slack=self.n2)
        keep2 = self.g2 + w2s + d
        if k == 3:
            f = ca.sumsqr(self.e3) + 1e-6 * ca.sumsqr(self.e_post)
            return Problem(self.x, self.p, f, ca.vertcat(self.g1, keep2),
                           np.concatenate([self.lbg1, np.zeros(self.n2)]),
                           np.concatenate([self.ubg1, inf2]))
        if k == 4:
            f = w.posture * ca.sumsqr(self.e_post) + w.step * ca.sumsqr(self.e_step)
            g = ca.vertcat(self.g1, keep2, self.e3 - e3s)
            return Problem(self.x, self.p, f, g,
                           np.concatenate([self.lbg1, np.zeros(self.n2), np.full(3, -d)]),
                           np.concatenate([self.ubg1, inf2, np.full(3, d)]))
        raise ValueError(f"cascade levels are 2, 3 and 4, got {k}")

    def pack(self, fs_params: np.ndarray, target: np.ndarray, boxes: list[Box],
             w2_star: np.ndarray | None = None, e3_star: np.ndarray | None = None) -> np.ndarray:
        """Parameter vector ``P`` (see the module docstring)."""
        parts = [np.asarray(fs_params, float), np.asarray(target, float)]
        for b in boxes:
            parts.append(np.array([b.x, b.y, b.z, 0.5 * b.sx, 0.5 * b.sy, 0.5 * b.sz, b.yaw]))
        parts.append(np.zeros(self.n2) if w2_star is None else np.asarray(w2_star, float))
        parts.append(np.zeros(3) if e3_star is None else np.asarray(e3_star, float))
        out = np.concatenate(parts)
        assert out.size == self.p.numel()
        return out


def footstep_parameters(layout: WholeBodyLayout, p0: np.ndarray, polygons: list[tuple[np.ndarray, float]]
                        ) -> np.ndarray:
    """The footstep NLP's parameters (its stance goal is unused: the hand task replaces it)."""
    return pack_parameters(layout.footsteps, p0, np.zeros(3), polygons, [], [])


def build_wholebody_nlp(layout: WholeBodyLayout, foot: FootSize, config: WholeBodyConfig,
                        body: SoleFrameKinematics, q_ref: np.ndarray) -> WholeBodyNlp:
    """Build the symbolic blocks of ``layout`` (pure; the caller caches it).

    Args:
        body: Kinematics in the frame of the sole of the last-but-one footprint's foot.
        q_ref: Reference (half-sitting) joint angles [rad].
    """
    n = layout.n
    fcfg = config.footsteps
    fs = build_nlp(layout.footsteps, foot, fcfg)
    fs_x, fs_p, fs_g = fs.x, fs.p, fs.g  # SX: the whole-body NLP extends the footstep NLP's graph
    nj = int(q_ref.size)
    q = fs_x[: 3 * n]
    pw = fs_x[3 * n:]
    qj = ca.SX.sym("q_joints", nj)
    lam = ca.SX.sym("lambda", 1)
    x = ca.vertcat(fs_x, qj, lam)
    target = ca.SX.sym("target", 3)
    boxes = ca.SX.sym("boxes", 7 * layout.n_boxes)
    n_box_spheres = len(config.box_spheres)
    n2 = 1 + n_box_spheres * layout.n_boxes + len(config.self_pairs)
    w2s = ca.SX.sym("w2_star", n2)
    e3s = ca.SX.sym("e3_star", 3)
    P = ca.vertcat(fs_p, target, boxes, w2s, e3s)

    p0 = fs_p[0:3]
    poses = [pw[3 * i: 3 * i + 3] for i in range(n)]
    ground = [p0] + poses
    A = ground[n - 1]
    qn = q[3 * n - 3: 3 * n]
    p_o, R_o, p_l, p_r, com, S = body.fn(qj)

    # Level 1: the other sole on its footprint.
    g_sole = ca.vertcat(p_o[0] - qn[0], p_o[1] - qn[1], p_o[2], R_o[2, 0], R_o[2, 1],
                        R_o[1, 0] * ca.cos(qn[2]) - R_o[0, 0] * ca.sin(qn[2]))
    g1 = ca.vertcat(fs_g, g_sole)
    lbg1 = np.concatenate([fs.lbg, np.zeros(6)])
    ubg1 = np.concatenate([fs.ubg, np.zeros(6)])

    # Level 2.
    m = config.margins
    rho = 0.5 * foot.width - m.com
    g2 = [rho - ca.sqrt((com[0] - lam * qn[0]) ** 2 + (com[1] - lam * qn[1]) ** 2 + COM_EPS ** 2)]
    idx = {name: i for i, name in enumerate(body.sphere_names)}
    k = fcfg.smooth_k
    for b in range(layout.n_boxes):
        bx, by, bz, hx, hy, hz, yaw = (boxes[7 * b + i] for i in range(7))
        c, s = ca.cos(yaw), ca.sin(yaw)
        for name in config.box_spheres:
            sph = config.sphere(name)
            wpt = transform_point(A, S[:, idx[name]])
            dx, dy = wpt[0] - bx, wpt[1] - by
            lx, ly, lz = c * dx + s * dy, -s * dx + c * dy, wpt[2] - bz
            gaps = [lx - hx, -lx - hx, ly - hy, -ly - hy, lz - hz, -lz - hz]
            g2.append(smooth_max_lower(gaps, k) - sph.radius - m.box)
    for a, b in config.self_pairs:
        R = config.sphere(a).radius + config.sphere(b).radius + m.self
        d = S[:, idx[a]] - S[:, idx[b]]
        g2.append((ca.sumsqr(d) - R * R) / (2.0 * R))
    g2v = ca.vertcat(*g2)
    assert g2v.numel() == n2

    # Level 3: the hand.
    grip = p_r if layout.hand == "right" else p_l
    hand = transform_point(A, grip)
    e3 = hand - target
    # Level 4.
    e_post = qj - ca.DM(q_ref)
    nominal = ca.vertcat(*[ca.DM([0.0, fcfg.bounds.width_nominal * (1 if sd == "left" else -1), 0.0])
                           for sd in layout.footsteps.sides()])
    e_step = q - nominal
    com_w = transform_point(A, com)
    outputs = ca.Function("wholebody_outputs", [x, P], [hand, com_w, g2v, e3],
                          ["x", "p"], ["hand", "com", "g2", "e3"])
    return WholeBodyNlp(layout, x, P, g1, lbg1, ubg1, g2v, e3, e_post, e_step,
                        int(fs_p.numel()), nj, outputs)
