"""What an obstacle kind is (a small protocol) and the registry of kinds, by their scene ``type``.

Every obstacle has an exact ground shape (a shapely geometry, used to verify plans) and a
*rounded convex polygon* description ``(V, r)`` used inside the NLP: the set of points within
``r`` [m] of the convex hull of the vertices ``V`` (m×2, counter-clockwise). Besides its
geometry a kind knows how to read and write its JSON form (format v1 of the scene), how it
moves when a scripted event moves it, and how it is drawn in the plan picture.

A new kind is one file plus its schema entry::

    @register_obstacle
    @dataclass(frozen=True)
    class SquareHole:
        kind: ClassVar[str] = "square_hole"
        label: ClassVar[str] = "hole"
        schema: ClassVar[dict | None] = {"type": "object", "required": ["type", "x", "y", "side"], ...}
        x: float; y: float; side: float
        @classmethod
        def from_json(cls, obj, field): ...
        ...

(the built-in kinds keep their schema entry in ``stepopt/schemas/scene.schema.json``,
``$defs/<type>``, and set ``schema = None``). Scenes then parse it (:func:`stepopt.scene.parse_scene`),
validate it against its schema (:func:`stepopt.scene.validate_scene`), the planner keeps footprints
off it, the verification measures it exactly, and the plan picture draws it.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from types import MappingProxyType
from typing import Any, ClassVar, Protocol, TypeVar, runtime_checkable

import numpy as np
from numpy.typing import NDArray
from shapely.geometry.base import BaseGeometry

from stepopt.config import suggestion
from stepopt.errors import SceneError


@runtime_checkable
class ObstacleKind(Protocol):
    """An obstacle on the ground, as the footprints see it (see the module docstring).

    Attributes:
        kind: The scene ``type`` of the kind (``"circle_hole"``).
        label: Its family in the plan picture's legend (``"hole"``, ``"bar"``, ``"box"``).
        schema: JSON Schema of its scene form, or ``None`` when ``scene.schema.json`` has the entry
            ``$defs/<kind>``.
    """

    kind: ClassVar[str]
    label: ClassVar[str]
    schema: ClassVar[Mapping[str, Any] | None]

    def ground_shape(self) -> BaseGeometry:
        """Exact core of the ground region; the region is within :attr:`ground_radius` of it."""
        ...

    @property
    def ground_radius(self) -> float:
        """Distance [m] added to :meth:`ground_shape` to get the exact region."""
        ...

    def rounded_polygon(self) -> tuple[NDArray[np.float64], float]:
        """``(V, r)``: vertices (m×2, counter-clockwise) [m] and rounding radius [m]."""
        ...

    def to_json(self) -> dict[str, Any]:
        """The scene form ``{"type": kind, ...}``."""
        ...

    @classmethod
    def from_json(cls, obj: Mapping[str, Any], field: str) -> ObstacleKind:
        """Parse the scene form; raise :class:`~stepopt.errors.SceneError` naming ``field...``."""
        ...

    def moved(self, dx: float, dy: float, dtheta: float) -> ObstacleKind:
        """Turned by ``dtheta`` [rad] about its centre, then translated by ``(dx, dy)`` [m]."""
        ...

    def draw(self, ax: Any, **style: Any) -> Any:
        """Draw it on the matplotlib axes ``ax`` (``style``: matplotlib keywords); return the artist."""
        ...


_KINDS: dict[str, type[ObstacleKind]] = {}
"""The registry: scene ``type`` -> class (filled by :func:`register_obstacle`)."""

K = TypeVar("K", bound=type)


def register_obstacle(cls: K) -> K:
    """Class decorator: make ``cls`` the kind of obstacle of scene type ``cls.kind``.

    Raises:
        ValueError: another class is registered under that type (unregister it first).
    """
    name = getattr(cls, "kind", None)
    if not isinstance(name, str) or not name:
        raise ValueError(f"{cls.__name__} has no 'kind' class attribute naming its scene type")
    for attr in ("from_json", "to_json", "ground_shape", "rounded_polygon", "moved", "draw"):
        if not callable(getattr(cls, attr, None)):
            raise ValueError(f"obstacle kind {name!r} ({cls.__name__}) has no {attr}(); see stepopt.geometry.obstacles")
    old = _KINDS.get(name)
    if old is not None and old is not cls:
        raise ValueError(f"obstacle type {name!r} is already {old.__module__}.{old.__qualname__}")
    _KINDS[name] = cls
    return cls


def unregister_obstacle(name: str) -> None:
    """Forget the kind of scene type ``name`` (no error when unknown)."""
    _KINDS.pop(name, None)


def obstacle_kinds() -> Mapping[str, type[ObstacleKind]]:
    """The registered kinds, scene type -> class (read-only view, in registration order)."""
    return MappingProxyType(_KINDS)


def obstacle_from_json(obj: Any, field: str) -> ObstacleKind:
    """Parse one obstacle of a scene by its ``type``; raise :class:`SceneError` naming the field."""
    if not isinstance(obj, dict):
        raise SceneError(field, f"expected an object, got {type(obj).__name__}")
    name = obj.get("type")
    cls = _KINDS.get(name) if isinstance(name, str) else None
    if cls is None:
        known = list(_KINDS)
        hint = suggestion(name, known) if isinstance(name, str) else ""
        raise SceneError(f"{field}.type", f"unknown obstacle type {name!r}; {hint}expected one of {', '.join(known)}")
    return cls.from_json(obj, field)


def check_fields(obj: Mapping[str, Any], known: Collection[str], field: str, what: str) -> None:
    """Refuse a key of ``obj`` that is not in ``known``: :class:`SceneError` naming it, with the nearest known key.

    Args:
        obj: The JSON object.
        known: Its allowed keys.
        field: JSON path of ``obj`` (``obstacles[0]``).
        what: What ``obj`` is, for the message (``"a circle_hole"``).
    """
    for key in obj:
        if key not in known:
            raise SceneError(f"{field}.{key}" if field else str(key), unknown_key_message(str(key), known, what))


def unknown_key_message(key: str, known: Collection[str], what: str) -> str:
    """``unknown key 'raduis': did you mean 'radius'? (a circle_hole has type, x, y, radius)``."""
    hint = suggestion(key, known).strip()
    return f"unknown key {key!r}{': ' + hint if hint else ''} ({what} has {', '.join(known)})"


def number(obj: Mapping[str, Any], key: str, field: str, positive: bool = False) -> float:
    """The finite number ``obj[key]`` (strictly positive if asked); :class:`SceneError` naming ``field.key``."""
    if key not in obj:
        raise SceneError(f"{field}.{key}", "missing number")
    v = obj[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise SceneError(f"{field}.{key}", f"expected a number, got {type(v).__name__}")
    if not math.isfinite(v):
        raise SceneError(f"{field}.{key}", f"must be finite, got {v}")
    if positive and v <= 0:
        raise SceneError(f"{field}.{key}", f"must be > 0, got {v}")
    return float(v)


def rotate_about(p: NDArray[np.float64], c: NDArray[np.float64], dtheta: float) -> NDArray[np.float64]:
    """Point(s) ``p`` (…, 2) [m] turned by ``dtheta`` [rad] about ``c`` (2,) [m]: ``c + R(dθ)(p - c)``."""
    co, si = math.cos(dtheta), math.sin(dtheta)
    d = np.asarray(p, dtype=float) - c
    return c + np.stack([co * d[..., 0] - si * d[..., 1], si * d[..., 0] + co * d[..., 1]], axis=-1)


def draw_region(ax: Any, region: BaseGeometry, defaults: Mapping[str, Any], style: Mapping[str, Any]) -> Any:
    """Fill a shapely polygon ``region`` [m] on the matplotlib axes ``ax``; return the patch.

    ``style`` (matplotlib keywords) overrides ``defaults``.
    """
    from matplotlib.patches import Polygon as PolygonPatch

    coords = np.asarray(getattr(region, "exterior", region).coords)
    return ax.add_patch(PolygonPatch(coords[:, :2], closed=True, **{**defaults, **style}))
