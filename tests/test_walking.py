"""Properties of the walking pattern generator a controller would notice."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from stepopt.config import ConfigError
from stepopt.footsteps.step import Footstep
from stepopt.geometry.footprint import FootSize
from stepopt.walking import (
    CommittedStepError,
    GaitParams,
    PatternGenerator,
    Stance,
    SupportPhase,
    SwingArc,
    WalkingError,
    WalkTrajectory,
    generate_walk,
    preview_gains,
    run,
)
from stepopt.walking.batch import PHASE_CODES
from stepopt.walking.plot import plot_walk

HALF_WIDTH = 0.095  # [m] half of the 0.19 m feet separation


def _step(d: dict) -> Footstep:
    """The footstep of a plan dict (theta defaults to 0)."""
    return Footstep(d["side"], float(d["x"]), float(d["y"]), float(d.get("theta", 0.0)))


def arcs_of(steps: list[dict]) -> list[SwingArc | None]:
    """The swing arcs that plan dicts ask for with ``step_height`` [m] and ``clearance`` [m]."""
    return [
        SwingArc(height=d["step_height"], clearance=d.get("clearance", 0.0)) if "step_height" in d else None
        for d in steps
    ]


SOLE = FootSize(0.24, 0.14)
PARAMS = GaitParams()


def footprints_from_centres(centres: list[tuple[str, float, float, float]]) -> list[dict]:
    """Plan dicts for steps whose stance centre is (x, y, theta): the sole sits ±HALF_WIDTH across it."""
    out = []
    for side, x, y, th in centres:
        s = 1.0 if side == "left" else -1.0
        out.append(
            {"side": side, "x": x - s * HALF_WIDTH * math.sin(th), "y": y + s * HALF_WIDTH * math.cos(th), "theta": th}
        )
    return out


def alternate(n: int, first: str = "right") -> list[str]:
    other = {"left": "right", "right": "left"}
    sides = [first]
    for _ in range(n - 1):
        sides.append(other[sides[-1]])
    return sides


def straight_walk(n: int = 8, dx: float = 0.2) -> list[dict]:
    """n-1 steps forward by dx, then the last foot joins the previous one."""
    sides = alternate(n)
    return footprints_from_centres([(s, dx * min(i + 1, n - 1), 0.0, 0.0) for i, s in enumerate(sides)])


def turning_walk(n: int = 10, dx: float = 0.12, dth: float = 0.2, x0: float = 0.0, first: str = "left") -> list[dict]:
    """Walk on an arc from stance centre (x0, 0, 0): the centre advances dx and turns dth per step."""
    sides = alternate(n, first=first)
    centres, x, y, th = [], x0, 0.0, 0.0
    for i, s in enumerate(sides):
        if i < n - 1:
            th += dth
            x += dx * math.cos(th)
            y += dx * math.sin(th)
        centres.append((s, x, y, th))
    return footprints_from_centres(centres)


def lateral_walk(pairs: int = 4, dy: float = 0.1) -> list[dict]:
    """Side-step to the left: left foot out by dy, then right foot follows."""
    centres = []
    for k in range(pairs):
        centres += [("left", 0.0, dy * (k + 1), 0.0), ("right", 0.0, dy * (k + 1), 0.0)]
    return footprints_from_centres(centres)


WALKS = {"straight": straight_walk(), "turning": turning_walk(), "lateral": lateral_walk()}


@pytest.fixture(scope="module")
def trajectories() -> dict[str, WalkTrajectory]:
    return {name: generate_walk(Stance.from_pose(), steps, PARAMS) for name, steps in WALKS.items()}


def support_hull(traj: WalkTrajectory, k: int) -> ConvexHull:
    """Convex hull of the soles on the ground at sample k."""
    feet = {"left": traj.left[k], "right": traj.right[k]}
    phase = traj.phase[k]
    on_ground = [s for s in feet if phase == PHASE_CODES[SupportPhase.DOUBLE] or phase == PHASE_CODES[SupportPhase(s)]]
    pts = np.vstack([SOLE.corners(np.array([feet[s][0], feet[s][1], feet[s][3]])) for s in on_ground])
    return ConvexHull(pts)


def inside(hull: ConvexHull, p: np.ndarray, tol: float = 1e-9) -> bool:
    return bool(np.all(hull.equations[:, :2] @ p + hull.equations[:, 2] <= tol))


@pytest.mark.parametrize("name", list(WALKS))
def test_zmp_tracks_reference_after_first_step(trajectories, name):
    traj = trajectories[name]
    after = traj.t >= traj.lift_off[1]
    err = np.linalg.norm(traj.zmp - traj.zmp_ref, axis=1)[after]
    assert np.sqrt(np.mean(err**2)) < 0.01


@pytest.mark.parametrize("name", list(WALKS))
def test_zmp_stays_in_support_polygon(trajectories, name):
    traj = trajectories[name]
    ok = [inside(support_hull(traj, k), traj.zmp[k]) for k in range(len(traj.t))]
    assert np.mean(ok) >= 0.95


@pytest.mark.parametrize("name", list(WALKS))
def test_zmp_reference_stays_in_support_polygon(trajectories, name):
    traj = trajectories[name]
    assert all(inside(support_hull(traj, k), traj.zmp_ref[k], 1e-6) for k in range(len(traj.t)))


@pytest.mark.parametrize("name", list(WALKS))
def test_com_ends_at_rest_over_final_stance_midpoint(trajectories, name):
    traj = trajectories[name]
    final = {f["side"]: f for f in WALKS[name][-2:]}
    mid = np.array([(final["left"]["x"] + final["right"]["x"]) / 2, (final["left"]["y"] + final["right"]["y"]) / 2])
    assert np.linalg.norm(traj.com[-1, :2] - mid) < 1e-3
    assert np.linalg.norm(traj.com_vel[-1]) < 1e-3
    assert traj.com[-1, 2] == PARAMS.com_height


@pytest.mark.parametrize("name", list(WALKS))
def test_swing_feet_leave_and_land_on_footprints_at_rest(trajectories, name):
    traj = trajectories[name]
    steps = [_step(d) for d in WALKS[name]]
    for i, f in enumerate(steps):
        pose, vel = (traj.left, traj.left_vel) if f.side == "left" else (traj.right, traj.right_vel)
        k_lo = int(np.argmin(np.abs(traj.t - traj.lift_off[i])))
        k_td = int(np.argmin(np.abs(traj.t - traj.lift_off[i] - PARAMS.single_support)))
        prev = next((s for s in reversed(steps[:i]) if s.side == f.side), Stance.from_pose().foot(f.side))
        np.testing.assert_allclose(pose[k_lo], [prev.x, prev.y, 0.0, prev.theta], atol=1e-12)
        np.testing.assert_allclose(pose[k_td], [f.x, f.y, 0.0, f.theta], atol=1e-12)
        np.testing.assert_allclose(vel[k_lo], 0.0, atol=1e-12)
        np.testing.assert_allclose(vel[k_td], 0.0, atol=1e-12)
        # the sample just after lift-off / before touch-down moves slowly (smooth start and stop)
        assert np.linalg.norm(vel[k_lo + 1, :3]) < 0.02
        assert np.linalg.norm(vel[k_td - 1, :3]) < 0.02
        assert pose[k_lo:k_td, 2].max() == pytest.approx(PARAMS.step_height, abs=1e-4)
        assert np.all(pose[k_td:, :2][traj.step_index[k_td:] < i + 2] == pose[k_td, :2])


def test_swing_velocity_is_the_derivative_of_the_pose(trajectories):
    traj = trajectories["turning"]
    dt = PARAMS.dt
    for pose, vel in ((traj.left, traj.left_vel), (traj.right, traj.right_vel)):
        fd = np.diff(pose, axis=0) / dt
        mean_v = 0.5 * (vel[1:] + vel[:-1])
        assert np.max(np.abs(fd - mean_v)) < 0.02 * np.max(np.abs(vel)) + 1e-9


def test_high_arc_reaches_its_height_and_holds_clearance_while_moving():
    steps = straight_walk(4, 0.3)
    steps[1] = {**steps[1], "step_height": 0.25, "clearance": 0.2}
    traj = generate_walk(Stance.from_pose(), steps, PARAMS, arcs_of(steps))
    k = (traj.step_index == 1) & (traj.phase == PHASE_CODES[SupportPhase.RIGHT])
    left = traj.left[k]
    start, end = left[0, :2], left[-1, :2]
    moving = (np.linalg.norm(left[:, :2] - start, axis=1) > 1e-9) & (np.linalg.norm(left[:, :2] - end, axis=1) > 1e-9)
    assert left[:, 2].max() == pytest.approx(0.25, abs=1e-4)
    assert moving.sum() > 10
    assert left[moving, 2].min() >= 0.2 - 1e-9
    np.testing.assert_allclose(
        traj.left[-1, :3],
        [steps[-1]["x"] if steps[-1]["side"] == "left" else steps[-2]["x"], HALF_WIDTH, 0.0],
        atol=1e-12,
    )


def test_support_phase_and_step_index_follow_the_schedule():
    pg = PatternGenerator(Stance.from_pose(), straight_walk(4), PARAMS)
    samples = run(pg)
    by_t = {round(s.t / PARAMS.dt): s for s in samples}
    lo = pg.schedule.lift_off
    assert by_t[0].phase is SupportPhase.DOUBLE and by_t[0].step_index == -1
    for i, f in enumerate(pg.footsteps):
        mid = by_t[round((lo[i] + PARAMS.single_support / 2) / PARAMS.dt)]
        assert mid.phase.value != f.side and mid.phase is not SupportPhase.DOUBLE
        assert mid.step_index == i
        ds = by_t[round((lo[i] + PARAMS.single_support + PARAMS.double_support / 2) / PARAMS.dt)]
        assert ds.phase is SupportPhase.DOUBLE and ds.step_index == i


def increments(samples, attr: str) -> np.ndarray:
    v = np.array([getattr(s, attr) for s in samples])
    return np.linalg.norm(np.diff(v, axis=0), axis=1)


@pytest.mark.parametrize("t_change", [0.5, 2.1, 2.9, 4.45])
def test_replacing_future_footprints_keeps_com_continuous(t_change):
    pg = PatternGenerator(Stance.from_pose(), straight_walk(8), PARAMS)
    samples = run(pg, until=t_change)
    nc = pg.n_committed
    # from the current stance centre (0.2 nc, 0), turn right instead of going straight
    first = "right" if nc == 0 or pg.footsteps[nc - 1].side == "left" else "left"
    new = turning_walk(8, 0.15, -0.15, x0=0.2 * nc, first=first)
    pg.update_footprints(new)
    k_change = len(samples) - 1
    samples += run(pg)[1:]
    assert pg.footsteps[nc:] == tuple(_step(d) for d in new)
    for attr in ("com", "com_vel"):
        d = increments(samples, attr)
        around = d[k_change - 2 : k_change + 3]
        rest = np.delete(d, np.arange(k_change - 10, k_change + 10))
        assert around.max() <= 1.05 * rest.max(), attr
    # the new plan is walked: the swing foot lands on the new footprints
    last = _step(new[-1])
    foot = samples[-1].foot(last.side)
    np.testing.assert_allclose(foot.as_array(), [last.x, last.y, 0.0, last.theta], atol=1e-12)


def test_resending_committed_steps_unchanged_is_accepted():
    steps = straight_walk(8)
    pg = PatternGenerator(Stance.from_pose(), steps, PARAMS)
    run(pg, until=2.5)
    nc = pg.n_committed
    assert nc >= 2
    assert pg.committed_steps() == [_step(d) for d in steps[:nc]]
    new = steps[:nc] + [{**d, "y": d["y"] + 0.02} for d in steps[nc:]]
    pg.update_footprints({"footsteps": new}, start_index=0)
    assert pg.footsteps[nc].y == pytest.approx(steps[nc]["y"] + 0.02)


def test_a_started_step_cannot_be_changed():
    steps = straight_walk(8)
    pg = PatternGenerator(Stance.from_pose(), steps, PARAMS)
    run(pg, until=PARAMS.initial_double_support + PARAMS.step_period + 0.1)  # step 1 in the air
    assert pg.n_committed == 2
    before = pg.footsteps
    changed = [dict(d) for d in steps]
    changed[1]["x"] += 0.05
    with pytest.raises(CommittedStepError, match="step 1 has started") as exc:
        pg.update_footprints(changed, start_index=0)
    assert exc.value.index == 1
    with pytest.raises(CommittedStepError):
        pg.update_footprints(steps[:1], start_index=0)  # would drop started step 1
    assert pg.footsteps == before  # a refused update changes nothing


def test_update_must_keep_sides_alternating():
    steps = straight_walk(8)
    pg = PatternGenerator(Stance.from_pose(), steps, PARAMS)
    run(pg, until=1.5)
    last_side = pg.committed_steps()[-1].side
    with pytest.raises(WalkingError, match="sides must alternate"):
        pg.update_footprints([{**steps[1], "side": last_side}])
    with pytest.raises(WalkingError, match="sides must alternate"):
        PatternGenerator(Stance.from_pose(), [steps[0], steps[0]], PARAMS)


def test_extending_a_finished_walk_starts_again_smoothly():
    pg = PatternGenerator(Stance.from_pose(), straight_walk(2), PARAMS)
    samples = run(pg)
    k_change = len(samples) - 1
    pg.update_footprints(footprints_from_centres([("right", 0.4, 0.0, 0.0), ("left", 0.4, 0.0, 0.0)]))
    assert pg.schedule.lift_off[-2] >= pg.t + PARAMS.initial_double_support - 1e-9
    samples += run(pg)[1:]
    assert np.linalg.norm(samples[-1].com[:2] - [0.4, 0.0]) < 1e-3
    d = increments(samples, "com_vel")
    assert d[k_change - 2 : k_change + 3].max() <= d.max()


def test_gains_are_computed_once_per_parameter_set():
    preview_gains.cache_clear()
    a = PatternGenerator(Stance.from_pose(), straight_walk(2), GaitParams())
    b = PatternGenerator(Stance.from_pose(x=1.0), straight_walk(3), GaitParams())
    assert preview_gains.cache_info().misses == 1
    c = PatternGenerator(Stance.from_pose(), straight_walk(2), GaitParams(r_jerk=1e-5))
    assert preview_gains.cache_info().misses == 2
    assert a._ctrl.gains is b._ctrl.gains
    assert c._ctrl.gains is not a._ctrl.gains


def test_walk_far_from_origin_is_the_same_walk_shifted():
    steps = straight_walk(4)
    far = [{**d, "x": d["x"] + 50.0, "y": d["y"] - 30.0} for d in steps]
    near = generate_walk(Stance.from_pose(), steps, PARAMS)
    away = generate_walk(Stance.from_pose(50.0, -30.0), far, PARAMS)
    np.testing.assert_allclose(away.com[:, :2] - [50.0, -30.0], near.com[:, :2], atol=1e-6)


def test_plan_json_and_scene_stance_are_accepted():
    plan = {"footsteps": straight_walk(4)}
    start = {"left": {"x": 0.0, "y": HALF_WIDTH, "theta": 0.0}, "right": {"x": 0.0, "y": -HALF_WIDTH, "theta": 0.0}}
    a = generate_walk(start, plan, PARAMS)
    b = generate_walk(Stance.from_pose(), [_step(d) for d in plan["footsteps"]], PARAMS)
    np.testing.assert_array_equal(a.com, b.com)
    with pytest.raises(WalkingError, match=r"footsteps\[0\]\.side"):
        generate_walk(start, [{"side": "middle", "x": 0.0, "y": 0.0}], PARAMS)


def test_gait_params_refuse_nonsense():
    with pytest.raises(WalkingError, match="double_support_fraction"):
        GaitParams(double_support_fraction=1.2)
    with pytest.raises(ConfigError, match=r"gait\.step_lenght: unknown option; did you mean"):
        GaitParams.from_dict({"step_lenght": 0.2})
    with pytest.raises(WalkingError, match="clearance"):
        SwingArc(height=0.1, clearance=0.2)
    assert GaitParams.from_dict({"double_support_fraction": 0.3}).double_support == pytest.approx(0.24)


def test_plot_draws_a_walk(trajectories, tmp_path):
    fig = plot_walk(trajectories["turning"])
    out = tmp_path / "walk.png"
    fig.savefig(out)
    assert out.stat().st_size > 10_000
    assert len(fig.axes[0].patches) == 2 + len(WALKS["turning"])


# --- steps that cross a bar ---------------------------------------------------------------

BAR_ARC = {"step_height": 0.13, "clearance": 0.10}


def crossing_walk() -> list[dict]:
    """Feet together, a 0.38 m stride over a bar with each foot (high arcs), feet together again."""
    steps = footprints_from_centres(
        [
            ("right", 0.05, 0.0, 0.0),
            ("left", 0.05, 0.0, 0.0),
            ("right", 0.25, 0.0, 0.0),
            ("left", 0.45, 0.0, 0.0),
            ("right", 0.45, 0.0, 0.0),
            ("left", 0.5, 0.0, 0.0),
        ]
    )
    # centres 0.05 -> 0.45: the sole centres move 0.40 m; steps 3 (left) and 4 (right) swing over x = 0.3
    steps[2] = {**steps[2], "x": 0.1}
    for i in (3, 4):
        steps[i] = {**steps[i], **BAR_ARC}
    return steps


@pytest.fixture(scope="module")
def crossing() -> WalkTrajectory:
    return generate_walk(Stance.from_pose(), crossing_walk(), PARAMS, arcs_of(crossing_walk()))


def test_crossing_steps_are_slower_and_ordinary_steps_keep_the_period(crossing):
    pg = PatternGenerator(Stance.from_pose(), crossing_walk(), PARAMS, arcs_of(crossing_walk()))
    sched = pg.schedule
    ss = sched.touch_down - sched.lift_off
    np.testing.assert_allclose(
        ss, [PARAMS.single_support] * 3 + [PARAMS.crossing_single_support] * 2 + [PARAMS.single_support]
    )
    ds = sched.lift_off[1:] - sched.touch_down[:-1]
    np.testing.assert_allclose(
        ds, [PARAMS.double_support, PARAMS.double_support] + [PARAMS.crossing_double_support] * 3
    )
    # the swing foot still lands on its footprint, at rest, at the (later) touch-down
    for i in (3, 4):
        f = _step(crossing_walk()[i])
        k = int(np.argmin(np.abs(crossing.t - sched.touch_down[i])))
        pose, vel = (crossing.left, crossing.left_vel) if f.side == "left" else (crossing.right, crossing.right_vel)
        np.testing.assert_allclose(pose[k], [f.x, f.y, 0.0, f.theta], atol=1e-12)
        np.testing.assert_allclose(vel[k], 0.0, atol=1e-12)


def test_crossing_zmp_rolls_forward_inside_the_support_sole(crossing):
    assert all(inside(support_hull(crossing, k), crossing.zmp_ref[k], 1e-6) for k in range(len(crossing.t)))
    for i in (3, 4):
        k = (crossing.step_index == i) & (crossing.phase != PHASE_CODES[SupportPhase.DOUBLE])
        x = crossing.zmp_ref[k, 0]
        assert x[-1] - x[0] == pytest.approx(PARAMS.crossing_zmp_front, abs=2e-3)
        assert np.all(np.diff(x) >= -1e-12)
    err = np.linalg.norm(crossing.zmp - crossing.zmp_ref, axis=1)[crossing.t >= crossing.lift_off[1]]
    assert np.sqrt(np.mean(err**2)) < 0.01


def test_com_is_lowered_smoothly_around_crossing_steps_only(crossing, trajectories):
    z = crossing.com[:, 2]
    low = PARAMS.com_height - PARAMS.crossing_com_lowering
    for i in (3, 4):
        k = (crossing.step_index == i) & (crossing.phase != PHASE_CODES[SupportPhase.DOUBLE])
        np.testing.assert_allclose(z[k], low, atol=1e-12)
    assert z[0] == z[-1] == PARAMS.com_height
    dz = np.diff(z) / PARAMS.dt
    np.testing.assert_allclose(dz, 0.5 * (crossing.com_vel[1:, 2] + crossing.com_vel[:-1, 2]), atol=2e-3)
    assert np.max(np.abs(crossing.com_acc[:, 2])) < 1.0  # [m/s²]: a slow bend of the knees
    assert np.all(trajectories["straight"].com[:, 2] == PARAMS.com_height)


@pytest.mark.parametrize("ahead", [0.05, 2.0])
def test_a_replan_that_adds_a_crossing_keeps_the_com_continuous(ahead):
    """A step that now crosses a bar is slowed down only if its lift-off is beyond the preview
    window; inside it (here: in the double support just before it) its timing is kept."""
    steps = straight_walk(10)
    pg = PatternGenerator(Stance.from_pose(), steps, PARAMS)
    t_change = float(pg.schedule.touch_down[2]) + 0.05
    samples = run(pg, until=t_change)
    assert pg.n_committed == 3
    i = 3 if ahead < 1.0 else 6  # the step that gets a high arc
    assert (pg.schedule.lift_off[i] - pg.t > PARAMS.preview_horizon) == (ahead > 1.0)
    new = [dict(d) for d in steps]
    new[i] = {**new[i], **BAR_ARC}
    before = pg.schedule
    pg.update_footprints(new, start_index=0, arcs=arcs_of(new))
    sched = pg.schedule
    np.testing.assert_array_equal(sched.lift_off[:i], before.lift_off[:i])
    expected = PARAMS.single_support if ahead < 1.0 else PARAMS.crossing_single_support
    assert sched.touch_down[i] - sched.lift_off[i] == pytest.approx(expected)
    k_change = len(samples) - 1
    samples += run(pg)[1:]
    for attr in ("com", "com_vel"):
        d = increments(samples, attr)
        assert (
            d[k_change - 2 : k_change + 3].max() <= 1.05 * np.delete(d, np.arange(k_change - 10, k_change + 10)).max()
        )
    assert samples[-1].foot(new[i]["side"]).position[2] == 0.0


def test_gait_params_refuse_nonsense_crossing_timing():
    with pytest.raises(WalkingError, match="crossing_single_support"):
        GaitParams(crossing_single_support=0.0)
    with pytest.raises(WalkingError, match="crossing_com_lowering"):
        GaitParams(crossing_com_lowering=1.0)
    with pytest.raises(WalkingError, match="crossing_zmp_front"):
        GaitParams(crossing_zmp_front=-0.01)


# --- foothold correction --------------------------------------------------------------------


def _pose(f) -> np.ndarray:
    return np.array([f.position[0], f.position[1], f.yaw])


def _landings_under_slip(enabled: bool) -> tuple[np.ndarray, list[dict], np.ndarray]:
    """Walk 8 steps with a 'robot' that is the commanded model shifted by a slip S growing while
    a sole stands alone (measured soles = S ∘ command); the soles' poses 0.1 s after each touch-down."""
    from stepopt.geometry.se2 import compose
    from stepopt.walking.foothold import FootholdCorrection, FootholdParams

    steps = straight_walk(8, 0.25)
    pg = PatternGenerator(Stance.from_pose(), steps, PARAMS)
    fh = FootholdCorrection(FootholdParams(enabled=enabled), PARAMS.dt)
    slip_rate = np.array([0.004, 0.006, 0.004])  # [m/s, m/s, rad/s]
    S = np.zeros(3)
    cmd = pg.sample()
    real = {s: _pose(cmd.foot(s)) for s in ("left", "right")}
    landed: dict[int, np.ndarray] = {}
    sched = pg.schedule
    while not pg.finished:
        s = pg.step()
        cmd = fh.correct(s, real["left"], real["right"])
        if s.phase is not SupportPhase.DOUBLE:
            S = S + PARAMS.dt * slip_rate
        for side in ("left", "right"):
            real[side] = compose(S, _pose(cmd.foot(side)))
        i = sched.n_started(s.t) - 1
        if i >= 0 and s.t >= sched.touch_down[i] + 0.1 and i not in landed:
            landed[i] = real[steps[i]["side"]].copy()
    return np.array([landed[i] for i in range(len(steps))]), steps, S


def test_foothold_correction_lands_the_swing_foot_on_the_plan_despite_a_slipping_stance():
    landed, steps, S = _landings_under_slip(enabled=True)
    assert np.linalg.norm(S[:2]) > 0.03  # 3.7 cm of slip in total
    planned = np.array([[d["x"], d["y"], d["theta"]] for d in steps])
    assert np.max(np.linalg.norm(landed[:, :2] - planned[:, :2], axis=1)) < 3e-3
    assert np.max(np.abs(landed[:, 2] - planned[:, 2])) < 1e-3
    uncorrected, _, _ = _landings_under_slip(enabled=False)
    assert np.max(np.linalg.norm(uncorrected[:, :2] - planned[:, :2], axis=1)) > 0.02
