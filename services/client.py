"""A small client of the planner service (the ``stepopt query`` command is :mod:`services.commands.query`).

Example::

    from services.client import PlannerClient

    with PlannerClient() as client:            # peer session connecting to tcp/127.0.0.1:7447
        client.wait_ready(timeout=5.0)         # the service's liveliness token
        plan = client.plan(scene, timeout=1.0) # dict, plan format v1 + request_id

Errors of the service are raised as :class:`ServiceError` with the wire ``code``
(``invalid_request``, ``infeasible``, ``timeout``, ``overloaded``, ``internal``),
or ``unavailable`` when no service is alive on the key prefix.
"""

from __future__ import annotations

import itertools
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import zenoh

from services.protocol import PROTOCOL_VERSION, ErrorCode, Keys, Limits, PlanRequest, TargetUpdate, decode, encode
from services.zenoh_session import ZenohConfig, open_session
from stepopt.errors import StepoptError
from stepopt.footsteps import Footstep

_JSON = zenoh.Encoding.APPLICATION_JSON
_REPLY_LIMITS = Limits(max_payload_bytes=16 << 20)


class ServiceError(StepoptError):
    """The planner service did not return a plan.

    Attributes:
        code: Wire error code (:class:`services.protocol.ErrorCode`) or ``unavailable``.
        message: What went wrong and what to change.
        field: JSON path of the offending request field, or ``""``.
        request_id: The request it answers.
    """

    def __init__(self, code: str, message: str, field: str = "", request_id: str | None = None) -> None:
        super().__init__(f"{code}: {field + ': ' if field else ''}{message}")
        self.code = code
        self.message = message
        self.field = field
        self.request_id = request_id

    def to_json(self) -> dict[str, Any]:
        """``{"error": {"code", "message", "field"}, "request_id"?}``."""
        out: dict[str, Any] = {"error": {"code": self.code, "message": self.message, "field": self.field}}
        if self.request_id is not None:
            out["request_id"] = self.request_id
        return out


