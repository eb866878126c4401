"""Camera images (``foxglove.CompressedImage``, encoded by OpenCV) and tracked windows on them."""

from __future__ import annotations

import base64
from collections.abc import Sequence
from typing import Any, Literal

import cv2
import numpy as np

from stepopt.record import foxglove as fx

WINDOW_COLOR: fx.Color = (1.0, 0.85, 0.0, 1.0)


def compressed_image(
    t_ns: int,
    image: np.ndarray,
    frame_id: str,
    fmt: Literal["jpeg", "png"] = "jpeg",
    quality: int = 90,
    order: Literal["rgb", "bgr"] = "rgb",
) -> dict[str, Any]:
    """``image`` (H, W) grey, (H, W, 3) or (H, W, 4) uint8 as a ``foxglove.CompressedImage``.

    ``order`` is the channel order of ``image`` (PyBullet gives RGB(A), OpenCV BGR);
    alpha is dropped. ``quality`` (1..100) applies to JPEG.
    """
    a = np.asarray(image)
    if a.dtype != np.uint8 or a.ndim not in (2, 3) or (a.ndim == 3 and a.shape[2] not in (3, 4)):
        raise ValueError(f"image: expected uint8 (H, W), (H, W, 3) or (H, W, 4), got {a.dtype} {a.shape}")
    if a.ndim == 3:
        a = a[:, :, :3]
        if order == "rgb":
            a = a[:, :, ::-1]
    if fmt == "jpeg":
        ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(a), [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    elif fmt == "png":
        ok, buf = cv2.imencode(".png", np.ascontiguousarray(a))
    else:
        raise ValueError(f"fmt {fmt!r}: expected 'jpeg' or 'png'")
    if not ok:
        raise ValueError(f"OpenCV could not encode a {a.shape} image as {fmt}")
    return {
        "timestamp": fx.stamp(t_ns),
        "frame_id": frame_id,
        "data": base64.b64encode(buf.tobytes()).decode("ascii"),
        "format": fmt,
    }


def tracked_windows(t_ns: int, windows: Sequence[Sequence[float]], labels: Sequence[str] = ()) -> dict[str, Any]:
    """Tracked windows ``(x, y, w, h)`` [px] (top-left corner, size) as a ``foxglove.ImageAnnotations``.

    Each window is a rectangle (a LINE_LOOP of its corners) with its label above it.
    """
    if labels and len(labels) != len(windows):
        raise ValueError(f"{len(labels)} labels for {len(windows)} windows: give one label per window or none")
    stamp = fx.stamp(t_ns)
    points, texts = [], []
    for i, (x, y, w, h) in enumerate(windows):
        corners = [(x, y), (x + w, y), (x + w, y + h), (x, y + h)]
        points.append(
            {
                "timestamp": stamp,
                "type": fx.POINTS_LINE_LOOP,
                "points": [{"x": float(px), "y": float(py)} for px, py in corners],
                "outline_color": fx.color(WINDOW_COLOR),
                "outline_colors": [],
                "fill_color": fx.color((0.0, 0.0, 0.0, 0.0)),
                "thickness": 2.0,
            }
        )
        if labels:
            texts.append(
                {
                    "timestamp": stamp,
                    "position": {"x": float(x), "y": float(y) - 4.0},
                    "text": labels[i],
                    "font_size": 14.0,
                    "text_color": fx.color(WINDOW_COLOR),
                    "background_color": fx.color((0.0, 0.0, 0.0, 0.5)),
                }
            )
    return {"circles": [], "points": points, "texts": texts}
