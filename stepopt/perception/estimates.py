"""Object estimates from their 3-D points: the ball's centre and the bar's axis, with uncertainty and status.

**Ball** (radius ``r`` known). Two estimators of the centre ``c`` from the
visible cap's points ``p_i`` (camera frame):

- ``"centroid"``: image-uniform samples of a sphere's visible cap have their
  mean ``2r/3`` in front of the centre (orthographic limit), so
  ``c = p̄ + (2r/3) p̄/|p̄|`` (pushed away from the camera along the ray). A
  refinement then makes the correction exact for the pixels actually seen:
  with ``s_i(c)`` the first intersection of pixel ``i``'s ray with the sphere
  ``(c, r)`` (or the ray's point nearest ``c`` when it misses),
  ``c ← c + p̄ - mean(s_i(c))``, a few times. It never needs ``σ_Z ≪ r``.
- ``"sphere_fit"``: robust known-radius least squares,
  ``min_c Σ ρ(|p_i - c| - r)`` with a soft-L1 ``ρ`` (``scipy.optimize.least_squares``),
  started from the centroid estimate. Unstable once the per-point depth noise
  nears ``r``.

**Bar** (a cylinder of radius ``r`` lying on the floor). PCA of the inlier
points (world frame) gives the axis direction ``a``, projected on the ground.
The points are cut into segments along ``a``. The visible half of a cylinder,
sampled uniformly across the image, has its centroid ``π r / 4`` off the axis
towards the camera, in the plane normal to ``a``: a segment's axis point is
``p̄ - (π r / 4) u`` with ``u`` the unit component of ``(camera - p̄)`` normal to
``a``, refined like the ball's (with ``s_i`` the first intersection of point
``i``'s ray with the current cylinder, the axis moves normal to ``a`` by
``p̄ - mean(s_i)``). The bar lies on the floor, so its axis height is known:
sliding a segment's point along the camera's ray to ``z = r`` removes the
stereo depth's error (the point then rests on the pixels and the camera pose);
the default fuses the two along the ray by their variances
(:func:`estimate_bar`), and the free height is kept as a self-check. The axis
line is fitted through the segments' points: a point, the yaw (in
``(-π/2, π/2]``, a bar has no direction), and the visible extent along it.

Both centroid corrections take the object's lateral position (across the
viewing ray) from the mean of its pixels: the pixel set must be symmetric
about the object (whole bands, a whole ball), which the colour masks are.

**Uncertainty.** A disparity error ``δd`` moves a point along its ray by
``δZ = Z² δd / (fx B)``. Its random part (``disparity_noise`` per point)
averages over the ``N`` points; its bias (``disparity_bias``, SGBM on thin
objects) does not; SGBM's errors are correlated over about a block, so ``N``
points count as ``N / correlated_pixels``. The extrinsic's uncertainty adds ``σ_t`` and
``range · σ_θ``. The ball gets a 3x3 covariance (depth along the viewing ray,
pixel noise across it); the bar a standard deviation of its perpendicular
offset and of its yaw: from the depth errors for a free fit (the depth bias
differs between the near and the far end), from the pixel noise and the camera
pose on the floor (a camera tilt ``δ`` moves a ground point by
``range · δ / sin(elevation)``).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray
from scipy.optimize import least_squares

from stepopt.geometry.obstacles import Bar
from stepopt.perception.camera_model import StereoRig
from stepopt.perception.errors import PerceptionError


class Status(enum.Enum):
    """Whether an object was measured in a frame."""

    SEEN = "seen"  # measured in this frame
    LOST = "lost"  # expected in view, but not found (or too few 3-D points)
    NOT_IN_VIEW = "not_in_view"  # where it is expected is outside the image


@dataclass(frozen=True)
class UncertaintyParams:
    """Error model of the stereo points.

    Attributes:
        disparity_noise: Random disparity error per point [px] (SGBM on textured surfaces: about 0.2).
        disparity_bias: Disparity bias that averaging does not remove [px] (0.08 matches the largest bar
            errors of the benchmark at 1-2 m, 640x480; see docs/perception.md).
        pixel_noise: Random image position error per point [px].
        correlated_pixels: SGBM's errors are correlated over about a block: ``N`` points average like
            ``N / correlated_pixels`` independent ones (at least one).
        position_floor: Error of every position estimate that no averaging removes [m] (mask edges,
            tessellation of the rendered surfaces; the ball's benchmark errors at grasp range).
    """

    disparity_noise: float = 0.25
    disparity_bias: float = 0.08
    pixel_noise: float = 0.5
    correlated_pixels: float = 25.0
    position_floor: float = 0.0015

    def __post_init__(self) -> None:
        for name in ("disparity_noise", "disparity_bias", "pixel_noise"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise PerceptionError(f"uncertainty.{name} = {v} must be a finite number >= 0 [px]")
        if not (math.isfinite(self.position_floor) and self.position_floor >= 0.0):
            raise PerceptionError(f"uncertainty.position_floor = {self.position_floor} must be >= 0 [m]")
        if not (math.isfinite(self.correlated_pixels) and self.correlated_pixels >= 1.0):
            raise PerceptionError(f"uncertainty.correlated_pixels = {self.correlated_pixels} must be >= 1")

    def independent(self, n: int) -> float:
        """Effective number of independent points among ``n``: ``max(n / correlated_pixels, 1)``."""
        return max(n / self.correlated_pixels, 1.0)


@dataclass(frozen=True)
class ExtrinsicSigma:
    """Standard deviations of the camera pose: ``translation`` [m], ``rotation`` [rad]."""

    translation: float = 0.0
    rotation: float = 0.0


@dataclass(frozen=True)
class BallEstimate:
    """The ball in one frame.

    Attributes:
        status: :class:`Status`.
        stamp: Time of the frame [s].
        centre: World position of the centre [m] (``None`` unless seen).
        covariance: Its 3x3 covariance [m²] (``None`` unless seen).
        points: Inlier 3-D points used.
        range: Distance camera to centre [m] (``None`` unless seen).
    """

    status: Status
    stamp: float
    centre: NDArray[np.float64] | None = None
    covariance: NDArray[np.float64] | None = None
    points: int = 0
    range: float | None = None

    @property
    def sigma(self) -> float:
        """Largest standard deviation of the centre [m] (``inf`` unless seen)."""
        if self.covariance is None:
            return math.inf
        return float(math.sqrt(max(np.linalg.eigvalsh(self.covariance).max(), 0.0)))

    def to_json(self) -> dict[str, Any]:
        """Plain JSON: ``{"status", "stamp", "centre", "covariance", "points", "range"}`` (``null`` unless seen)."""
        return {
            "status": self.status.value,
            "stamp": float(self.stamp),
            "centre": None if self.centre is None else [float(v) for v in self.centre],
            "covariance": None if self.covariance is None else np.asarray(self.covariance, float).tolist(),
            "points": int(self.points),
            "range": None if self.range is None else float(self.range),
        }

    @classmethod
    def from_json(cls, obj: Any, where: str = "ball") -> BallEstimate:
        """Parse :meth:`to_json`'s form.

        Raises:
            PerceptionError: a field is missing or malformed (named), or a seen estimate has no finite centre.
        """
        d = _obj(obj, where)
        status, stamp = _status(d, where), _finite(d, "stamp", where)
        if status is not Status.SEEN:
            return cls(status, stamp)
        centre = _vector(d.get("centre"), 3, f"{where}.centre")
        cov = np.asarray(_vector(d.get("covariance"), 9, f"{where}.covariance", flat=True)).reshape(3, 3)
        return cls(status, stamp, centre, cov, int(d.get("points", 0)), _finite(d, "range", where))


@dataclass(frozen=True)
class BarEstimate:
    """The bar's axis on the ground in one frame.

    Attributes:
        status: :class:`Status`.
        stamp: Time of the frame [s].
        point: A point of the axis, the middle of its visible part, on the ground ``(x, y)`` [m].
        yaw: Direction of the axis [rad], in ``(-π/2, π/2]``.
        height: Height of the fitted axis above the ground [m] (should be the bar's radius).
        extent: Visible part along the axis, ``(s_min, s_max)`` from ``point`` [m].
        sigma_offset: Standard deviation of the axis' offset normal to itself [m].
        sigma_yaw: Standard deviation of ``yaw`` [rad].
        points: Inlier 3-D points used.
        range: Distance camera to ``point`` (at the axis height) [m].
    """

    status: Status
    stamp: float
    point: NDArray[np.float64] | None = None
    yaw: float | None = None
    height: float | None = None
    extent: tuple[float, float] | None = None
    sigma_offset: float = math.inf
    sigma_yaw: float = math.inf
    points: int = 0
    range: float | None = None

    @property
    def direction(self) -> NDArray[np.float64]:
        """Unit vector along the axis on the ground."""
        if self.yaw is None:
            raise PerceptionError("bar estimate: no axis (the bar was not seen)")
        return np.array([math.cos(self.yaw), math.sin(self.yaw)])

    @property
    def normal(self) -> NDArray[np.float64]:
        """Unit normal of the axis on the ground (direction turned by +90°)."""
        d = self.direction
        return np.array([-d[1], d[0]])

    def offset_of(self, p: NDArray[np.float64]) -> float:
        """Signed distance of the ground point ``p`` to the axis, along :attr:`normal` [m]."""
        if self.point is None:
            raise PerceptionError("bar estimate: no axis (the bar was not seen)")
        return float((np.asarray(p, dtype=float)[:2] - self.point) @ self.normal)

    def apply_to(self, bar: Bar) -> Bar:
        """``bar`` moved so that its axis lies on this estimate's line (same length and radius).

        The perceived line fixes the axis' offset and yaw; the position along it (which the
        camera may not see, the ends being out of view) is the prior's midpoint projected on it.
        The bar's direction is kept (the one of ``±`` the perceived axis nearest to the prior's).
        """
        if self.point is None or self.yaw is None:
            raise PerceptionError("bar estimate: cannot move a bar with an estimate that was not seen")
        x, y, yaw0 = bar.pose
        d = self.direction
        if d @ np.array([math.cos(yaw0), math.sin(yaw0)]) < 0.0:
            d = -d
        m = self.point + ((np.array([x, y]) - self.point) @ d) * d
        h = 0.5 * bar.length * d
        return Bar(float(m[0] - h[0]), float(m[1] - h[1]), float(m[0] + h[0]), float(m[1] + h[1]), bar.radius)

    def to_json(self) -> dict[str, Any]:
        """Plain JSON: ``{"status", "stamp", "point", "yaw", "height", "extent", "sigma_offset", "sigma_yaw",
        "points", "range"}`` (``null`` unless seen)."""
        seen = self.status is Status.SEEN and self.point is not None
        return {
            "status": self.status.value,
            "stamp": float(self.stamp),
            "point": [float(v) for v in self.point] if seen else None,  # type: ignore[union-attr]
            "yaw": float(self.yaw) if seen and self.yaw is not None else None,
            "height": float(self.height) if seen and self.height is not None else None,
            "extent": [float(v) for v in self.extent] if seen and self.extent is not None else None,
            "sigma_offset": float(self.sigma_offset) if seen else None,
            "sigma_yaw": float(self.sigma_yaw) if seen else None,
            "points": int(self.points),
            "range": float(self.range) if seen and self.range is not None else None,
        }

    @classmethod
    def from_json(cls, obj: Any, where: str = "bar") -> BarEstimate:
        """Parse :meth:`to_json`'s form.

        Raises:
            PerceptionError: a field is missing or malformed (named), or a seen estimate has no finite axis.
        """
        d = _obj(obj, where)
        status, stamp = _status(d, where), _finite(d, "stamp", where)
        if status is not Status.SEEN:
            return cls(status, stamp)
        point = _vector(d.get("point"), 2, f"{where}.point")
        extent = _vector(d.get("extent"), 2, f"{where}.extent")
        return cls(
            status,
            stamp,
            point,
            _finite(d, "yaw", where),
            _finite(d, "height", where),
            (float(extent[0]), float(extent[1])),
            _finite(d, "sigma_offset", where),
            _finite(d, "sigma_yaw", where),
            int(d.get("points", 0)),
            _finite(d, "range", where),
        )


def _obj(obj: Any, where: str) -> dict[str, Any]:
    if not isinstance(obj, dict):
        raise PerceptionError(f"{where}: expected an object, got {type(obj).__name__}")
    return obj


def _status(d: dict[str, Any], where: str) -> Status:
    try:
        return Status(d.get("status"))
    except ValueError:
        raise PerceptionError(
            f"{where}.status: {d.get('status')!r} is not one of {[s.value for s in Status]}"
        ) from None


def _finite(d: dict[str, Any], key: str, where: str) -> float:
    v = d.get(key)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise PerceptionError(f"{where}.{key}: expected a finite number, got {v!r}")
    return float(v)


def _vector(v: Any, n: int, where: str, flat: bool = False) -> NDArray[np.float64]:
    """``n`` finite numbers from a JSON list (``flat``: nested lists, e.g. a 3x3 matrix, flattened)."""
    items = v
    if flat and isinstance(v, list):
        items = [e for row in v for e in (row if isinstance(row, list) else [row])]
    if (
        not isinstance(items, list)
        or len(items) != n
        or not all(isinstance(e, (int, float)) and not isinstance(e, bool) and math.isfinite(e) for e in items)
    ):
        raise PerceptionError(f"{where}: expected {n} finite numbers, got {v!r}")
    return np.array(items, dtype=float)


def _check_points(P: NDArray[np.float64], what: str) -> NDArray[np.float64]:
    P = np.asarray(P, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3 or len(P) < 3 or not np.all(np.isfinite(P)):
        raise PerceptionError(f"{what}: need at least 3 finite points as an (N, 3) array, got {P.shape}")
    return P


def _ray_sphere(D: NDArray[np.float64], c: NDArray[np.float64], r: float) -> NDArray[np.float64]:
    """First intersections of the rays ``t D_i`` (from the origin) with the sphere ``(c, r)``; the ray's point
    nearest ``c`` where a ray misses."""
    Dn = D / np.linalg.norm(D, axis=1, keepdims=True)
    b = Dn @ c
    disc = b * b - (c @ c - r * r)
    t = np.where(disc >= 0.0, b - np.sqrt(np.maximum(disc, 0.0)), b)
    return Dn * t[:, None]


def _ray_cylinder(
    D: NDArray[np.float64], o: NDArray[np.float64], x0: NDArray[np.float64], a: NDArray[np.float64], r: float
) -> NDArray[np.float64]:
    """First intersections of the rays ``o + t D_i`` with the infinite cylinder (axis ``x0 + s a``, radius ``r``);
    the ray's point nearest the axis where a ray misses."""
    w = o - x0
    Dp = D - np.outer(D @ a, a)
    wp = w - (w @ a) * a
    A = np.einsum("ij,ij->i", Dp, Dp)
    b = Dp @ wp
    disc = b * b - A * (wp @ wp - r * r)
    t = np.where(disc >= 0.0, (-b - np.sqrt(np.maximum(disc, 0.0))) / A, -b / A)
    return o + D * t[:, None]