class PlannerClient:
    """Client of the planner service on one robot prefix.

    Args:
        config: Network configuration; default: peer, listen nowhere, connect to
            ``tcp/127.0.0.1:7447``, no multicast scouting. Ignored if ``session`` is given.
        robot: Robot name (keys ``stepopt/<robot>/...``) or ``None`` for ``stepopt/...``.
        session: An already open session to use (not closed by :meth:`close`).
        client_id: Key of this client's warm-start state on the service; default: the
            session's Zenoh id.
    """

    def __init__(
        self,
        config: ZenohConfig | None = None,
        robot: str | None = None,
        session: zenoh.Session | None = None,
        client_id: str | None = None,
    ) -> None:
        self.keys = Keys(robot)
        self._own_session = session is None
        self._session = session if session is not None else open_session(config or ZenohConfig())
        self.client_id = client_id or str(self._session.zid())
        self._alive = threading.Event()
        self._alive_lock = threading.Lock()
        self._alive_changes: list[Callable[[bool], None]] = []
        self._counter = itertools.count(1)
        self._subscribers: list[Any] = []
        self._queriers: dict[float, Any] = {}
        self._liveliness = self._session.liveliness().declare_subscriber(
            self.keys.alive("planner"), self._on_liveliness, history=True
        )

    # -- liveliness

    def _on_liveliness(self, sample: zenoh.Sample) -> None:
        alive = sample.kind == zenoh.SampleKind.PUT
        with self._alive_lock:
            (self._alive.set if alive else self._alive.clear)()
            callbacks = list(self._alive_changes)
        for cb in callbacks:
            cb(alive)

    @property
    def alive(self) -> bool:
        """Whether the service's liveliness token is currently seen."""
        return self._alive.is_set()

    def on_liveliness(self, callback: Callable[[bool], None]) -> None:
        """Call ``callback(alive)`` whenever the service appears (``True``) or disappears (``False``)."""
        with self._alive_lock:
            self._alive_changes.append(callback)

    def wait_ready(self, timeout: float = 5.0) -> bool:
        """Wait until the service's liveliness token is seen [s]; return whether it was."""
        return self._alive.wait(timeout)

    # -- requests

    def next_request_id(self) -> str:
        """A request id unique to this client: ``<client_id>-<n>``."""
        return f"{self.client_id[:16]}-{next(self._counter)}"

    def plan(
        self,
        scene: dict[str, Any],
        committed: Sequence[Footstep | dict[str, Any]] | None = None,
        timeout: float = 2.0,
        request_id: str | None = None,
        solve_timeout_ms: float | None = None,
    ) -> dict[str, Any]:
        """Ask for a plan and wait for it.

        Args:
            scene: Scene, format v1.
            committed: Steps being executed, held fixed.
            timeout: How long to wait for the service to be alive and for the reply [s].
            request_id: Echoed by the service; default :meth:`next_request_id`.
            solve_timeout_ms: Solve deadline sent to the service [ms] (``timeout_ms``).

        Returns:
            The plan (format v1) with ``request_id``.

        Raises:
            ServiceError: ``unavailable`` (no token within ``timeout``), ``timeout`` (no
                reply within ``timeout``), or the service's error code.
        """
        deadline = time.monotonic() + timeout
        if not self._alive.is_set() and not self._alive.wait(timeout):
            raise ServiceError(
                ErrorCode.UNAVAILABLE,
                f"no planner service alive on {self.keys.alive('planner')} "
                f"after {timeout:g} s; start `stepopt serve planner` or check --connect/--robot",
            )
        rid = request_id or self.next_request_id()
        steps = [s.to_json() if isinstance(s, Footstep) else dict(s) for s in committed or ()]
        req = PlanRequest(
            scene=scene, committed=tuple(steps), request_id=rid, client_id=self.client_id, timeout_ms=solve_timeout_ms
        )
        replies = self._querier(timeout, deadline).get(payload=encode(req.to_json()), encoding=_JSON)
        for reply in replies:
            return _unwrap(reply, rid)
        raise ServiceError(ErrorCode.TIMEOUT, f"no reply from {self.keys.plan} within {timeout:g} s", "", rid)

    def _querier(self, timeout: float, deadline: float) -> Any:
        """A querier on ``<prefix>/plan`` whose reply timeout is ``timeout`` [s] (declared once per value)."""
        if deadline - time.monotonic() < 0.9 * timeout:  # waited for liveliness: use what is left
            return _OneShot(self._session, self.keys.plan, max(deadline - time.monotonic(), 1e-3))
        q = self._queriers.get(timeout)
        if q is None:
            if len(self._queriers) >= 8:
                self._queriers.pop(next(iter(self._queriers))).undeclare()
            q = self._queriers[timeout] = self._session.declare_querier(self.keys.plan, timeout=timeout)
        return q

    # -- streams

    def publish_target(
        self,
        goal: dict[str, Any],
        seq: int,
        stamp: float | None = None,
        *,
        scene: dict[str, Any] | None = None,
        obstacles: list[Any] | None = None,
        committed: Sequence[Footstep | dict[str, Any]] | None = None,
    ) -> None:
        """Put a target update on ``<prefix>/target`` (``stamp`` [s] defaults to now)."""
        steps = tuple(s.to_json() if isinstance(s, Footstep) else dict(s) for s in committed or ())
        msg = TargetUpdate(
            seq=seq,
            stamp=time.time() if stamp is None else stamp,
            goal=goal,
            scene=scene,
            obstacles=None if obstacles is None else tuple(obstacles),
            committed=steps,
        )
        self._session.put(self.keys.target, encode(msg.to_json()), encoding=_JSON)

    def subscribe_plans(self, callback: Callable[[dict[str, Any]], None]) -> Any:
        """Call ``callback(update)`` for every message on ``<prefix>/plan/current``.

        ``update`` is ``{"version", "seq", "stamp", "coalesced", "plan" | "error"}``.
        Returns the subscriber (``.undeclare()`` to stop); it is closed with the client.
        """

        def on_sample(sample: zenoh.Sample) -> None:
            callback(decode(sample.payload.to_bytes(), _REPLY_LIMITS))

        sub = self._session.declare_subscriber(self.keys.plan_current, on_sample)
        self._subscribers.append(sub)
        return sub

    # -- lifecycle

    def close(self) -> None:
        """Undeclare everything; close the session if this client opened it."""
        for entity in [*self._subscribers, *self._queriers.values(), self._liveliness]:
            try:
                entity.undeclare()
            except zenoh.ZError:  # already undeclared by the caller
                pass
        self._subscribers.clear()
        self._queriers.clear()
        if self._own_session:
            self._session.close()

    def __enter__(self) -> PlannerClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class _OneShot:
    """``Session.get`` with the interface of a querier (for a timeout used once)."""

    def __init__(self, session: zenoh.Session, key: str, timeout: float) -> None:
        self._session, self._key, self._timeout = session, key, timeout

    def get(self, payload: bytes, encoding: zenoh.Encoding) -> Any:
        return self._session.get(self._key, payload=payload, encoding=encoding, timeout=self._timeout)


def _unwrap(reply: zenoh.Reply, request_id: str) -> dict[str, Any]:
    """The plan of an OK reply, or raise the :class:`ServiceError` of an error reply."""
    if reply.ok is not None:
        body = decode(reply.ok.payload.to_bytes(), _REPLY_LIMITS)
        if body.get("request_id") != request_id:
            raise ServiceError(
                ErrorCode.INTERNAL,
                f"reply answers request {body.get('request_id')!r}, not {request_id!r}",
                "",
                request_id,
            )
        return body
    assert reply.err is not None  # a Zenoh reply is either ok or an error
    raw = reply.err.payload.to_bytes()
    try:
        err = decode(raw, _REPLY_LIMITS)["error"]
        code, message, field = str(err["code"]), str(err["message"]), str(err.get("field", ""))
    except (KeyError, TypeError, StepoptError):
        text = raw.decode("utf-8", "replace")[:200]
        if text.strip().lower() == "timeout":  # Zenoh's own error reply when the query times out
            raise ServiceError(
                ErrorCode.TIMEOUT,
                "no reply within the query timeout (the solve may still be running: raise --timeout / timeout)",
                "",
                request_id,
            ) from None
        raise ServiceError(ErrorCode.INTERNAL, f"unreadable error reply: {text!r}", "", request_id) from None
    raise ServiceError(code, message, field, request_id)


# ---------------------------------------------------------------- stepopt query

__all__ = ["PROTOCOL_VERSION", "PlannerClient", "ServiceError"]
