"""What the service tests wait on instead of sleeping: a gate in front of the service's planners,
replies recorded in the order they arrive, probes of the service's worker slots, a child's log.

- :class:`Gate` / :class:`GatedPlannerService`: the real service and the real planners, each
  ``plan`` call first passing a gate (:meth:`PlannerService.make_planner` is the service's only
  planner factory). While the gate is closed, a request that reached a planner is provably in
  flight and cannot be answered; the test sees how many wait there.
- :class:`Replies`: queries whose replies are recorded on Zenoh's network thread, so their
  order is the order in which they arrived.
- :func:`probe`: what the service answers right now to a request without a scene: ``"free"``
  (a worker took it: ``invalid_request``), ``"busy"`` (every worker holds a request),
  ``"draining"`` (shutting down) or ``"gone"`` (no queryable any more).
- :class:`JsonLog`: a child service's JSON log lines (stderr), read as they come.
"""

from __future__ import annotations

import contextlib
import json
import threading
import time
from collections.abc import Callable, Iterator
from typing import IO, Any

import zenoh

from services.planner import PlannerService
from services.protocol import Keys
from stepopt.footsteps import Footstep
from stepopt.planner.plan import Plan
from stepopt.planning import GoalPlanner
from stepopt.scene import Scene

HOLD_LIMIT_S = 120.0
"""Longest a closed gate holds a planner [s]; past it the request fails (a test forgot to open it)."""


def wait_for(pred: Callable[[], bool], timeout: float, period: float = 0.005) -> bool:
    """Poll ``pred`` until it holds or ``timeout`` [s] passes; return its last value."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(period)
    return pred()


# ---------------------------------------------------------------- the gate


class Gate:
    """Open by default; while :meth:`closed`, every planner call waits at the gate."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._closed = False
        self._waiting = 0
        self.passed = 0
        """Planner calls that went through (after waiting or not)."""

    @contextlib.contextmanager
    def closed(self) -> Iterator[Gate]:
        """Hold every planner call made in the block; let them all go at its end."""
        with self._cond:
            self._closed = True
        try:
            yield self
        finally:
            with self._cond:
                self._closed = False
                self._cond.notify_all()

    def pass_through(self) -> None:
        """Called by a planner before it plans: wait while the gate is closed."""
        with self._cond:
            self._waiting += 1
            self._cond.notify_all()
            opened = self._cond.wait_for(lambda: not self._closed, HOLD_LIMIT_S)
            self._waiting -= 1
            self.passed += 1
            self._cond.notify_all()
        if not opened:
            raise RuntimeError(f"the test gate held a planner for {HOLD_LIMIT_S} s")

    def wait_held(self, n: int, timeout: float) -> bool:
        """Wait until ``n`` planner calls wait at the gate [s]; return whether they do."""
        with self._cond:
            return self._cond.wait_for(lambda: self._waiting >= n, timeout)

    @property
    def held(self) -> int:
        """Planner calls waiting at the gate now."""
        with self._cond:
            return self._waiting


class GatedPlanner:
    """A :class:`GoalPlanner` whose ``plan`` first passes ``gate``."""

    def __init__(self, inner: GoalPlanner, gate: Gate) -> None:
        self.inner = inner
        self.gate = gate

    def plan(self, scene: Scene, committed: list[Footstep] | None = None, timeout_ms: float | None = None) -> Plan:
        self.gate.pass_through()
        return self.inner.plan(scene, committed, timeout_ms=timeout_ms)


class GatedPlannerService(PlannerService):
    """The planner service with every planner (queries and target streams) behind :attr:`gate`."""

    def __init__(self, config: Any, gate: Gate | None = None) -> None:
        super().__init__(config)
        self.gate = gate or Gate()

    def make_planner(self) -> GoalPlanner:
        return GatedPlanner(super().make_planner(), self.gate)  # type: ignore[return-value]


# ---------------------------------------------------------------- replies in arrival order