def ball_centre_centroid(P: NDArray[np.float64], radius: float, refine: int = 5) -> NDArray[np.float64]:
    """Ball centre [m] (camera frame) from the visible cap's points ``P`` (module docstring, ``"centroid"``).

    ``c₀ = p̄ + (2r/3) p̄/|p̄|``, then ``refine`` times ``c ← c + p̄ - mean(s_i(c))``.
    """
    P = _check_points(P, "ball centroid")
    pbar = P.mean(axis=0)
    c = pbar + (2.0 * radius / 3.0) * pbar / np.linalg.norm(pbar)
    for _ in range(refine):
        c = c + pbar - _ray_sphere(P, c, radius).mean(axis=0)
    return c


def ball_centre_sphere_fit(
    P: NDArray[np.float64], radius: float, f_scale: float = 0.005, max_points: int = 400
) -> NDArray[np.float64]:
    """Ball centre [m] by robust known-radius least squares ``min Σ ρ(|p_i - c| - r)`` (soft L1, scale [m]).

    Started from the centroid estimate; at most ``max_points`` points (evenly subsampled) enter the fit.
    A fit that ends more than ``radius`` from its start (noise of the order of the radius: far away) is
    not trusted and the centroid estimate is returned.
    """
    P = _check_points(P, "ball sphere fit")
    c0 = ball_centre_centroid(P, radius)
    Q = P[:: max(int(np.ceil(len(P) / max_points)), 1)]

    def res(c: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.linalg.norm(Q - c, axis=1) - radius

    def jac(c: NDArray[np.float64]) -> NDArray[np.float64]:
        d = c - Q
        return d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)

    sol = least_squares(res, c0, jac=jac, loss="soft_l1", f_scale=f_scale)
    c = np.asarray(sol.x, dtype=float)
    return c if sol.success and float(np.linalg.norm(c - c0)) <= radius else c0


