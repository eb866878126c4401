"""The paper's Fig. 11: the perceived position of the bar (x and y) while the robot walks to it and the
bar is moved (``sim_bar_moved``: 15 cm away from the robot at 12 s), against the true position.

Run (figure in docs/perception.md)::

    nice -n 10 python -m stepopt.bench.fig11 --plot docs/perception_fig11.png --json fig11.json

The walk runs in process (:class:`~stepopt.sim.runner.Simulation` with
:class:`~stepopt.sim.perception_link.InProcessStereo`, 320x240 at 5 Hz, the 2 cm / 2° mount
error, the extrinsic of a simulated calibration); each frame's estimate and the truth when
it was taken are kept (``perception.trace`` of the summary). ``x`` is the perceived axis
point's x (the bar lies across the path, so the true x is the bar's), ``y`` the middle of the
piece of the bar in view (the true y is the bar's middle while both ends are seen).
``--trace SUMMARY.json`` plots a summary written before instead of walking again.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from stepopt.loop import InProcessPlanner
from stepopt.loop.events import load_events
from stepopt.robot import load_robot
from stepopt.scene import load_scene
from stepopt.sim.calibration import CalibrationRunParams, calibrate_in_simulation
from stepopt.sim.perception_link import DEFAULT_MOUNT_ERROR, StereoConfig
from stepopt.sim.runner import SimConfig, Simulation

SCENES = Path(__file__).resolve().parents[2] / "models" / "scenes"


def walk(scene_name: str = "sim_bar_moved", calibrated: bool = True) -> dict[str, Any]:
    """Walk ``scene_name`` with perception (module docstring); the summary JSON with ``perception.trace``."""
    robot = load_robot()
    scene = load_scene(SCENES / f"{scene_name}.json")
    events_path = SCENES / f"{scene_name}.events.json"
    events = load_events(events_path, scene) if events_path.is_file() else ()
    extrinsic = None
    if calibrated:
        extrinsic = calibrate_in_simulation(DEFAULT_MOUNT_ERROR, CalibrationRunParams(poses=18), robot).extrinsic
    config = SimConfig(perception=StereoConfig(extrinsic=extrinsic, keep_trace=True))
    summary = Simulation(scene, InProcessPlanner(config.loop.planner), events, config, robot=robot).run()
    out = summary.to_json()
    out["loadavg"] = os.getloadavg()
    return out


def series(summary: dict[str, Any]) -> dict[str, np.ndarray]:
    """Per seen frame: ``t``, perceived ``x, y``, true ``x_true`` (axis at the perceived y), ``y_true``
    (the bar's middle), offset ``error`` [m], ``range`` [m], ``sent`` (0/1); at every frame the truth
    (``truth_t, truth_x, truth_y``) and the offset of the planner's bar from it (``known_t, known_error``)."""
    rows = [r for r in summary["perception"]["trace"] if r.get("bar", {}).get("status") == "seen"]
    out: dict[str, list[float]] = {k: [] for k in ("t", "x", "y", "x_true", "y_true", "error", "range", "sent")}
    for r in rows:
        b, true = r["bar"], r["bar_true"]
        a, c = np.array([true["x0"], true["y0"]]), np.array([true["x1"], true["y1"]])
        d = (c - a) / np.linalg.norm(c - a)
        p = np.array(b["point"])
        foot = a + ((p - a) @ d) * d
        out["t"].append(r["t"])
        out["x"].append(p[0])
        out["y"].append(p[1])
        out["x_true"].append(float(foot[0]))
        out["y_true"].append(float(0.5 * (a[1] + c[1])))
        out["error"].append(float(b.get("error", math.nan)))
        out["range"].append(float(b.get("range") or math.nan))
        out["sent"].append(1.0 if b.get("sent") else 0.0)
    trace = summary["perception"]["trace"]
    truth = [
        (r["t"], r["bar_true"]["x0"], 0.5 * (r["bar_true"]["y0"] + r["bar_true"]["y1"]))
        for r in trace
        if "bar_true" in r
    ]
    res = {k: np.array(v) for k, v in out.items()}
    known = [(r["t"], r["bar_known_error"]) for r in trace if "bar_known_error" in r]
    res["known_t"], res["known_error"] = (np.array(v) for v in zip(*known)) if known else (np.zeros(0), np.zeros(0))
    res["truth_t"], res["truth_x"], res["truth_y"] = (
        (np.array(v) for v in zip(*truth)) if truth else (np.zeros(0), np.zeros(0), np.zeros(0))
    )
    return res


def plot(summary: dict[str, Any], path: Path, event_t: float | None = 12.0) -> None:
    """Three panels over time: x, y (perceived against true), offset error and range."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = series(summary)
    fig, axes = plt.subplots(3, 1, figsize=(8, 7.5), sharex=True)
    sent = s["sent"] > 0
    for ax, key, label in ((axes[0], "x", "x [m]"), (axes[1], "y", "y [m]")):
        ax.step(s["truth_t"], s[f"truth_{key}"], "k-", where="post", lw=1.2, label="true")
        ax.plot(s["t"], s[key], ".", color="tab:orange", ms=4, label="perceived (each frame)")
        ax.plot(s["t"][sent], s[key][sent], "o", mfc="none", color="tab:blue", ms=7, label="sent to the planner")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="lower right")
    axes[1].set_title("y: middle of the piece in view (the ends leave the image near the bar)", fontsize=9)
    ax = axes[2]
    ax.semilogy(
        s["t"], np.maximum(1e3 * s["error"], 1e-2), ".", color="tab:red", ms=4, label="perceived axis (each frame)"
    )
    first = s["t"][sent][0] if sent.any() else np.inf  # before it the planner has the scene's bar
    k = s["known_t"] > first
    ax.semilogy(
        s["known_t"][k],
        np.maximum(1e3 * s["known_error"][k], 1e-2),
        "-",
        drawstyle="steps-post",
        color="tab:blue",
        lw=1,
        label="the planner's bar when a frame arrives",
    )
    ax.legend(fontsize=8, loc="upper right")
    ax.set_ylabel("error [mm]")
    ax.set_xlabel("time [s]")
    ax.grid(alpha=0.3, which="both")
    ax2 = ax.twinx()
    ax2.plot(s["t"], s["range"], "-", color="tab:green", lw=1, label="range")
    ax2.set_ylabel("range camera-bar [m]", color="tab:green")
    if event_t is not None:
        for a in axes:
            a.axvline(event_t, color="gray", ls="--", lw=1)
        axes[0].annotate(
            "bar moved 15 cm",
            (event_t, float(np.nanmax(s["x"])) if len(s["x"]) else 0.0),
            fontsize=8,
            xytext=(-90, -4),
            textcoords="offset points",
        )
    fig.suptitle("Perceived bar position during sim_bar_moved (head stereo 320x240, 5 Hz, calibrated)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m stepopt.bench.fig11 [--plot PNG] [--json FILE] [--trace SUMMARY.json] [--uncalibrated]``."""
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--plot", type=Path, help="write the figure (PNG)")
    ap.add_argument("--json", type=Path, help="write the summary (with the per-frame trace)")
    ap.add_argument("--trace", type=Path, help="plot this summary instead of walking")
    ap.add_argument("--scene", default="sim_bar_moved", help="scene of models/scenes (default sim_bar_moved)")
    ap.add_argument("--uncalibrated", action="store_true", help="keep the nominal (URDF) camera mount")
    args = ap.parse_args(argv)
    summary = json.loads(args.trace.read_text()) if args.trace else walk(args.scene, not args.uncalibrated)
    if args.json:
        args.json.write_text(json.dumps(summary))
    s = series(summary)
    near = s["range"] < 2.0
    far = s["range"] >= 3.0
    print(
        json.dumps(
            {
                "frames_seen": int(len(s["t"])),
                "sent": int(s["sent"].sum()),
                "error_mm_median_far_ge_3m": float(1e3 * np.nanmedian(s["error"][far])) if far.any() else None,
                "error_mm_median_near_lt_2m": float(1e3 * np.nanmedian(s["error"][near])) if near.any() else None,
                "fell": summary["fell"],
                "bar_clearance_m": summary.get("bar_clearance_m"),
                "real_time_factor": summary["real_time_factor"],
            },
            indent=1,
        )
    )
    if args.plot:
        plot(summary, args.plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
