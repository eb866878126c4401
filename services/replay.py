"""Replaying a recorded session against the current build, as the planner service would answer it.

:func:`service_replanner` is the :data:`stepopt.record.replay.Replanner` of ``stepopt
replay``: each recorded request goes through the service's own request handling
(:func:`services.requests.handle_plan_request`: protocol parsing, one warm-start planner
per ``client_id`` in a :class:`~services.requests.PlannerPool`, the same error replies), with
planners built from the recorded ``config.json`` as the service builds them
(:func:`planner_maker`). A recorded ``timeout_ms`` is dropped: a slower machine must not turn
a plan into a timeout (recorded timeouts are skipped by the diff anyway).

**Test hook.** :class:`Perturbation` moves one step of every replayed plan (``stepopt replay
--perturb STEP:DX[:DY[:DTHETA]]``): how a test shows that a planner change of a few
millimetres makes replay fail and name the step, without changing the planner.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import orjson

from services.config import wholebody_config
from services.protocol import Limits
from services.recording import protocol_schemas
from services.requests import Planner, PlannerPool, handle_plan_request
from stepopt.record.errors import RecordingError
from stepopt.record.replay import Replanner, ReplayResult, run_replay

MAX_CLIENTS = 64
"""Warm-start states kept (the service's default ``max_clients``)."""


@dataclass(frozen=True)
class Perturbation:
    """Test hook: step ``step`` (0-based) of every replayed plan moved by ``(dx, dy)`` [m] and turned ``dtheta`` [rad].

    A plan with fewer steps is left as it is.
    """

    step: int
    dx: float = 0.0
    dy: float = 0.0
    dtheta: float = 0.0

    @classmethod
    def parse(cls, text: str) -> Perturbation:
        """``"STEP:DX[:DY[:DTHETA]]"`` (``"5:0.005"``: step 5 moved 5 mm along x).

        Raises:
            RecordingError: not that form, a negative step or a non-finite number.
        """
        parts = text.split(":")
        try:
            if not 2 <= len(parts) <= 4:
                raise ValueError
            step = int(parts[0])
            values = [float(v) for v in parts[1:]]
        except ValueError:
            raise RecordingError(f"--perturb {text!r}: expected STEP:DX[:DY[:DTHETA]], e.g. 5:0.005") from None
        if step < 0 or not all(math.isfinite(v) for v in values):
            raise RecordingError(f"--perturb {text!r}: the step is >= 0 and the offsets finite [m, rad]")
        return cls(step, *values)

    def apply(self, reply: dict[str, Any]) -> dict[str, Any]:
        """``reply`` with the step moved (an error reply, or a plan without that step, unchanged)."""
        steps = reply.get("footsteps")
        if not isinstance(steps, list) or self.step >= len(steps):
            return reply
        s = dict(steps[self.step])
        s.update(x=s["x"] + self.dx, y=s["y"] + self.dy, theta=s["theta"] + self.dtheta)
        return {**reply, "footsteps": [*steps[: self.step], s, *steps[self.step + 1 :]]}


def planner_maker(config: Mapping[str, Any] | None) -> Callable[[], Planner]:
    """Fresh planners of the current build with the recorded options, as the planner service makes them.

    ``config["planner"]``, ``["wholebody"]`` and ``["robot_config"]`` (:func:`services.recording.session_config`);
    every planner shares the footstep and whole-body NLPs built so far.

    Raises:
        ConfigError: a recorded option this build does not know (named).
    """
    from stepopt.planner import PlannerConfig, SolverCache
    from stepopt.planning import GoalPlanner
    from stepopt.wholebody import WholeBodyConfig, WholeBodySolverCache

    config = config or {}
    planner = dict(config.get("planner") or {})
    wholebody = dict(config.get("wholebody") or {})
    robot_config = config.get("robot_config")
    footsteps = PlannerConfig.from_dict(planner, "config.planner")
    solvers = SolverCache(footsteps)
    wb = wholebody_config(planner, wholebody, robot_config)
    wb_solvers = WholeBodySolverCache(wb or WholeBodyConfig())
    return lambda: GoalPlanner(footsteps, solvers, wholebody_solvers=wb_solvers)


def service_replanner(
    config: Mapping[str, Any] | None, perturb: Perturbation | None = None, make: Callable[[], Planner] | None = None
) -> Replanner:
    """The replanner of the planner service for a recorded ``config`` (module docstring).

    Args:
        config: The session's ``config.json``.
        perturb: The test hook (module docstring).
        make: Planners to use instead of :func:`planner_maker`'s (e.g. a wrapped one in a test).
    """
    pool = PlannerPool(make or planner_maker(config), MAX_CLIENTS)
    limits = Limits(max_payload_bytes=16 << 20)

    def replan(request: Mapping[str, Any]) -> dict[str, Any]:
        req = {k: v for k, v in request.items() if k != "timeout_ms"}
        out = handle_plan_request(pool, orjson.dumps(req), str(req.get("client_id") or "replay"), limits, math.inf)
        reply = out.body if out.body is not None else (out.error or {})
        return perturb.apply(reply) if perturb is not None else reply

    return replan


def replay(
    session: str | Path,
    report: str | Path | None = None,
    output: str | Path | None = None,
    tolerances: str | Path | None = None,
    perturb: Perturbation | None = None,
    make: Callable[[], Planner] | None = None,
) -> tuple[int, ReplayResult]:
    """What ``stepopt replay`` does: :func:`stepopt.record.replay.run_replay` with :func:`service_replanner`.

    Returns ``(exit code, result)``.

    Raises:
        RecordingError: unreadable session or tolerances, or nothing to replay.
        ConfigError: the recorded planner options are unknown to this build.
    """
    return run_replay(
        session,
        lambda config: service_replanner(config, perturb, make),
        report,
        output,
        tolerances,
        references=protocol_schemas(),
    )


__all__ = ["Perturbation", "planner_maker", "replay", "service_replanner"]
