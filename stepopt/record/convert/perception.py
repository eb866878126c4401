"""What perception estimated: objects in the world frame (own schema) and drawn in 3D."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from stepopt.record import foxglove as fx

Kind = Literal["bar", "ball", "box", "hole", "target"]
PERCEIVED_COLOR: fx.Color = (0.0, 0.75, 0.75, 0.6)


@dataclass(frozen=True)
class PerceivedObject:
    """One estimate: ``kind``, the scene obstacle it stands for (-1: none), centre [m], heading [rad], confidence."""

    id: str
    kind: Kind
    position: tuple[float, float, float]
    yaw: float = 0.0
    obstacle: int = -1
    confidence: float = 1.0

    def to_json(self) -> dict[str, Any]:
        if not 0.0 <= self.confidence <= 1.0:
            raise ValueError(f"object {self.id!r}: confidence {self.confidence} is outside 0..1")
        if not np.all(np.isfinite(self.position)) or not np.isfinite(self.yaw):
            raise ValueError(f"object {self.id!r}: position and yaw must be finite")
        return {
            "id": self.id,
            "kind": self.kind,
            "obstacle": int(self.obstacle),
            "position": fx.vec3(*self.position),
            "yaw": float(self.yaw),
            "confidence": float(self.confidence),
        }


def perceived_objects_message(t_ns: int, t: float, objects: Sequence[PerceivedObject]) -> dict[str, Any]:
    """One ``stepopt.PerceivedObjects`` (topic ``/stepopt/perception/objects``); ``t`` [s] the observation time."""
    return {"timestamp": fx.stamp(t_ns), "t": float(t), "objects": [o.to_json() for o in objects]}


def perceived_scene(t_ns: int, objects: Sequence[PerceivedObject]) -> dict[str, Any]:
    """The estimates drawn in 3D (topic ``/stepopt/viz/perceived``): a sphere and a label at each centre."""
    spheres = [fx.sphere(fx.pose(*o.position), 0.06, PERCEIVED_COLOR) for o in objects]
    texts = [
        fx.text(fx.pose(o.position[0], o.position[1], o.position[2] + 0.08), f"{o.kind} {o.id}", 0.05) for o in objects
    ]
    return fx.scene_update([fx.entity(t_ns, "perceived", spheres=spheres, texts=texts)])
