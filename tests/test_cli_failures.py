"""Clean failures: each is one JSON error on stderr with its own exit code, leaves no child process, and never loses
what was computed before it (the plan is printed before a plot that cannot be written)."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import threading
from pathlib import Path

import pytest
from clikit import ROOT, SCENES, STEPOPT, error_of, marked_env, marked_processes, run, wait_no_marked_processes

from services.commands.output import Exit

START = {"left": {"x": 0, "y": 0.095, "theta": 0}, "right": {"x": 0, "y": -0.095, "theta": 0}}


def test_a_plot_that_cannot_be_written_fails_with_exit_4_after_the_plan_is_printed(tmp_path: Path) -> None:
    proc = run("plan", SCENES / "example.json", "--plot", tmp_path / "nodir" / "p.png")
    assert proc.returncode == Exit.OUTPUT
    plan = json.loads(proc.stdout)
    assert plan["stats"]["verified"] and plan["footsteps"], "the plan is not lost"
    err = error_of(proc)
    assert err["code"] == "output" and err["field"] == "--plot" and "nodir" in err["message"]


def test_a_goal_in_a_small_hole_is_infeasible_and_the_error_names_the_hole(tmp_path: Path) -> None:
    """The issue's case: a goal at the centre of a hole too small for the planner's own check."""
    scene = {
        "version": 1,
        "start": START,
        "goal": {"x": 1.2, "y": 0.0, "theta": 0.0},
        "obstacles": [
            {"type": "box", "x": 0.6, "y": 1.5, "z": 0.3, "sx": 0.2, "sy": 0.2, "sz": 0.6},
            {"type": "circle_hole", "x": 1.2, "y": 0.0, "radius": 0.12},
        ],
    }
    f = tmp_path / "s.json"
    f.write_text(json.dumps(scene))
    proc = run("plan", f)
    assert proc.returncode == Exit.INFEASIBLE
    err = error_of(proc)
    assert err["code"] == "infeasible" and "inside obstacles[1] (circle_hole)" in err["message"]


def test_demo_writes_the_picture_where_it_says(tmp_path: Path) -> None:
    out = tmp_path / "results"
    proc = run("demo", "--no-service", "--out", out, "-q")
    assert proc.returncode == 0, proc.stderr
    said = re.search(r"^plot\s+(\S+)$", proc.stdout, re.M)
    assert said is not None, proc.stdout
    assert Path(said[1]) == out / "demo_plan.png"
    assert Path(said[1]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not out.with_suffix(".png").exists()


def test_an_unwritable_json_path_fails_with_exit_4_before_anything_runs(tmp_path: Path) -> None:
    mark = "json-" + os.urandom(4).hex()
    proc = run("simulate", SCENES / "sim_holes.json", "--json", tmp_path / "no" / "s.json", env=marked_env(mark))
    assert proc.returncode == Exit.OUTPUT
    assert error_of(proc)["field"] == "--json"
    assert "planner service pid" not in proc.stderr and not marked_processes(mark)


def test_a_robot_config_that_cannot_be_loaded_is_exit_2(tmp_path: Path) -> None:
    proc = run("plan", SCENES / "example.json", "--robot-config", tmp_path / "nope.robot.toml")
    assert proc.returncode == Exit.INVALID
    err = error_of(proc)
    assert err["code"] == "invalid_config" and err["field"] == "--robot-config"


@pytest.mark.parametrize("display", [None, ":93"], ids=["DISPLAY unset", "no X server on :93"])
def test_gui_without_a_display_fails_with_exit_5_and_leaves_no_child(display: str | None) -> None:
    mark = "gui-" + os.urandom(4).hex()
    env = marked_env(mark)
    env.pop("DISPLAY", None)
    if display is not None:
        env["DISPLAY"] = display
    proc = run("simulate", SCENES / "sim_holes.json", "--gui", "--max-time", "1", env=env, timeout=60)
    assert proc.returncode == Exit.NO_DISPLAY
    err = error_of(proc)
    assert err["code"] == "no_display" and err["field"] == "--gui"
    assert proc.stdout == ""
    assert not wait_no_marked_processes(mark), "no planner service (or anything else) left behind"


class Lines:
    """The stderr lines of a process as they come (a reader thread); wait for one that matches."""

    def __init__(self, stream) -> None:  # type: ignore[no-untyped-def]
        self.lines: list[str] = []
        self._cv = threading.Condition()
        self._thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._thread.start()

    def _read(self, stream) -> None:  # type: ignore[no-untyped-def]
        for line in stream:
            with self._cv:
                self.lines.append(line)
                self._cv.notify_all()

    def wait_for(self, pattern: str, timeout: float) -> re.Match[str] | None:
        with self._cv:
            found: list[re.Match[str]] = []

            def seen() -> bool:
                found[:] = [m for line in self.lines if (m := re.search(pattern, line))][:1]
                return bool(found)

            self._cv.wait_for(seen, timeout)
            return found[0] if found else None

    def text(self) -> str:
        self._thread.join(10.0)
        return "".join(self.lines)


@pytest.mark.service
@pytest.mark.sim
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["Ctrl-C", "SIGTERM"])
def test_an_interrupted_simulation_exits_130_without_a_traceback_and_stops_the_planner(sig: signal.Signals) -> None:
    mark = "int-" + os.urandom(4).hex()
    proc = subprocess.Popen(
        [*STEPOPT, "simulate", str(SCENES / "sim_holes.json"), "--max-time", "60"],
        cwd=ROOT,
        env=marked_env(mark),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        # a terminal's foreground job: SIGINT at its default, also when the tests themselves run in the background
        # (a shell starts background jobs with SIGINT ignored, the child inherits that, and Python then keeps it:
        # the simulation ran to its end, exit 0)
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    assert proc.stderr is not None
    err = Lines(proc.stderr)
    try:
        child = err.wait_for(r"planner service pid (\d+)", 60.0)
        assert child is not None, err.lines
        assert err.wait_for(r"first plan after", 60.0) is not None, err.lines
        # A terminal sends Ctrl-C to the whole foreground group; a supervisor sends SIGTERM to the process.
        if sig == signal.SIGINT:
            os.killpg(proc.pid, sig)
        else:
            proc.send_signal(sig)
        assert proc.stdout is not None
        out = proc.stdout.read()  # until the process closes it (stderr is the reader thread's)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    text = err.text()
    assert proc.returncode == Exit.INTERRUPTED, text
    assert "Traceback" not in text and "KeyboardInterrupt" not in text
    assert json.loads(text.strip().splitlines()[-1])["error"]["code"] == "interrupted"
    assert out == ""
    assert not wait_no_marked_processes(mark), "the planner service was stopped"
    assert not Path(f"/proc/{child[1]}").exists() or "Z" in Path(f"/proc/{child[1]}/stat").read_text().split()[2]
