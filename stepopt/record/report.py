"""The paper's figures from a recorded session, as PNGs and an ``index.html`` (matplotlib, Agg).

======================  ==================================================================  ===========
file                    shows                                                               paper
======================  ==================================================================  ===========
``walk.png``            top view: the plans as they changed, executed footprints, obstacles  Fig. 8
``balance.png``         CoM, planned and measured ZMP against the support polygon over time
``solve_times.png``     solve times: timeline and histogram
``perceived_bar.png``   perceived bar position over time against the truth (if perceived)   Fig. 11
``final_posture.png``   the final posture, rendered by PyBullet from the recorded joints    Fig. 12–13
======================  ==================================================================  ===========

A figure whose data the session lacks is skipped, and :attr:`Report.skipped` says why.
"""

from __future__ import annotations

import html
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from stepopt.geometry.footprint import FootSize
from stepopt.geometry.obstacles import Bar, Box, Obstacle
from stepopt.record.errors import RecordingError
from stepopt.record.series import SessionSeries, load_series
from stepopt.robot import Robot
from stepopt.scene import HandGoal, Scene, StanceGoal

SIDE_COLORS = {"left": "#1f77b4", "right": "#d62728"}
DPI = 110


@dataclass(frozen=True)
class Figure:
    """One written figure: file name (in the report directory), title, caption."""

    file: str
    title: str
    caption: str


@dataclass(frozen=True)
class Report:
    """What :func:`write_report` wrote: the figures, the ones skipped (name -> reason), the index page."""

    directory: Path
    figures: tuple[Figure, ...]
    skipped: dict[str, str] = field(default_factory=dict)

    @property
    def index(self) -> Path:
        return self.directory / "index.html"


class _Skip(Exception):
    """The session lacks what a figure needs (the message says what)."""


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _ground_polygon(o: Obstacle) -> np.ndarray:
    """Exterior (k, 2) of an obstacle's exact ground region [m] (the core buffered by its radius)."""
    shape = o.ground_shape()
    if o.ground_radius > 0:
        shape = shape.buffer(o.ground_radius, quad_segs=16)
    return np.asarray(shape.exterior.coords)


def _draw_obstacles(ax: Any, obstacles: tuple[Obstacle, ...], faded: bool) -> None:
    from matplotlib.patches import Polygon

    for o in obstacles:
        color = "#ff7f0e" if isinstance(o, Bar) else "#8c564b" if isinstance(o, Box) else "0.25"
        if faded:
            ax.add_patch(Polygon(_ground_polygon(o), closed=True, fill=False, ls="--", ec=color, lw=0.8, alpha=0.7))
        else:
            ax.add_patch(Polygon(_ground_polygon(o), closed=True, fc=color, ec=color, alpha=0.75))


def _foot(series: SessionSeries) -> FootSize:
    return series.scenes[-1][2].foot if series.scenes else FootSize()


def _planned_scenes(series: SessionSeries) -> list[Scene]:
    """The scenes of the requests that got a plan (a probe that failed is not part of the walk)."""
    planned = {p.request_id for p in series.plans}
    return [sc for _, rid, sc in series.scenes if rid in planned]


