"""The report draws every figure from a recorded session, and says which it cannot draw and why."""

from __future__ import annotations

from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

from stepopt.record import topics as T
from stepopt.record.report import write_report
from stepopt.record.series import load_series
from stepopt.record.session import SessionInfo
from stepopt.record.writer import Recorder

from record_session import BuiltSession, build_session

FIGURES = ["walk.png", "balance.png", "solve_times.png", "perceived_bar.png", "final_posture.png"]


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> BuiltSession:
    return build_session(tmp_path_factory.mktemp("session") / "bar_moved.mcap")


def test_series_read_back_what_was_recorded(built: BuiltSession) -> None:
    s = load_series(built.path)
    assert [p.request_id for p in s.plans] == ["walk-1", "walk-2"]
    assert [p.footsteps for p in s.plans] == [p.footsteps for p in built.plans]
    assert s.plans[1].committed == built.committed
    assert [rid for _, rid, _ in s.scenes] == list(built.request_ids)
    assert [obs for _, obs in s.obstacles] == [built.scene.obstacles, built.moved.obstacles]
    assert s.obstacles[1][0] == pytest.approx(12.0)
    assert len(s.executed) == len(built.plans[1].footsteps)
    assert s.state is not None and len(s.state.t) == built.states
    assert np.nanmax(s.state.zmp_error) < 0.05
    assert list(s.stats["ok"]) == [True, False, True]
    t, xy, index = s.perceived_bar
    assert set(index) == {0} and np.abs(xy[t > 13.0, 0] - built.moved.obstacles[0].pose[0]).max() < 0.03


def test_every_figure_is_drawn_from_the_session(built: BuiltSession, tmp_path: Path) -> None:
    report = write_report(built.path, tmp_path / "report")
    assert report.skipped == {}
    assert [f.file for f in report.figures] == FIGURES
    page = report.index.read_text()
    for name in FIGURES:
        png = matplotlib.image.imread(tmp_path / "report" / name)
        assert png.shape[0] > 200 and png.shape[1] > 500
        assert png[..., :3].std() > 0.05, f"{name} is blank"
        assert f'src="{name}"' in page
    assert "Fig. 8" in page and "Fig. 11" in page and "Fig. 12" in page
    posture = matplotlib.image.imread(tmp_path / "report" / "final_posture.png")[..., :3]
    assert len(np.unique((posture * 255).astype(np.uint8).reshape(-1, 3), axis=0)) > 200  # a rendered scene


def test_figures_without_their_data_are_skipped_with_the_reason(tmp_path: Path) -> None:
    path = tmp_path / "empty.mcap"
    with Recorder(path, SessionInfo.create("hrp2like")) as rec:
        rec.log(
            T.LOG, {"timestamp": {"sec": 1, "nsec": 0}, "level": 2, "message": "m", "name": "n", "file": "", "line": 0}
        )
    report = write_report(path, tmp_path / "out")
    assert report.figures == ()
    assert set(report.skipped) == set(FIGURES)
    assert "/stepopt/perception/objects" in report.skipped["perceived_bar.png"]
    assert "Not drawn" in report.index.read_text()
