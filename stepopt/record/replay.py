"""Replay as a regression test: re-plan every recorded request and diff the replies.

For each request on ``/stepopt/plan/request`` (``log_time`` order) a *replanner* of the
current build answers it again and the new reply is compared with the recorded one (same
``request_id``):

1. status (``ok`` or the error code);
2. step count, then the side sequence;
3. per step: ``|Δ(x, y)| ≤ xy`` [m] and ``|Δθ| ≤ theta`` [rad] (wrapped), the bounds of the
   versioned tolerance file (default: ``stepopt/record/replay_tolerances.toml``).

Requests whose recorded reply is ``timeout`` or ``overloaded`` are *skipped*: those say
how busy the service was, not what the planner plans. The solve time is reported as
the ratio of the medians (replayed / recorded ``solve_ms`` over requests both solved)
and never decides the outcome. :func:`run_replay` returns the exit code of
``stepopt replay``: 0 when every request is the same, 1 when one differs (the report
names the first differing request and step); a session that cannot be replayed raises
:class:`~stepopt.record.errors.RecordingError` (the command maps it to 2).

Requests and replies are plain dicts (the wire payloads): the replanner, which parses
them and plans as the planner service does, is the app layer's
(``services.replay.service_replanner``), given here as a :data:`ReplannerFactory` of the
recorded config.
"""

from __future__ import annotations

import json
import math
import statistics
import time
import tomllib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal

from referencing import Registry

from stepopt.errors import SceneError
from stepopt.record.convert.plans import reply_footsteps_scene, reply_status, solve_stats_message
from stepopt.record.errors import RecordingError
from stepopt.record.reader import RecordedMessage, open_session
from stepopt.record.session import SessionInfo
from stepopt.record.topics import FOOTSTEPS, PLAN_REPLY, PLAN_REQUEST, SOLVE_STATS

TOLERANCES_VERSION = 1
SKIPPED_STATUSES = frozenset({"timeout", "overloaded"})
"""Recorded outcomes that depend on the machine's load, not on the planner: not compared."""


Replanner = Callable[[Mapping[str, Any]], dict[str, Any]]
"""``replan(recorded request payload) -> new reply payload`` (plan or error, with the request's ``request_id``);
keeps one warm start per ``client_id``, as the planner service does."""
ReplannerFactory = Callable[[Mapping[str, Any] | None], Replanner]
"""``factory(recorded config.json) -> replanner`` (the config may be ``None``: the defaults)."""


@dataclass(frozen=True)
class Tolerances:
    """Per-step bounds of "the same plan": ``xy`` [m] (Euclidean), ``theta`` [rad]."""

    xy: float = 0.002
    theta: float = 0.01
    version: int = TOLERANCES_VERSION

    @classmethod
    def load(cls, path: str | Path | None = None) -> Tolerances:
        """Read a tolerance file (default: the packaged ``replay_tolerances.toml``).

        Raises:
            RecordingError: unreadable, another ``version``, unknown or non-positive keys.
        """
        where = str(path) if path is not None else "stepopt/record/replay_tolerances.toml"
        try:
            text = (
                Path(path).read_text(encoding="utf-8")
                if path is not None
                else resources.files("stepopt.record").joinpath("replay_tolerances.toml").read_text(encoding="utf-8")
            )
            raw = tomllib.loads(text)
        except OSError as e:
            raise RecordingError(f"cannot read tolerances {where}: {e.strerror}") from None
        except tomllib.TOMLDecodeError as e:
            raise RecordingError(f"tolerances {where} are not valid TOML: {e}") from None
        if raw.get("version") != TOLERANCES_VERSION:
            raise RecordingError(
                f"tolerances {where}: version {raw.get('version')!r}; this build reads version {TOLERANCES_VERSION}"
            )
        unknown = sorted(set(raw) - {"version", "footsteps"}) + sorted(
            f"footsteps.{k}" for k in set(raw.get("footsteps", {})) - {"xy", "theta"}
        )
        if unknown:
            raise RecordingError(f"tolerances {where}: unknown key {unknown[0]}; known: footsteps.xy, footsteps.theta")
        fs = raw.get("footsteps", {})
        tol = cls(float(fs.get("xy", cls.xy)), float(fs.get("theta", cls.theta)))
        if not (tol.xy > 0 and tol.theta > 0 and math.isfinite(tol.xy) and math.isfinite(tol.theta)):
            raise RecordingError(f"tolerances {where}: footsteps.xy and footsteps.theta must be > 0")
        return tol


