"""Obstacle kinds are a protocol with a registry: a kind defined here, in a test file, works end to end without a
line of the library changed: the scene parses it, its JSON Schema checks it (with the misspelt key named), the
planner keeps footprints off it and the exact verification measures it, a scripted event moves it, the plan
picture draws it."""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest
import shapely
from numpy.typing import NDArray
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from stepopt.errors import SceneError
from stepopt.geometry.obstacles import obstacle_kinds, register_obstacle, unregister_obstacle
from stepopt.geometry.obstacles.kind import check_fields, draw_region, number, rotate_about
from stepopt.loop.events import Event, Move, apply_event
from stepopt.planner import FootstepPlanner
from stepopt.scene import load_scene
from stepopt.scene_schema import schema_errors


@dataclass(frozen=True)
class SquareHole:
    """A square hole of centre ``(x, y)``, side ``side`` [m], turned by ``yaw`` [rad]: the whole kind, one class."""

    x: float
    y: float
    side: float
    yaw: float = 0.0

    kind: ClassVar[str] = "square_hole"
    label: ClassVar[str] = "hole"
    schema: ClassVar[Mapping[str, Any] | None] = {
        "type": "object",
        "required": ["type", "x", "y", "side"],
        "additionalProperties": False,
        "properties": {
            "type": {"const": "square_hole"},
            "x": {"$ref": "#/$defs/number"},
            "y": {"$ref": "#/$defs/number"},
            "side": {"$ref": "#/$defs/positive"},
            "yaw": {"$ref": "#/$defs/number"},
        },
    }

    def corners(self) -> NDArray[np.float64]:
        h = 0.5 * self.side
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        local = np.array([[h, h], [-h, h], [-h, -h], [h, -h]])
        return local @ np.array([[c, -s], [s, c]]).T + np.array([self.x, self.y])

    def ground_shape(self) -> BaseGeometry:
        return Polygon(self.corners())

    @property
    def ground_radius(self) -> float:
        return 0.0

    def rounded_polygon(self) -> tuple[NDArray[np.float64], float]:
        return self.corners(), 0.0

    def to_json(self) -> dict[str, Any]:
        return {"type": self.kind, "x": self.x, "y": self.y, "side": self.side, "yaw": self.yaw}

    @classmethod
    def from_json(cls, obj: Mapping[str, Any], field: str) -> SquareHole:
        check_fields(obj, ("type", "x", "y", "side", "yaw"), field, "a square_hole")
        return cls(
            number(obj, "x", field),
            number(obj, "y", field),
            number(obj, "side", field, positive=True),
            number(obj, "yaw", field) if "yaw" in obj else 0.0,
        )

    def moved(self, dx: float, dy: float, dtheta: float) -> SquareHole:
        c = rotate_about(np.array([self.x, self.y]), np.array([self.x, self.y]), dtheta)
        return SquareHole(float(c[0]) + dx, float(c[1]) + dy, self.side, self.yaw + dtheta)

    def draw(self, ax: Any, **style: Any) -> Any:
        return draw_region(ax, self.ground_shape(), {"color": "#17becf", "alpha": 0.8}, style)


@pytest.fixture
def square_kind() -> Iterator[type[SquareHole]]:
    register_obstacle(SquareHole)
    yield SquareHole
    unregister_obstacle("square_hole")


START = {"left": {"x": 0, "y": 0.095, "theta": 0}, "right": {"x": 0, "y": -0.095, "theta": 0}}
SCENE = {
    "version": 1,
    "start": START,
    "goal": {"x": 1.6, "y": 0.0, "theta": 0.0},
    "obstacles": [{"type": "square_hole", "x": 0.8, "y": 0.05, "side": 0.3, "yaw": 0.4}],
}


def write(tmp_path: Path, obj: dict[str, Any]) -> Path:
    p = tmp_path / "scene.json"
    p.write_text(json.dumps(obj))
    return p


def test_an_unregistered_kind_is_refused_with_the_known_types(tmp_path: Path) -> None:
    with pytest.raises(SceneError) as e:
        load_scene(write(tmp_path, SCENE))
    assert e.value.field == "obstacles[0].type" and "square_hole" in e.value.message
    assert "square_hole" not in obstacle_kinds()


def test_a_registered_kind_parses_and_is_schema_checked(square_kind: type[SquareHole], tmp_path: Path) -> None:
    scene = load_scene(write(tmp_path, SCENE))
    assert scene.obstacles == (SquareHole(0.8, 0.05, 0.3, 0.4),)
    assert scene.to_json()["obstacles"][0] == SCENE["obstacles"][0]
    bad = json.loads(json.dumps(SCENE))
    bad["obstacles"][0]["sied"] = bad["obstacles"][0].pop("side")
    errors = schema_errors(bad)
    assert errors[0].field == "obstacles[0].sied" and "did you mean 'side'?" in errors[0].message
    bad["obstacles"][0]["side"] = -0.3
    assert any(e.field == "obstacles[0].side" and "> 0" in e.message for e in schema_errors(bad))


def test_the_planner_keeps_footprints_off_the_new_kind(square_kind: type[SquareHole], tmp_path: Path) -> None:
    scene = load_scene(write(tmp_path, SCENE))
    plan = FootstepPlanner().plan(scene)
    assert plan.stats.verified
    square = scene.obstacles[0].ground_shape()
    d = [float(shapely.distance(square, Polygon(scene.foot.corners(f.pose)))) for f in plan.footsteps]
    assert min(d) >= FootstepPlanner().config.margins.obstacle - 1e-6, "every sole clears the square by the margin"
    straight = shapely.geometry.LineString([(0, 0), (1.6, 0)])
    assert straight.intersects(square), "the square lies on the straight way: the plan had to go around it"


def test_a_scripted_event_moves_the_new_kind(square_kind: type[SquareHole], tmp_path: Path) -> None:
    scene = load_scene(write(tmp_path, SCENE))
    moved = apply_event(scene, Event(1.0, move=Move(0, dx=0.1, dy=-0.2, dtheta=0.3)))
    sq = moved.obstacles[0]
    assert isinstance(sq, SquareHole)
    assert (sq.x, sq.y, sq.side, sq.yaw) == pytest.approx((0.9, -0.15, 0.3, 0.7))


def test_the_plan_picture_draws_the_new_kind(square_kind: type[SquareHole], tmp_path: Path) -> None:
    from stepopt.plot import plot_plan

    scene = load_scene(write(tmp_path, SCENE))
    plan = FootstepPlanner().plan(scene)
    out = tmp_path / "plan.png"
    plot_plan(scene, list(plan.footsteps), out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_kind_must_provide_the_protocol() -> None:
    class Half:
        kind = "half"

        def to_json(self) -> dict[str, Any]:
            return {}

    with pytest.raises(ValueError, match="from_json"):
        register_obstacle(Half)
    with pytest.raises(ValueError, match="already"):
        register_obstacle(type("OtherBar", (SquareHole,), {"kind": "bar"}))