def ball_covariance_camera(
    centre: NDArray[np.float64],
    n: int,
    rig: StereoRig,
    unc: UncertaintyParams,
    sigma: ExtrinsicSigma = ExtrinsicSigma(),
) -> NDArray[np.float64]:
    """3x3 covariance [m²] of a ball centre estimated from ``n`` points (camera frame; module docstring)."""
    Z, f, B = float(centre[2]), rig.camera.fx, rig.baseline
    rng = float(np.linalg.norm(centre))
    m = unc.independent(n)
    s_ray2 = (Z * Z * unc.disparity_noise / (f * B)) ** 2 / m + (Z * Z * unc.disparity_bias / (f * B)) ** 2
    s_lat2 = (Z * unc.pixel_noise / f) ** 2 / m
    e = centre / rng
    C = s_lat2 * (np.eye(3) - np.outer(e, e)) + s_ray2 * np.outer(e, e)
    return C + (sigma.translation**2 + (rng * sigma.rotation) ** 2 + unc.position_floor**2) * np.eye(3)


def estimate_ball(
    P_cam: NDArray[np.float64],
    T_world_cam: pin.SE3,
    radius: float,
    rig: StereoRig,
    unc: UncertaintyParams,
    stamp: float,
    method: str = "centroid",
    sigma: ExtrinsicSigma = ExtrinsicSigma(),
) -> BallEstimate:
    """A seen :class:`BallEstimate` from the inlier points ``P_cam`` (camera frame) [m].

    Raises:
        PerceptionError: unknown ``method`` (``"centroid"`` or ``"sphere_fit"``) or too few points.
    """
    if method == "centroid":
        c = ball_centre_centroid(P_cam, radius)
    elif method == "sphere_fit":
        c = ball_centre_sphere_fit(P_cam, radius)
    else:
        raise PerceptionError(f"ball estimator {method!r} must be 'centroid' or 'sphere_fit'")
    C = ball_covariance_camera(c, len(P_cam), rig, unc, sigma)
    R = T_world_cam.rotation
    return BallEstimate(Status.SEEN, stamp, T_world_cam.act(c), R @ C @ R.T, len(P_cam), float(np.linalg.norm(c)))