@dataclass(frozen=True)
class Difference:
    """How one replayed reply differs from the recorded one.

    Attributes:
        request_id: The request.
        kind: ``status``, ``step_count``, ``sides``, ``xy`` or ``theta``.
        step: 0-based index of the first differing step (``xy``, ``theta``, ``sides``), else ``None``.
        recorded, replayed: The values compared.
        message: In words.
    """

    request_id: str
    kind: Literal["status", "step_count", "sides", "xy", "theta"]
    step: int | None
    recorded: Any
    replayed: Any
    message: str


@dataclass(frozen=True)
class RequestResult:
    """One replayed request.

    Attributes:
        request_id: The request.
        recorded_status, replayed_status: ``ok`` or an error code.
        differences: Empty when the same (within tolerances).
        skipped: Not compared (the recorded outcome was ``timeout`` or ``overloaded``).
        max_dxy, max_dtheta: Largest per-step deviation [m], [rad] (0 without comparable steps).
        recorded_solve_ms, replayed_solve_ms: Solver times [ms] when both planned.
    """

    request_id: str
    recorded_status: str
    replayed_status: str
    differences: tuple[Difference, ...] = ()
    skipped: bool = False
    max_dxy: float = 0.0
    max_dtheta: float = 0.0
    recorded_solve_ms: float | None = None
    replayed_solve_ms: float | None = None


@dataclass(frozen=True)
class ReplayResult:
    """All replayed requests of a session, in order."""

    session: str
    tolerances: Tolerances
    requests: tuple[RequestResult, ...]
    unanswered: tuple[str, ...] = field(default=())

    @property
    def first_difference(self) -> Difference | None:
        """The first difference of the first differing request, in replay order."""
        for r in self.requests:
            if r.differences:
                return r.differences[0]
        return None

    @property
    def different(self) -> int:
        return sum(1 for r in self.requests if r.differences)

    @property
    def exit_code(self) -> int:
        """0: every compared request is the same; 1: one differs."""
        return 1 if self.first_difference is not None else 0

    @property
    def solve_ms_median_ratio(self) -> float | None:
        """median(replayed solve_ms) / median(recorded solve_ms) over requests both solved; reported only."""
        pairs = [
            (r.recorded_solve_ms, r.replayed_solve_ms)
            for r in self.requests
            if r.recorded_solve_ms is not None and r.replayed_solve_ms is not None
        ]
        if not pairs:
            return None
        rec = statistics.median(p[0] for p in pairs)
        return statistics.median(p[1] for p in pairs) / rec if rec > 0 else None

    def to_json(self) -> dict[str, Any]:
        first = self.first_difference
        return {
            "session": self.session,
            "exit_code": self.exit_code,
            "tolerances": {
                "version": self.tolerances.version,
                "xy": self.tolerances.xy,
                "theta": self.tolerances.theta,
            },
            "requests": len(self.requests),
            "different": self.different,
            "skipped": sum(1 for r in self.requests if r.skipped),
            "unanswered": list(self.unanswered),
            "first_difference": None if first is None else first.__dict__,
            "solve_ms_median_ratio": self.solve_ms_median_ratio,
            "per_request": [
                {
                    **{k: v for k, v in r.__dict__.items() if k != "differences"},
                    "differences": [d.__dict__ for d in r.differences],
                }
                for r in self.requests
            ],
        }

    def summary(self) -> str:
        """A few lines for a terminal."""
        ratio = self.solve_ms_median_ratio
        lines = [
            f"{self.session}: {len(self.requests)} requests replayed, {self.different} different"
            + (f", solve time median ratio {ratio:.2f} (not gating)" if ratio is not None else "")
        ]
        first = self.first_difference
        if first is not None:
            lines.append(f"first difference: request {first.request_id!r}: {first.message}")
        return "\n".join(lines)


