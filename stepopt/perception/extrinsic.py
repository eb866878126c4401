"""The camera's mount on the robot, ``T_head_cam``: nominal (URDF) or calibrated, saved and loaded as JSON.

The file follows ``stepopt/schemas/extrinsic.schema.json``::

    {"version": 1, "head_frame": "head", "camera_frame": "head_cam_left",
     "translation": [x, y, z], "quaternion_xyzw": [qx, qy, qz, qw],
     "sigma": {"translation_m": 0.0015, "rotation_rad": 0.002},
     "source": "calibrated", "calibration": {...residuals, poses, method...}}
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import jsonschema
import numpy as np
import pinocchio as pin

from stepopt.formats import load_schema
from stepopt.perception.errors import PerceptionError
from stepopt.perception.estimates import ExtrinsicSigma
from stepopt.robot import Robot

NOMINAL_SIGMA = ExtrinsicSigma(translation=0.02, rotation=math.radians(2.0))
"""Uncertainty of an uncalibrated (URDF) mount: a few centimetres and degrees."""


@dataclass(frozen=True)
class Extrinsic:
    """Placement of a camera's optical frame in a robot frame.

    Attributes:
        T_head_cam: ``head_frame`` → optical frame (z forward, x right, y down).
        head_frame: The robot frame it is expressed in.
        camera_frame: The URDF optical frame it stands for.
        sigma: Its uncertainty.
        source: ``"nominal"`` (the URDF's) or ``"calibrated"``.
        calibration: How it was calibrated (method, poses, residuals; JSON-able).
    """

    T_head_cam: pin.SE3
    head_frame: str = "head"
    camera_frame: str = "head_cam_left"
    sigma: ExtrinsicSigma = NOMINAL_SIGMA
    source: str = "nominal"
    calibration: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))

    @classmethod
    def nominal(
        cls,
        robot: Robot,
        head_frame: str = "head",
        camera_frame: str | None = None,
        sigma: ExtrinsicSigma = NOMINAL_SIGMA,
    ) -> Extrinsic:
        """The URDF's mount of ``camera_frame`` (default: the robot's left camera) on ``head_frame``.

        Raises:
            PerceptionError: a frame is not in the model.
        """
        model = robot.model
        cam = robot.config.left_camera if camera_frame is None else camera_frame
        for name in (head_frame, cam):
            if not model.existFrame(name):
                raise PerceptionError(f"extrinsic: frame {name!r} is not in {robot.config.urdf_path.name}")
        data = model.createData()
        pin.framesForwardKinematics(model, data, pin.neutral(model))
        T = data.oMf[model.getFrameId(head_frame)].inverse() * data.oMf[model.getFrameId(cam)]
        return cls(T, head_frame, cam, sigma, "nominal")

    def to_json(self) -> dict[str, Any]:
        """The JSON document (``extrinsic.schema.json``)."""
        xyzquat = pin.SE3ToXYZQUAT(self.T_head_cam)
        return {
            "version": 1,
            "head_frame": self.head_frame,
            "camera_frame": self.camera_frame,
            "translation": [float(v) for v in xyzquat[:3]],
            "quaternion_xyzw": [float(v) for v in xyzquat[3:]],
            "sigma": {"translation_m": float(self.sigma.translation), "rotation_rad": float(self.sigma.rotation)},
            "source": self.source,
            "calibration": json.loads(json.dumps(dict(self.calibration))),
        }

    @classmethod
    def from_json(cls, doc: Any, where: str = "extrinsic") -> Extrinsic:
        """Parse and validate a JSON document.

        Raises:
            PerceptionError: it does not follow the schema (the message names the field) or its quaternion
                is not a unit quaternion.
        """
        schema = load_schema("extrinsic.schema.json")
        errors = sorted(
            jsonschema.Draft202012Validator(schema).iter_errors(doc), key=lambda e: [str(p) for p in e.path]
        )
        if errors:
            e = errors[0]
            path = ".".join(str(p) for p in e.path) or "(top level)"
            raise PerceptionError(f"{where}: {path}: {e.message}")
        q = np.asarray(doc["quaternion_xyzw"], dtype=float)
        if not np.all(np.isfinite(q)) or abs(np.linalg.norm(q) - 1.0) > 1e-6:
            raise PerceptionError(f"{where}: quaternion_xyzw {q.tolist()} must be a unit quaternion")
        t = np.asarray(doc["translation"], dtype=float)
        if not np.all(np.isfinite(t)):
            raise PerceptionError(f"{where}: translation {t.tolist()} must be finite")
        T = pin.XYZQUATToSE3(np.concatenate([t, q]))
        s = doc["sigma"]
        return cls(
            T,
            doc["head_frame"],
            doc["camera_frame"],
            ExtrinsicSigma(float(s["translation_m"]), float(s["rotation_rad"])),
            doc["source"],
            MappingProxyType(dict(doc.get("calibration", {}))),
        )

    def save(self, path: Path | str) -> None:
        """Write the JSON file."""
        Path(path).write_text(json.dumps(self.to_json(), indent=2) + "\n", encoding="utf-8")

    @classmethod
    def load(cls, path: Path | str) -> Extrinsic:
        """Read a JSON file written by :meth:`save`.

        Raises:
            PerceptionError: the file is missing, not JSON, or not an extrinsic.
        """
        p = Path(path)
        if not p.is_file():
            raise PerceptionError(f"extrinsic file {p} not found: run the hand-eye calibration or pass another file")
        try:
            doc = json.loads(p.read_text(encoding="utf-8"))
        except json.JSONDecodeError as exc:
            raise PerceptionError(f"extrinsic file {p} is not valid JSON: {exc}") from exc
        return cls.from_json(doc, where=f"extrinsic file {p}")