def _canonical_yaw(yaw: float) -> float:
    """``yaw`` modulo π, in ``(-π/2, π/2]``."""
    y = math.remainder(yaw, math.pi)
    return math.pi / 2 if y <= -math.pi / 2 else y


def _axis_point(
    P: NDArray[np.float64], c: NDArray[np.float64], a: NDArray[np.float64], radius: float, refine: int
) -> NDArray[np.float64]:
    """Point of a cylinder's axis (direction ``a``) from its visible surface points ``P`` seen from ``c``.

    ``p̄ - (π r / 4) u`` (``u`` the unit component of ``c - p̄`` normal to ``a``), then ``refine`` times
    ``x ← x + Π_a⊥ (p̄ - mean(s_i(x)))`` with ``s_i`` the first hit of point ``i``'s ray on the cylinder.
    """
    pbar = P.mean(axis=0)
    w = c - pbar
    u = w - (w @ a) * a
    x = pbar - (math.pi * radius / 4.0) * u / np.linalg.norm(u)
    for _ in range(refine):
        shift = pbar - _ray_cylinder(P - c, c, x, a, radius).mean(axis=0)
        x = x + shift - (shift @ a) * a
    return x


def _to_height(x: NDArray[np.float64], c: NDArray[np.float64], height: float) -> NDArray[np.float64]:
    """``x`` moved along the camera's ray through it (``c → x``) to the height ``z = height``."""
    u = x - c
    if abs(u[2]) < 1e-6 * np.linalg.norm(u):
        return x
    return x + ((height - x[2]) / u[2]) * u


