"""``stepopt simulate --video``: a playable file of the walk, rendered headless from a camera that follows the robot.
OpenCV reads the MP4 back, frame by frame; Pillow reads the GIF back; the frames show the robot moving."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from clikit import SCENES, error_of, run

from stepopt.sim.video import FrameWriter, VideoError, VideoParams


@pytest.mark.sim
@pytest.mark.slow
def test_simulate_video_writes_an_mp4_that_opencv_plays_back(tmp_path: Path) -> None:
    video = tmp_path / "walk.mp4"
    proc = run(
        "simulate",
        SCENES / "sim_holes.json",
        "--inprocess",
        "--max-time",
        "2",
        "--video",
        video,
        "--video-fps",
        "10",
        "--video-size",
        "160x120",
        "-q",
    )
    assert proc.returncode == 0, proc.stderr
    cap = cv2.VideoCapture(str(video))
    assert cap.get(cv2.CAP_PROP_FPS) == pytest.approx(10.0)
    frames = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(frame)
    cap.release()
    assert 18 <= len(frames) <= 22, "10 fps of 2 s simulated at 1x speed"
    assert frames[0].shape == (120, 160, 3)
    moving = [float(np.abs(a.astype(int) - b.astype(int)).mean()) for a, b in zip(frames, frames[1:])]
    assert max(moving) > 0.5, "the robot walks: frames differ"
    assert float(frames[-1].std()) > 10.0, "not a blank picture"


def test_a_gif_is_written_with_a_shared_palette_and_read_back(tmp_path: Path) -> None:
    from PIL import Image

    rng = np.random.default_rng(0)
    frames = [np.full((60, 80, 3), (40 * k, 200 - 30 * k, 90), dtype=np.uint8) for k in range(5)]
    frames[2][10:30, 20:40] = rng.integers(0, 255, (20, 20, 3), dtype=np.uint8)
    path = tmp_path / "x.gif"
    with FrameWriter(path, fps=10, size=(80, 60), gif_colors=32) as w:
        for f in frames:
            w.write(f)
    img = Image.open(path)
    assert img.n_frames == 5 and img.size == (80, 60) and img.info["duration"] == 100 and img.info["loop"] == 0
    img.seek(4)
    back = np.asarray(img.convert("RGB"))
    assert np.abs(back.astype(int) - frames[4].astype(int)).max() < 40, "a flat frame keeps its colour"


def test_a_video_of_an_unknown_format_is_refused_before_the_walk(tmp_path: Path) -> None:
    proc = run("simulate", SCENES / "sim_holes.json", "--inprocess", "--video", tmp_path / "walk.webm")
    assert proc.returncode == 2
    assert error_of(proc)["field"] == "--video"
    with pytest.raises(VideoError):
        VideoParams(width=15)
    with pytest.raises(VideoError):
        FrameWriter(tmp_path / "x.mkv", 10, (32, 32))