def _wrap(a: float) -> float:
    return math.remainder(a, 2.0 * math.pi)


def diff_replies(
    request_id: str, recorded: Mapping[str, Any], replayed: Mapping[str, Any], tol: Tolerances
) -> RequestResult:
    """Compare two replies to ``request_id`` (status, step count, sides, then each step's pose)."""
    s0, s1 = reply_status(recorded), reply_status(replayed)
    if s0 in SKIPPED_STATUSES:
        return RequestResult(request_id, s0, s1, skipped=True)
    if s0 != s1:
        return RequestResult(
            request_id, s0, s1, (Difference(request_id, "status", None, s0, s1, f"status {s1}, recorded {s0}"),)
        )
    if s0 != "ok":
        return RequestResult(request_id, s0, s1)
    a, b = recorded.get("footsteps", []), replayed.get("footsteps", [])
    t0 = recorded.get("stats", {}).get("solve_ms")
    t1 = replayed.get("stats", {}).get("solve_ms")
    times = {"recorded_solve_ms": t0, "replayed_solve_ms": t1}
    if len(a) != len(b):
        return RequestResult(
            request_id,
            s0,
            s1,
            (Difference(request_id, "step_count", None, len(a), len(b), f"{len(b)} steps, recorded {len(a)}"),),
            **times,
        )
    diffs: list[Difference] = []
    for i, (p, q) in enumerate(zip(a, b, strict=True)):
        if p["side"] != q["side"]:
            diffs.append(
                Difference(
                    request_id,
                    "sides",
                    i,
                    p["side"],
                    q["side"],
                    f"step {i} is {q['side']}, recorded {p['side']} (side sequence differs)",
                )
            )
            return RequestResult(request_id, s0, s1, tuple(diffs), **times)
    max_dxy = max_dth = 0.0
    for i, (p, q) in enumerate(zip(a, b, strict=True)):
        dxy = math.hypot(q["x"] - p["x"], q["y"] - p["y"])
        dth = abs(_wrap(q["theta"] - p["theta"]))
        max_dxy, max_dth = max(max_dxy, dxy), max(max_dth, dth)
        if dxy > tol.xy and not any(d.kind == "xy" for d in diffs):
            diffs.append(
                Difference(
                    request_id,
                    "xy",
                    i,
                    [p["x"], p["y"]],
                    [q["x"], q["y"]],
                    f"step {i} ({p['side']}) moved {dxy * 1e3:.2f} mm > {tol.xy * 1e3:g} mm",
                )
            )
        if dth > tol.theta and not any(d.kind == "theta" for d in diffs):
            diffs.append(
                Difference(
                    request_id,
                    "theta",
                    i,
                    p["theta"],
                    q["theta"],
                    f"step {i} ({p['side']}) turned {dth:.4f} rad > {tol.theta:g} rad",
                )
            )
    diffs.sort(key=lambda d: d.step if d.step is not None else -1)
    return RequestResult(request_id, s0, s1, tuple(diffs), False, max_dxy, max_dth, **times)


def replay_messages(
    requests: Iterable[RecordedMessage],
    replies: Mapping[str, RecordedMessage],
    replan: Replanner,
    tol: Tolerances,
    session: str = "",
    on_reply: Callable[[RecordedMessage, dict[str, Any], float], None] | None = None,
) -> ReplayResult:
    """Replay ``requests`` (in order) with ``replan`` and diff against ``replies`` (by request id).

    ``on_reply(request, new reply, wall ms)`` is called after each replan (to record it).

    Raises:
        RecordingError: a request has no ``request_id``.
    """
    results: list[RequestResult] = []
    unanswered: list[str] = []
    for req in requests:
        rid = req.data.get("request_id")
        if not isinstance(rid, str):
            raise RecordingError(f"{session}: request #{req.sequence} has no request_id; run the session check")
        t0 = time.perf_counter()
        reply = replan(req.data)
        wall_ms = (time.perf_counter() - t0) * 1e3
        if on_reply is not None:
            on_reply(req, reply, wall_ms)
        recorded = replies.get(rid)
        if recorded is None:
            unanswered.append(rid)
            continue
        results.append(diff_replies(rid, recorded.data, reply, tol))
    return ReplayResult(session, tol, tuple(results), tuple(unanswered))