class Replies:
    """Queries sent on one session; their replies recorded on arrival, in arrival order."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self.arrived: list[tuple[str, bool, dict[str, Any]]] = []
        """``(label, ok, body)`` per reply, in the order the replies arrived."""
        self._done: set[str] = set()

    def query(self, session: zenoh.Session, key: str, label: str, request: dict[str, Any], timeout: float) -> None:
        """Send ``request`` to ``key``; its reply is recorded under ``label``."""

        def on_reply(reply: zenoh.Reply) -> None:
            sample = reply.ok if reply.ok is not None else reply.err
            raw = sample.payload.to_bytes() if sample is not None else b""
            try:
                body = json.loads(raw)
            except ValueError:
                body = {"raw": raw.decode("utf-8", "replace")}
            with self._cond:
                self.arrived.append((label, reply.ok is not None, body))
                self._cond.notify_all()

        def on_done() -> None:
            with self._cond:
                self._done.add(label)
                self._cond.notify_all()

        # indirect=False: the callbacks run on Zenoh's network thread, in arrival order.
        handler = zenoh.handlers.Callback(on_reply, on_done, indirect=False)
        session.get(key, handler, payload=json.dumps(request).encode(), timeout=timeout)

    def wait(self, label: str, timeout: float) -> tuple[bool, dict[str, Any]] | None:
        """The reply ``(ok, body)`` to ``label``, or ``None`` if the query ended without one [s]."""

        def got() -> tuple[bool, dict[str, Any]] | None:
            return next(((ok, body) for lb, ok, body in self.arrived if lb == label), None)

        with self._cond:
            self._cond.wait_for(lambda: got() is not None or label in self._done, timeout)
            return got()

    def wait_all(self, labels: list[str], timeout: float) -> dict[str, tuple[bool, dict[str, Any]]]:
        """The replies to ``labels`` that arrive (or have arrived) within ``timeout`` [s], by label."""

        def got() -> dict[str, tuple[bool, dict[str, Any]]]:
            return {lb: (ok, body) for lb, ok, body in self.arrived if lb in labels}

        with self._cond:
            self._cond.wait_for(lambda: all(lb in self._done or lb in got() for lb in labels), timeout)
            return got()

    def order(self) -> list[str]:
        """Labels of the replies in arrival order."""
        with self._cond:
            return [lb for lb, _, _ in self.arrived]


def probe(session: zenoh.Session, replies: Replies, label: str, robot: str | None = None, timeout: float = 20.0) -> str:
    """Ask the service what it does with a request now: ``free``, ``busy``, ``draining`` or ``gone``.

    The probe has no scene: a worker that takes it answers ``invalid_request`` at once.
    """
    replies.query(session, Keys(robot).plan, label, {"version": 1, "request_id": label}, timeout)
    got = replies.wait(label, timeout + 5.0)
    if got is None:
        return "gone"
    ok, body = got
    error = body.get("error", {}) if not ok else {}
    if error.get("code") == "invalid_request":
        return "free"
    if error.get("code") == "overloaded":
        return "draining" if "shutting down" in error.get("message", "") else "busy"
    raise AssertionError(f"unexpected answer to a probe: {body}")


# ---------------------------------------------------------------- a child's log


class JsonLog:
    """The JSON log records a child writes to ``stream``, read in a thread as they come."""

    def __init__(self, stream: IO[bytes]) -> None:
        self._cond = threading.Condition()
        self.records: list[dict[str, Any]] = []
        self.lines: list[str] = []
        self._ended = False
        self._thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._thread.start()

    def _read(self, stream: IO[bytes]) -> None:
        try:
            for raw in stream:
                line = raw.decode("utf-8", "replace").rstrip("\n")
                with self._cond:
                    self.lines.append(line)
                    if line.startswith("{"):
                        try:
                            self.records.append(json.loads(line))
                        except ValueError:
                            pass
                    self._cond.notify_all()
        finally:
            with self._cond:
                self._ended = True
                self._cond.notify_all()

    def wait_event(self, event: str, timeout: float) -> dict[str, Any] | None:
        """The first record whose ``event`` is ``event``, waiting for it up to ``timeout`` [s]."""

        def find() -> dict[str, Any] | None:
            return next((r for r in self.records if r.get("event") == event), None)

        with self._cond:
            self._cond.wait_for(lambda: find() is not None or self._ended, timeout)
            return find()

    def close(self, timeout: float = 10.0) -> list[dict[str, Any]]:
        """Wait for the end of the stream (the child has exited); return every record."""
        self._thread.join(timeout)
        with self._cond:
            return list(self.records)

    def events(self) -> list[str]:
        with self._cond:
            return [str(r.get("event")) for r in self.records]
