"""Plan requests, handled without any transport: decode, validate, solve, build the reply.

The planner service (:mod:`services.planner`) calls :func:`handle_plan_request` from
its worker threads, or from worker processes (:mod:`services.workers`); both get the
same :class:`Outcome`, which the service turns into a Zenoh reply.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Protocol

from services.protocol import ErrorCode, Limits, PlanRequest, ProtocolError, decode, plan_reply
from stepopt.errors import InfeasibleError, PlanningTimeout, SceneError
from stepopt.footsteps import Footstep
from stepopt.planner.plan import Plan
from stepopt.scene import Scene, parse_scene

log = logging.getLogger("stepopt.service.planner")


class Planner(Protocol):
    """What the service plans with: :class:`stepopt.planning.GoalPlanner` (footstep planner for
    stance goals, whole-body planner for hand goals) or a bare :class:`stepopt.planner.Planner`."""

    def plan(self, scene: Scene, committed: list[Footstep] | None = None, timeout_ms: float | None = None) -> Plan: ...


def scene_error(e: SceneError, request_id: str | None, prefix: str) -> ProtocolError:
    """A :class:`SceneError` as an ``invalid_request`` naming the field under ``prefix``."""
    return ProtocolError(ErrorCode.INVALID_REQUEST, e.message, f"{prefix}{e.field}", request_id)


def parse_request(payload: bytes, limits: Limits) -> tuple[PlanRequest, Scene, list[Footstep]]:
    """Decode and validate a plan request: envelope, scene and committed steps.

    Raises:
        ProtocolError: ``invalid_request`` naming the field (``scene.obstacles[2].radius``).
    """
    req = PlanRequest.from_json(decode(payload, limits), limits)
    try:
        scene = parse_scene(req.scene)
    except SceneError as e:
        raise scene_error(e, req.request_id, "scene.") from None
    try:
        committed = [Footstep.from_json(s, field=f"committed[{i}]") for i, s in enumerate(req.committed)]
    except SceneError as e:
        raise scene_error(e, req.request_id, "") from None
    return req, scene, committed


def solve(
    planner: Planner, scene: Scene, committed: list[Footstep], request_id: str | None, timeout_ms: float
) -> dict[str, Any]:
    """Plan and return the reply payload.

    Raises:
        ProtocolError: ``infeasible``, ``timeout`` (solve slower than ``timeout_ms`` [ms])
            or ``internal`` (any other exception of the planner).
    """
    t0 = time.perf_counter()
    try:
        plan = planner.plan(scene, committed or None, timeout_ms=timeout_ms)
    except InfeasibleError as e:
        raise ProtocolError(ErrorCode.INFEASIBLE, e.reason, "", request_id) from None
    except PlanningTimeout as e:  # the budget ran out before a verified plan: the client keeps its previous plan
        raise ProtocolError(ErrorCode.TIMEOUT, str(e), "timeout_ms", request_id) from None
    except SceneError as e:  # the planner may refuse a well-formed request (e.g. bad committed step)
        raise scene_error(e, request_id, "scene." if not e.field.startswith("committed") else "") from None
    except Exception as e:
        log.exception("solver failure", extra={"fields": {"request_id": request_id}})
        raise ProtocolError(ErrorCode.INTERNAL, f"planner raised {type(e).__name__}: {e}", "", request_id) from e
    if plan.stats.solve_ms > timeout_ms:
        raise ProtocolError(
            ErrorCode.TIMEOUT,
            f"solve took {plan.stats.solve_ms:.1f} ms, over the deadline of {timeout_ms:g} ms; plan discarded "
            "(raise timeout_ms or simplify the scene)",
            "timeout_ms",
            request_id,
        )
    plan_ms = (time.perf_counter() - t0) * 1e3
    return plan_reply(plan.to_json(), request_id, plan_ms=plan_ms)


class PlannerPool:
    """Warm-start states of one robot: one :class:`Planner` per client id.

    At most ``max_clients`` are kept; the least recently used is dropped. A planner is
    used by one thread at a time (:meth:`checkout` holds its lock).
    """

    def __init__(self, make: Callable[[], Planner], max_clients: int) -> None:
        self._make = make
        self._max = max_clients
        self._lock = threading.Lock()
        self._entries: OrderedDict[str, tuple[Planner, threading.Lock]] = OrderedDict()

    def __len__(self) -> int:
        return len(self._entries)

    @contextmanager
    def checkout(self, client_id: str) -> Iterator[Planner]:
        """The planner of ``client_id`` (created on first use), locked for the caller."""
        with self._lock:
            entry = self._entries.get(client_id)
            if entry is None:
                entry = (self._make(), threading.Lock())
                self._entries[client_id] = entry
                while len(self._entries) > self._max:
                    self._entries.popitem(last=False)
            else:
                self._entries.move_to_end(client_id)
        planner, lock = entry
        with lock:
            yield planner


@dataclass
class Outcome:
    """What a plan request came to.

    Attributes:
        body: The OK reply payload (plan v1 + ``request_id`` + ``service``), or ``None``.
        error: The error reply (``ProtocolError.to_json()``), or ``None``.
        request_id: The request's id when it could be read.
        client: The warm-start key used (``client_id`` or the querier's id).
        solve_ms: Solver time of the plan [ms].
    """

    body: dict[str, Any] | None
    error: dict[str, Any] | None
    request_id: str | None
    client: str | None = None
    solve_ms: float | None = None

    @property
    def code(self) -> str | None:
        return None if self.error is None else self.error["error"]["code"]

    @property
    def field(self) -> str:
        return "" if self.error is None else self.error["error"].get("field", "")


def handle_plan_request(
    pool: PlannerPool,
    payload: bytes,
    source_client: str,
    limits: Limits,
    default_timeout_ms: float,
    solved: Callable[[], None] = lambda: None,
) -> Outcome:
    """Serve one plan request; never raises.

    Args:
        pool: Warm-start states of the robot the request is for.
        payload: The query payload.
        source_client: Warm-start key when the request has no ``client_id``.
        limits: Size limits.
        default_timeout_ms: Solve deadline when the request gives none [ms].
        solved: Called once the solve is over, before the reply is built (frees the worker slot).
    """
    request_id: str | None = None
    try:
        try:
            req, scene, committed = parse_request(payload, limits)
            request_id = req.request_id
            client = req.client_id or source_client
            timeout_ms = req.timeout_ms if req.timeout_ms is not None else default_timeout_ms
            with pool.checkout(client) as planner:
                body = solve(planner, scene, committed, request_id, timeout_ms)
        finally:
            solved()
        return Outcome(body, None, request_id, client, body.get("stats", {}).get("solve_ms"))
    except ProtocolError as e:
        e.request_id = e.request_id or request_id or peek_request_id(payload)
        return Outcome(None, e.to_json(), e.request_id)
    except Exception as e:
        log.exception("internal error", extra={"fields": {"request_id": request_id}})
        err = ProtocolError(ErrorCode.INTERNAL, f"{type(e).__name__}: {e}", "", request_id)
        return Outcome(None, err.to_json(), request_id)


def peek_request_id(payload: bytes) -> str | None:
    """Best-effort ``request_id`` of a request that could not be parsed (for the error reply)."""
    if len(payload) > 1 << 20:
        return None
    try:
        obj = decode(payload, Limits(max_payload_bytes=1 << 20))
    except ProtocolError:
        return None
    rid = obj.get("request_id")
    return rid if isinstance(rid, str) and len(rid) <= 128 else None


def peek_client_id(payload: bytes) -> str | None:
    """Best-effort ``client_id`` of a request (to route it before it is parsed)."""
    try:
        obj = decode(payload, Limits(max_payload_bytes=max(len(payload), 1)))
    except ProtocolError:
        return None
    cid = obj.get("client_id")
    return cid if isinstance(cid, str) and len(cid) <= 128 else None