def _horizontal_direction(Q: NDArray[np.float64], w: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """Principal direction of the ground coordinates of the centred points ``Q`` (PCA), yaw in ``(-π/2, π/2]``."""
    M = Q[:, :2] if w is None else Q[:, :2] * np.sqrt(w)[:, None]
    _, _, Vt = np.linalg.svd(M, full_matrices=False)
    d2 = Vt[0] / np.linalg.norm(Vt[0])
    if _canonical_yaw(math.atan2(d2[1], d2[0])) != math.atan2(d2[1], d2[0]):
        d2 = -d2
    return d2


BAR_FITS = ("fused", "stereo", "floor")
"""How :func:`estimate_bar` places the axis along the viewing rays."""


def estimate_bar(
    P_world: NDArray[np.float64],
    T_world_cam: pin.SE3,
    radius: float,
    rig: StereoRig,
    unc: UncertaintyParams,
    stamp: float,
    sigma: ExtrinsicSigma = ExtrinsicSigma(),
    fit: str = "fused",
    axis_height: float | None = None,
    refine: int = 3,
    segment_length: float = 0.15,
    min_segment_points: int = 10,
) -> BarEstimate:
    """A seen :class:`BarEstimate` from the inlier points ``P_world`` [m] (module docstring).

    The points are cut into segments of about ``segment_length`` along the PCA direction; each gives a point
    ``x_f`` of the axis from stereo (:func:`_axis_point`). The bar lies on the floor, so its axis height ``h``
    is known too: sliding ``x_f`` along the camera's ray ``u`` to ``z = h`` gives ``x_c``, which does not
    depend on the stereo depth (its error comes from the camera pose instead). ``fit`` chooses:

    - ``"stereo"``: ``x_f`` (the paper's point-cloud estimate; error ∝ range², from the disparity);
    - ``"floor"``: ``x_c``;
    - ``"fused"``: their inverse-variance mean along ``u``, ``x = x_f + w (x_c - x_f)`` with
      ``w = σ_f² / (σ_f² + σ_c²)``, ``σ_f`` the stereo depth's error along the ray and
      ``σ_c = sqrt(σ_t² + (range σ_θ)²) / |u_z|`` the floor constraint's (the camera pose's).

    The axis line is fitted through the segments' points, weighted by their inverse variance (PCA again).

    Args:
        P_world: Inlier points of the bar, world frame (z up, ground at z = 0) [m].
        T_world_cam: World pose of the camera's optical frame.
        radius: Bar radius [m].
        rig: The stereo rig (for the error model).
        unc: Error model of the points.
        stamp: Time of the frame [s].
        sigma: Uncertainty of the camera pose.
        fit: ``"fused"``, ``"stereo"`` or ``"floor"``.
        axis_height: Height of the axis [m] (default: ``radius``, the bar lies on the floor).
        refine: Iterations making the ``π r / 4`` correction exact for the pixels seen.
        segment_length: Length of the segments [m].
        min_segment_points: Segments with fewer points are dropped.

    Raises:
        PerceptionError: an unknown ``fit`` or too few points.
    """
    if fit not in BAR_FITS:
        raise PerceptionError(f"bar fit {fit!r} must be one of {BAR_FITS}")
    P = _check_points(P_world, "bar axis")
    h = radius if axis_height is None else axis_height
    c, z_cam = T_world_cam.translation, T_world_cam.rotation[:, 2]
    fB, f = rig.camera.fx * rig.baseline, rig.camera.fx
    pbar = P.mean(axis=0)
    d2 = _horizontal_direction(P - pbar)
    a = np.array([d2[0], d2[1], 0.0])
    s = (P - pbar) @ a
    s0, s1 = float(s.min()), float(s.max())
    k = int(np.clip(round((s1 - s0) / segment_length), 1, 16))
    seg = np.minimum(((s - s0) / max(s1 - s0, 1e-9) * k).astype(int), k - 1)
    groups = [seg == j for j in range(k) if int((seg == j).sum()) >= min_segment_points] or [np.ones(len(P), bool)]
    X, var, heights, counts, bias_shift = [], [], [], [], []
    for sel in groups:
        n_j = int(sel.sum())
        xf = _axis_point(P[sel], c, a, radius, refine)
        dp = xf - c
        rng_j = float(np.linalg.norm(dp))
        u = dp / rng_j
        Z = max(float(dp @ z_cam), 1e-6)
        m_j = unc.independent(n_j)
        # Stereo: a disparity error δd moves the point along its ray by δZ range/Z, δZ = Z² δd / (fx B).
        s_f2 = (rng_j / Z * Z * Z / fB) ** 2 * (unc.disparity_bias**2 + unc.disparity_noise**2 / m_j)
        uz = abs(float(u[2]))
        s_c2 = (sigma.translation**2 + (rng_j * sigma.rotation) ** 2) / max(uz * uz, 1e-6)
        if fit == "stereo" or uz < 1e-3:
            w = 0.0
        elif fit == "floor" or s_f2 + s_c2 == 0.0:
            w = 1.0
        else:
            w = s_f2 / (s_f2 + s_c2)
        x = xf + w * ((h - xf[2]) / u[2]) * u if uz >= 1e-3 else xf
        X.append(x)
        var.append((1.0 - w) ** 2 * s_f2 + w * w * s_c2)
        heights.append(float(xf[2]))
        counts.append(float(n_j))
        # ground-normal shift of this segment by the disparity bias, as far as stereo is trusted
        bias_shift.append((1.0 - w) * (rng_j / Z * Z * Z / fB) * unc.disparity_bias * float(np.hypot(u[0], u[1])))
    Xa, wts = np.array(X), 1.0 / (np.array(var) + 1e-8)
    centre = (Xa * wts[:, None]).sum(axis=0) / wts.sum()
    if len(Xa) >= 2:
        d2 = _horizontal_direction(Xa - centre, wts)
    a = np.array([d2[0], d2[1], 0.0])
    n2 = np.array([-d2[1], d2[0]])
    s = (P - centre) @ a
    s0, s1 = float(s.min()), float(s.max())
    L = max(s1 - s0, 1e-6)
    mid = centre + 0.5 * (s0 + s1) * a
    dp = mid - c
    rng = float(np.linalg.norm(dp))
    normal = abs(float(dp[:2] @ n2)) / rng  # how much of the along-ray error is normal to the axis on the ground
    s_along2 = 1.0 / float(np.sum(1.0 / (np.array(var) + 1e-12))) * len(var)  # a segment's, on average
    lateral2 = (rng * unc.pixel_noise / f) ** 2 / unc.independent(len(P))
    sig_off = math.sqrt(
        s_along2 * normal**2 + lateral2 + sigma.translation**2 + (rng * sigma.rotation) ** 2 + unc.position_floor**2
    )
    order = np.argsort([float((x - centre) @ a) for x in Xa])
    yaw_bias = (bias_shift[order[-1]] - bias_shift[order[0]]) / L if len(Xa) >= 2 else 0.0
    sig_yaw = math.sqrt(yaw_bias**2 + 12.0 * (s_along2 * normal**2 + lateral2) / (len(Xa) * L * L) + sigma.rotation**2)
    half = 0.5 * (s1 - s0)
    height = float(np.average(heights, weights=counts))
    return BarEstimate(
        Status.SEEN,
        stamp,
        mid[:2].copy(),
        math.atan2(d2[1], d2[0]),
        height,
        (-half, half),
        sig_off,
        sig_yaw,
        len(P),
        rng,
    )