def replay_session(
    path: str | Path,
    replanner_factory: ReplannerFactory,
    tolerances: Tolerances | None = None,
    output: str | Path | None = None,
    references: Registry | None = None,
) -> ReplayResult:
    """Replay every plan request of the session ``path``; write the new replies to ``output`` (an MCAP) if given.

    Args:
        path: The session.
        replanner_factory: Makes the replanner from the recorded ``config.json``.
        tolerances: Per-step bounds (default: the packaged file).
        output: An MCAP of the replayed requests, replies, stats and footsteps (``replay_of`` in its metadata).
        references: The schemas the output's plan request and reply reference (the wire protocol's).

    Raises:
        RecordingError: the session has no plan requests, or a request without a request id.
    """
    session = open_session(path)
    tol = tolerances or Tolerances.load()
    msgs = session.by_topic([PLAN_REQUEST.name, PLAN_REPLY.name])
    requests = sorted(msgs.get(PLAN_REQUEST.name, []), key=lambda m: m.log_time)  # a recovered file: written order
    if not requests:
        raise RecordingError(
            f"{path}: no messages on {PLAN_REQUEST.name}; nothing to replay (record the planner with --record)"
        )
    replies = {m.data["request_id"]: m for m in msgs.get(PLAN_REPLY.name, []) if "request_id" in m.data}
    replan = replanner_factory(session.config)
    if output is None:
        return replay_messages(requests, replies, replan, tol, str(path))
    from stepopt.record.writer import Recorder

    info = SessionInfo.create(
        session.session.get("robot", ""),
        session.config or {},
        role="replay",
        extra={"replay_of": str(path), "replay_of_commit": session.session.get("git_commit", "")},
    )
    with Recorder(output, info, references=references) as rec:

        def record(req: RecordedMessage, reply: dict[str, Any], wall_ms: float) -> None:
            t = req.log_time
            rid = str(req.data.get("request_id"))
            rec.log(PLAN_REQUEST, req.data, t)
            rec.log(PLAN_REPLY, reply, t)
            rec.log(SOLVE_STATS, solve_stats_message(t, rid, reply, wall_ms), t)
            if reply_status(reply) == "ok":
                try:
                    rec.log(FOOTSTEPS, reply_footsteps_scene(t, reply), t)
                except SceneError:
                    pass  # a malformed plan is the diff's business, not the drawing's

        return replay_messages(requests, replies, replan, tol, str(path), on_reply=record)


def run_replay(
    session: str | Path,
    replanner_factory: ReplannerFactory,
    report: str | Path | None = None,
    output: str | Path | None = None,
    tolerances: str | Path | None = None,
    references: Registry | None = None,
) -> tuple[int, ReplayResult]:
    """What ``stepopt replay SESSION [--report diff.json] [-o result.mcap] [--tolerances FILE]`` does.

    Returns ``(exit code, result)``: 0 same, 1 different; writes the JSON report if asked.

    Raises:
        RecordingError: unreadable session or tolerances, or nothing to replay (exit code 2).
    """
    result = replay_session(session, replanner_factory, Tolerances.load(tolerances), output, references)
    if report is not None:
        try:
            Path(report).write_text(json.dumps(result.to_json(), indent=2) + "\n", encoding="utf-8")
        except OSError as e:
            raise RecordingError(f"cannot write the report {report}: {e.strerror}") from None
    return result.exit_code, result
