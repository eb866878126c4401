"""A video of a simulated walk: a camera that follows the robot, rendered headless, written by OpenCV or Pillow.

Frames are drawn by PyBullet's software renderer (TinyRenderer: no display, no GPU) from a
camera aimed at the robot's base, at a fixed bearing from the walking direction (start to goal)
so the picture does not spin when the robot turns. :class:`WalkVideo` is an ``on_cycle``
callback of :class:`~stepopt.sim.runner.Simulation`: it renders one frame every
``speed / fps`` simulated seconds, so the video plays the walk ``speed`` times faster than
real time at ``fps`` frames per second.

- ``.mp4``, ``.avi``: OpenCV's ``cv2.VideoWriter`` (MPEG-4 part 2, ``mp4v``; ``MJPG`` for ``.avi``);
- ``.gif``: Pillow (OpenCV cannot write GIF), one 64-colour palette shared by all frames (taken
  from frames spread over the walk) and no dithering, which keeps a 320×240 walk of a few
  seconds well under 2 MB.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from stepopt.errors import StepoptError

SUFFIXES = (".mp4", ".avi", ".gif")


class VideoError(StepoptError):
    """The video cannot be written (unknown format, no codec, bad size)."""


@dataclass(frozen=True)
class VideoParams:
    """The camera and the file.

    Attributes:
        width, height: Frame size [px].
        fps: Frames per second of the video.
        speed: Playback speed (2: the walk plays twice as fast as it happened).
        distance: Camera distance from the aimed point [m].
        bearing: Camera direction from the aimed point, relative to the walking direction [deg]
            (0: behind the robot, 90: on its left, -90: on its right).
        pitch: Camera pitch [deg] (negative: looking down).
        fov: Vertical field of view [deg].
        target_height: Height of the aimed point above the floor [m].
        gif_colors: Palette size of a GIF.
    """

    width: int = 320
    height: int = 240
    fps: float = 12.0
    speed: float = 1.0
    distance: float = 3.4
    bearing: float = -60.0
    pitch: float = -18.0
    fov: float = 50.0
    target_height: float = 0.75
    gif_colors: int = 64

    def __post_init__(self) -> None:
        if self.width < 16 or self.height < 16 or self.width % 2 or self.height % 2:
            raise VideoError(f"video size {self.width}x{self.height}: give even sizes of at least 16 px")
        if not self.fps > 0 or not self.speed > 0:
            raise VideoError(f"video fps {self.fps} and speed {self.speed} must be > 0")

    @property
    def frame_period(self) -> float:
        """Simulated time between two frames [s]: ``speed / fps``."""
        return self.speed / self.fps


class FrameWriter:
    """Frames (H, W, 3) uint8 RGB to a video file, by its suffix (see the module docstring).

    Raises:
        VideoError: unknown suffix, or OpenCV cannot open a writer for it.
    """

    def __init__(self, path: str | Path, fps: float, size: tuple[int, int], gif_colors: int = 64) -> None:
        self.path = Path(path)
        self.fps = fps
        self.size = size  # (width, height)
        self.frames = 0
        self.gif_colors = gif_colors
        suffix = self.path.suffix.lower()
        if suffix not in SUFFIXES:
            raise VideoError(f"video {self.path}: unknown format {suffix or '(none)'!r}; use .mp4, .avi or .gif")
        self._gif: list[NDArray[np.uint8]] | None = [] if suffix == ".gif" else None
        self._cv: Any = None
        if self._gif is None:
            import cv2

            fourcc = cv2.VideoWriter_fourcc(*("MJPG" if suffix == ".avi" else "mp4v"))  # type: ignore[attr-defined]
            self._cv = cv2.VideoWriter(str(self.path), fourcc, float(fps), size)
            if not self._cv.isOpened():
                raise VideoError(f"OpenCV cannot write {self.path} (codec {'MJPG' if suffix == '.avi' else 'mp4v'})")

    def write(self, rgb: NDArray[np.uint8]) -> None:
        """Append one frame."""
        if rgb.shape[:2] != (self.size[1], self.size[0]):
            raise VideoError(f"frame of {rgb.shape[1]}x{rgb.shape[0]} px for a {self.size[0]}x{self.size[1]} video")
        if self._cv is not None:
            import cv2

            self._cv.write(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        else:
            assert self._gif is not None
            self._gif.append(np.ascontiguousarray(rgb, dtype=np.uint8))
        self.frames += 1

    def close(self) -> None:
        """Finish the file (a GIF is written here, all frames at once)."""
        if self._cv is not None:
            self._cv.release()
            self._cv = None
        elif self._gif:
            from PIL import Image

            # One palette for the whole GIF, from up to 16 frames spread over it: no colour flicker between frames.
            pick = np.linspace(0, len(self._gif) - 1, min(16, len(self._gif))).round().astype(int)
            sample = Image.fromarray(np.concatenate([self._gif[i] for i in pick], axis=0), "RGB")
            palette = sample.quantize(colors=self.gif_colors, method=Image.Quantize.MEDIANCUT)
            first, *rest = [
                Image.fromarray(f, "RGB").quantize(palette=palette, dither=Image.Dither.NONE) for f in self._gif
            ]
            first.save(
                self.path,
                save_all=True,
                append_images=rest,
                duration=round(1000.0 / self.fps),
                loop=0,
                optimize=True,
                disposal=1,
            )
            self._gif = []

    def __enter__(self) -> FrameWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def orbit_image(
    client: int,
    target: list[float],
    distance: float,
    yaw: float,
    pitch: float,
    fov: float,
    width: int,
    height: int,
    shadow: bool = False,
) -> NDArray[np.uint8]:
    """An RGB image (height, width, 3) of PyBullet's ``client`` from a camera orbiting ``target`` [m].

    ``distance`` [m] from the target, ``yaw`` and ``pitch`` [deg] (PyBullet's convention, z up), a
    vertical field of view ``fov`` [deg], clipping planes 0.05–30 m, TinyRenderer (DIRECT mode)
    lit from (1, 1, 2), with ``shadow`` (about twice the time).
    """
    import pybullet as pb

    view = pb.computeViewMatrixFromYawPitchRoll(target, distance, yaw, pitch, 0.0, 2, physicsClientId=client)
    proj = pb.computeProjectionMatrixFOV(fov, width / height, 0.05, 30.0, physicsClientId=client)
    _, _, rgba, _, _ = pb.getCameraImage(
        width,
        height,
        view,
        proj,
        renderer=pb.ER_TINY_RENDERER,
        shadow=int(shadow),
        lightDirection=[1.0, 1.0, 2.0],
        physicsClientId=client,
    )
    return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3].copy()


def follow_view(base_xy: NDArray[np.float64], heading: float, params: VideoParams) -> tuple[list[float], float]:
    """Camera target ``[x, y, target_height]`` [m] and PyBullet yaw [deg] looking at ``base_xy``.

    PyBullet's ``computeViewMatrixFromYawPitchRoll`` puts the camera at yaw ``ψ`` looking along
    ``(cos(ψ + 90°), sin(ψ + 90°))``; a camera behind a robot heading ``h`` at bearing ``b``
    therefore has ``ψ = h + b - 90°``.
    """
    target = [float(base_xy[0]), float(base_xy[1]), params.target_height]
    return target, math.degrees(heading) + params.bearing - 90.0


class WalkVideo:
    """An ``on_cycle`` callback that renders and writes the walk (see the module docstring).

    Args:
        path: The video file (``.mp4``, ``.avi``, ``.gif``).
        heading: Walking direction the camera bearing is taken from [rad] (start to goal).
        params: Camera and file parameters.
    """

    def __init__(self, path: str | Path, heading: float, params: VideoParams = VideoParams()) -> None:
        self.params = params
        self.heading = heading
        self.writer = FrameWriter(path, params.fps, (params.width, params.height), params.gif_colors)
        self._next_t = 0.0
        self.render_s = 0.0

    def __call__(self, sim: Any, observation: Any) -> None:
        if sim.t + 1e-9 < self._next_t:
            return
        self._next_t += self.params.frame_period
        self.writer.write(self.render(sim.world.client, np.asarray(observation.q[:2], dtype=float)))

    def render(self, client: int, base_xy: NDArray[np.float64]) -> NDArray[np.uint8]:
        """One RGB frame (H, W, 3) of PyBullet client ``client``, aimed at ``base_xy`` [m]."""
        import time

        t0 = time.perf_counter()
        p = self.params
        target, yaw = follow_view(base_xy, self.heading, p)
        rgb = orbit_image(client, target, p.distance, yaw, p.pitch, p.fov, p.width, p.height)
        self.render_s += time.perf_counter() - t0
        return rgb

    def close(self) -> None:
        self.writer.close()