def plot_walk(series: SessionSeries, path: Path) -> Figure:
    """Top view of the walk (the paper's Fig. 8)."""
    if not series.plans and not series.executed:
        raise _Skip("no plan replies and no executed steps")
    plt = _pyplot()
    from matplotlib.patches import Polygon

    foot = _foot(series)
    fig, ax = plt.subplots(figsize=(12, 4.5), dpi=DPI)
    walk_scenes = _planned_scenes(series)
    history = series.obstacles or ([(0.0, walk_scenes[-1].obstacles)] if walk_scenes else [])
    for i, (_, obstacles) in enumerate(history):
        _draw_obstacles(ax, obstacles, faded=i < len(history) - 1)
    cmap = plt.get_cmap("viridis")
    n = len(series.plans)
    for k, p in enumerate(series.plans):
        c = cmap(0.15 + 0.7 * k / max(1, n - 1))
        for f in p.footsteps[p.committed :]:
            ax.add_patch(Polygon(foot.corners(f.pose), closed=True, fill=False, ec=c, lw=0.8, alpha=0.8))
        ax.plot(
            [],
            [],
            color=c,
            lw=1.5,
            label=f"plan {k + 1} (t = {p.t:.1f} s, {len(p.footsteps)} steps, {p.committed} committed)",
        )
    for _, _, _, measured, side in series.executed:
        ax.add_patch(Polygon(foot.corners(measured), closed=True, fc=SIDE_COLORS[side], ec="k", lw=0.5, alpha=0.45))
    if series.executed:
        ax.plot([], [], "s", color="0.4", alpha=0.6, label="executed footprints (blue left, red right)")
    points = [f.pose[:2] for p in series.plans for f in p.footsteps] + [m[:2] for *_, m, _ in series.executed]
    if walk_scenes:
        first = walk_scenes[0]
        for side, pose in (("left", first.left), ("right", first.right)):
            ax.add_patch(Polygon(first.foot.corners(pose), closed=True, fill=False, ls=":", ec=SIDE_COLORS[side]))
            points.append(pose[:2])
        goals = {(s.goal.x, s.goal.y) for s in walk_scenes if isinstance(s.goal, StanceGoal)}
        goals |= {(s.goal.point[0], s.goal.point[1]) for s in walk_scenes if isinstance(s.goal, HandGoal)}
        for gx, gy in sorted(goals):
            ax.plot(gx, gy, "k*", ms=11)
            points.append(np.array([gx, gy]))
    lo, hi = np.min(points, axis=0) - 0.4, np.max(points, axis=0) + 0.4
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.3)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="upper left", fontsize=7, framealpha=0.8)
    ax.set_title(
        "Walk seen from above: plans as they changed, executed footprints, obstacles (dashed: earlier positions)",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return Figure(
        path.name,
        "Walk (top view)",
        f"{n} plans (outlines of their steps not yet committed, light to dark in time), "
        f"{len(series.executed)} executed footprints (filled), obstacles as simulated "
        "(dashed: where they were before they moved), start stance dotted, goals as stars. "
        "The paper's Fig. 8.",
    )


def plot_balance(series: SessionSeries, path: Path) -> Figure:
    """CoM, planned and measured ZMP against the support polygon over time."""
    s = series.state
    if s is None:
        raise _Skip("no robot state (/stepopt/robot/state)")
    plt = _pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(10, 7), dpi=DPI, sharex=True)
    for k, (ax, name) in enumerate(zip(axes[:2], ("x", "y"), strict=True)):
        ax.fill_between(
            s.t, s.support_min[:, k], s.support_max[:, k], color="0.85", step="mid", label="support polygon (extent)"
        )
        ax.plot(s.t, s.zmp_planned[:, k], "--", color="#9467bd", lw=1.0, label="planned ZMP")
        ax.plot(s.t, s.zmp[:, k], color="#9467bd", lw=0.8, alpha=0.8, label="measured ZMP")
        ax.plot(s.t, s.com[:, k], color="#2ca02c", lw=1.2, label="measured CoM")
        ax.plot(s.t, s.com_planned[:, k], ":", color="#2ca02c", lw=1.0, label="planned CoM")
        ax.set_ylabel(f"{name} [m]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="upper left", fontsize=7, ncol=3)
    axes[2].plot(s.t, 1e3 * s.zmp_error, color="k", lw=0.8)
    axes[2].set_ylabel("|ZMP error| [mm]")
    axes[2].set_xlabel("session time [s]")
    axes[2].grid(True, alpha=0.3)
    fig.suptitle("CoM and ZMP against the support polygon", fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    err = s.zmp_error[np.isfinite(s.zmp_error)]
    stat = f"median {1e3 * np.median(err):.1f} mm, max {1e3 * np.max(err):.1f} mm" if len(err) else "no measured ZMP"
    return Figure(
        path.name,
        "CoM and ZMP",
        f"x and y of the measured and planned CoM and ZMP over {len(s.t)} "
        f"control cycles, inside the extent of the support polygon (grey); ZMP error {stat}.",
    )


def plot_solve_times(series: SessionSeries, path: Path) -> Figure:
    """Solve times: timeline and histogram."""
    st = series.stats
    if st is None or len(st.get("t", ())) == 0:
        raise _Skip("no solve stats (/stepopt/plan/stats)")
    plt = _pyplot()
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4), dpi=DPI, gridspec_kw={"width_ratios": [2, 1]})
    ok, warm, built = st["ok"], st["warm"], st["built"] > 0
    a.plot(st["t"], st["total_ms"], ".", color="0.6", ms=4, label="whole call (total_ms)")
    for mask, marker, label in ((ok & warm, "o", "warm"), (ok & ~warm, "s", "cold"), (~ok, "x", "error")):
        if mask.any():
            a.plot(st["t"][mask], st["solve_ms"][mask], marker, ms=5, ls="none", label=f"solver, {label}")
    if built.any():
        a.plot(
            st["t"][built], st["solve_ms"][built], "o", mfc="none", mec="r", ms=9, ls="none", label="an NLP was built"
        )
    a.set_xlabel("session time [s]")
    a.set_ylabel("time [ms]")
    a.set_yscale("log")
    a.grid(True, alpha=0.3, which="both")
    a.legend(fontsize=7)
    b.hist(st["solve_ms"][ok], bins=min(30, max(5, int(ok.sum()))), color="#1f77b4")
    b.set_xlabel("solve_ms [ms]")
    b.set_ylabel("plans")
    from matplotlib.ticker import MaxNLocator

    b.yaxis.set_major_locator(MaxNLocator(integer=True))
    b.grid(True, alpha=0.3)
    fig.suptitle("Solve times", fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    solved = st["solve_ms"][ok]
    stat = (
        f"median {np.median(solved):.2f} ms, p99 {np.percentile(solved, 99):.2f} ms, max {solved.max():.2f} ms"
        if len(solved)
        else "no plan solved"
    )
    return Figure(
        path.name,
        "Solve times",
        f"{len(st['t'])} planning calls ({int(ok.sum())} plans); solver time "
        f"{stat}. Left: per call in session time (log scale); right: histogram.",
    )


def plot_perceived_bar(series: SessionSeries, path: Path) -> Figure:
    """Perceived bar position over time against the truth (the paper's Fig. 11)."""
    if series.perceived_bar is None:
        raise _Skip("no perceived bar (/stepopt/perception/objects with kind 'bar')")
    t, xy, index = series.perceived_bar
    plt = _pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(10, 5), dpi=DPI, sharex=True)
    truth_t: list[float] = []
    truth_xy: list[np.ndarray] = []
    for tt, obstacles in series.obstacles:
        i = int(index[0])
        bar = obstacles[i] if 0 <= i < len(obstacles) else None
        if isinstance(bar, Bar):
            truth_t.append(tt)
            truth_xy.append(bar.pose[:2])
    t_end = max(float(t.max()), truth_t[-1] if truth_t else 0.0, series.t_end)
    seen = set(np.round(t, 6))
    unseen = np.array([f for f in series.perception_t if round(float(f), 6) not in seen])
    for k, (ax, name) in enumerate(zip(axes, ("x", "y"), strict=True)):
        ax.plot(t, xy[:, k], ".", ms=4, color="#17becf", label="perceived")
        if len(unseen):  # ticks along the bottom of the axes (y in axes coordinates)
            ax.plot(
                unseen,
                np.full(len(unseen), 0.03),
                "|",
                ms=8,
                color="0.55",
                transform=ax.get_xaxis_transform(),
                label="frame without the bar (not in view or lost)",
            )
        if truth_t:
            times = np.array([*truth_t, t_end])
            vv = np.array([p[k] for p in truth_xy] + [truth_xy[-1][k]])
            ax.step(times, vv, where="post", color="k", lw=1.2, label="truth (simulation)")
        ax.set_ylabel(f"bar centre {name} [m]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7)
    axes[1].set_xlabel("session time [s]")
    fig.suptitle("Bar position: perceived against the truth", fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Figure(
        path.name,
        "Perceived bar",
        f"{len(t)} estimates of the bar's centre against where the "
        f"simulation had it; {len(unseen)} frames without the bar (grey ticks). The paper's Fig. 11.",
    )


def plot_final_posture(series: SessionSeries, path: Path, robot: Robot | None) -> Figure:
    """The final posture rendered by PyBullet (the paper's Fig. 12–13)."""
    if series.state is None:
        raise _Skip("no robot state (/stepopt/robot/state) to take the joint angles from")
    if not series.scenes:
        raise _Skip("no plan request to take the scene from")
    from stepopt.record.render import configuration, render_posture
    from stepopt.robot import load_robot

    robot = robot or load_robot()
    last = series.state.last
    q = configuration(robot, last["base"], last["joint_names"], last["joint_positions"])
    walk_scenes = _planned_scenes(series)
    scene = walk_scenes[-1] if walk_scenes else series.scenes[-1][2]
    if series.obstacles:
        scene = scene.with_obstacles(series.obstacles[-1][1])
    image = render_posture(robot, q, scene)
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 6), dpi=DPI)
    ax.imshow(image)
    ax.set_axis_off()
    grasp = isinstance(scene.goal, HandGoal)
    ax.set_title(
        f"{'Grasp' if grasp else 'Final'} posture at t = {series.state.t[-1]:.1f} s "
        "(recorded joint angles, PyBullet TinyRenderer)",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Figure(
        path.name,
        "Final posture",
        f"The robot at its last recorded state"
        f"{', reaching for the ball' if grasp else ''}, rendered from the recorded base pose and "
        f"{len(last['joint_names'])} joint angles. The paper's Fig. 12–13.",
    )


def _index_html(series: SessionSeries, figures: list[Figure], skipped: dict[str, str]) -> str:
    esc = html.escape
    rows = "".join(f"<tr><th>{esc(k)}</th><td>{esc(v)}</td></tr>" for k, v in sorted(series.session.items()))
    body = "".join(
        f'<figure><img src="{esc(f.file)}" alt="{esc(f.title)}"><figcaption><b>{esc(f.title)}.'
        f"</b> {esc(f.caption)}</figcaption></figure>"
        for f in figures
    )
    missing = "".join(f"<li>{esc(k)}: {esc(v)}</li>" for k, v in skipped.items())
    return (
        f'<!doctype html><html><head><meta charset="utf-8"><title>stepopt session {esc(series.path.name)}'
        "</title><style>body{font-family:sans-serif;max-width:1100px;margin:auto}img{max-width:100%}"
        "figure{margin:2em 0}th{text-align:left;padding-right:1em}</style></head><body>"
        f"<h1>Session {esc(series.path.name)}</h1><table>{rows}</table>{body}"
        + (f"<h2>Not drawn</h2><ul>{missing}</ul>" if missing else "")
        + "</body></html>\n"
    )


def write_report(session: str | Path, out_dir: str | Path, robot: Robot | None = None, render: bool = True) -> Report:
    """Draw every figure the session has data for into ``out_dir`` (created), with an ``index.html``.

    Args:
        session: A session file.
        out_dir: Output directory.
        robot: The robot for the rendering (default: the bundled one).
        render: Render the final posture with PyBullet.

    Raises:
        RecordingError: unreadable session or output directory.
    """
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise RecordingError(f"cannot create {out}: {e.strerror}") from None
    series = load_series(session)
    makers: list[tuple[str, Callable[[SessionSeries, Path], Figure]]] = [
        ("walk.png", plot_walk),
        ("balance.png", plot_balance),
        ("solve_times.png", plot_solve_times),
        ("perceived_bar.png", plot_perceived_bar),
    ]
    if render:
        makers.append(("final_posture.png", lambda s, p: plot_final_posture(s, p, robot)))
    figures: list[Figure] = []
    skipped: dict[str, str] = {}
    for name, make in makers:
        try:
            figures.append(make(series, out / name))
        except _Skip as e:
            skipped[name] = str(e)
    (out / "index.html").write_text(_index_html(series, figures, skipped), encoding="utf-8")
    return Report(out, tuple(figures), skipped)
