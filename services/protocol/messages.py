"""Wire messages of the planner service (protocol version 1), and their strict decoding.

Every payload is one JSON object, UTF-8, Zenoh encoding ``application/json``.
Documented in ``docs/protocol.md``; JSON Schemas in
``services/protocol/schemas/protocol-*.schema.json``.

========================  =====================  ==========================================
key                       direction              message
========================  =====================  ==========================================
``<prefix>/plan``         query payload          :class:`PlanRequest`
``<prefix>/plan``         reply (ok)             plan v1 + ``request_id``
``<prefix>/plan``         reply (error)          :func:`error_message`
``<prefix>/target``       put, to the planner    :class:`TargetUpdate`
``<prefix>/plan/current`` put, from the planner  :func:`plan_update`
========================  =====================  ==========================================
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

import orjson

from stepopt.errors import StepoptError

PROTOCOL_VERSION = 1
"""Version of the messages in this module. A request with another version is refused."""


class ErrorCode(StrEnum):
    """``error.code`` of an error reply or of an error on ``plan/current``."""

    INVALID_REQUEST = "invalid_request"
    """Malformed JSON, wrong type, non-finite number, too large, unknown version: fix the request."""
    INFEASIBLE = "infeasible"
    """Well formed, but no verified plan exists (e.g. the goal is inside a hole)."""
    TIMEOUT = "timeout"
    """The solve took longer than the request's ``timeout_ms`` (or the client got no reply in time)."""
    OVERLOADED = "overloaded"
    """Every worker is busy: retry later (the service never queues beyond its workers)."""
    INTERNAL = "internal"
    """A bug or a solver failure in the service; the message says what failed."""
    UNAVAILABLE = "unavailable"
    """Client side only: no planner service is alive on this key prefix."""


class ProtocolError(StepoptError):
    """A request or reply that cannot be served as sent.

    Attributes:
        code: One of :class:`ErrorCode`.
        message: What is wrong and what to change.
        field: JSON path of the offending field (``""`` for the whole payload).
        request_id: The request this error answers, when known.
    """

    def __init__(self, code: ErrorCode | str, message: str, field: str = "", request_id: str | None = None) -> None:
        super().__init__(f"{code}: {field + ': ' if field else ''}{message}")
        self.code = str(code)
        self.message = message
        self.field = field
        self.request_id = request_id

    def to_json(self) -> dict[str, Any]:
        """The error message object (see :func:`error_message`)."""
        return error_message(self.code, self.message, self.field, self.request_id)


@dataclass(frozen=True)
class Limits:
    """Size limits applied before any work is done.

    Attributes:
        max_payload_bytes: Largest accepted payload [bytes].
        max_committed: Most committed steps in one request.
        max_request_id_chars: Longest ``request_id`` / ``client_id``.
        max_timeout_ms: Largest accepted ``timeout_ms`` [ms].
    """

    max_payload_bytes: int = 256 * 1024
    max_committed: int = 32
    max_request_id_chars: int = 128
    max_timeout_ms: float = 60_000.0


# ---------------------------------------------------------------- JSON codec


def _reject_constant(name: str) -> float:
    raise ProtocolError(ErrorCode.INVALID_REQUEST, f"{name} is not valid JSON; send finite numbers")


def decode(payload: bytes, limits: Limits) -> dict[str, Any]:
    """Decode a payload to a JSON object, strictly.

    Refuses (``invalid_request``): more than ``limits.max_payload_bytes``, invalid
    UTF-8, invalid JSON, ``NaN``/``Infinity``, nesting too deep, and anything that
    is not a JSON object. A number that overflows a double (``1e999``) decodes to
    ``inf`` and is refused by the field's own check (every number must be finite).

    orjson decodes the payload (strict JSON, about ten times faster than the standard
    library: the service's overhead per request is mostly JSON); a payload it refuses
    is decoded again by the standard library, whose errors name line and column and
    which lets the field checks name an overflowing number.
    """
    if len(payload) > limits.max_payload_bytes:
        raise ProtocolError(
            ErrorCode.INVALID_REQUEST,
            f"payload of {len(payload)} bytes exceeds the limit of {limits.max_payload_bytes} bytes",
        )
    try:
        obj = orjson.loads(payload)
    except orjson.JSONDecodeError:
        obj = None  # the standard decoder below says precisely what is wrong
    if isinstance(obj, dict):
        return obj
    try:
        text = payload.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ProtocolError(ErrorCode.INVALID_REQUEST, f"payload is not UTF-8 (byte {e.start})") from None
    try:
        obj = json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as e:
        raise ProtocolError(
            ErrorCode.INVALID_REQUEST, f"invalid JSON at line {e.lineno} column {e.colno}: {e.msg}"
        ) from None
    except RecursionError:
        raise ProtocolError(ErrorCode.INVALID_REQUEST, "JSON nested too deeply") from None
    if not isinstance(obj, dict):
        raise ProtocolError(ErrorCode.INVALID_REQUEST, f"expected a JSON object, got {type(obj).__name__}")
    return obj


def encode(obj: dict[str, Any]) -> bytes:
    """Encode a message as compact UTF-8 JSON (orjson; numpy scalars and arrays as numbers and lists).

    orjson writes a non-finite float as ``null`` rather than refusing it: the messages
    built in stepopt hold only finite numbers (a plan is verified before it is sent,
    which needs finite poses), and the schemas' ``"type": "number"`` would flag a null.
    """
    return orjson.dumps(obj, option=orjson.OPT_SERIALIZE_NUMPY)


# ---------------------------------------------------------------- field checks


def _check_version(obj: dict[str, Any], request_id: str | None = None) -> None:
    v = obj.get("version")
    if "version" not in obj:
        raise ProtocolError(
            ErrorCode.INVALID_REQUEST,
            f'missing protocol version; send "version": {PROTOCOL_VERSION}',
            "version",
            request_id,
        )
    if isinstance(v, bool) or v != PROTOCOL_VERSION:
        raise ProtocolError(
            ErrorCode.INVALID_REQUEST,
            f"unsupported protocol version {v!r}; this service speaks version {PROTOCOL_VERSION}",
            "version",
            request_id,
        )


def _opt_str(obj: dict[str, Any], key: str, limits: Limits, request_id: str | None = None) -> str | None:
    v = obj.get(key)
    if v is None:
        return None
    if not isinstance(v, str):
        raise ProtocolError(ErrorCode.INVALID_REQUEST, f"expected a string, got {type(v).__name__}", key, request_id)
    if len(v) > limits.max_request_id_chars:
        raise ProtocolError(
            ErrorCode.INVALID_REQUEST, f"{len(v)} characters; at most {limits.max_request_id_chars}", key, request_id
        )
    return v


def _opt_number(obj: dict[str, Any], key: str, request_id: str | None = None) -> float | None:
    v = obj.get(key)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ProtocolError(ErrorCode.INVALID_REQUEST, f"expected a finite number, got {v!r}", key, request_id)
    return float(v)


def _committed(obj: dict[str, Any], limits: Limits, request_id: str | None) -> tuple[dict[str, Any], ...]:
    c = obj.get("committed")
    if c is None:
        return ()
    if not isinstance(c, list):
        raise ProtocolError(
            ErrorCode.INVALID_REQUEST, f"expected a list of footsteps, got {type(c).__name__}", "committed", request_id
        )
    if len(c) > limits.max_committed:
        raise ProtocolError(
            ErrorCode.INVALID_REQUEST,
            f"{len(c)} committed steps; at most {limits.max_committed}",
            "committed",
            request_id,
        )
    for i, s in enumerate(c):
        if not isinstance(s, dict):
            raise ProtocolError(
                ErrorCode.INVALID_REQUEST,
                f"expected a footstep object, got {type(s).__name__}",
                f"committed[{i}]",
                request_id,
            )
    return tuple(c)


def _object(obj: dict[str, Any], key: str, request_id: str | None, required: bool) -> dict[str, Any] | None:
    v = obj.get(key)
    if v is None:
        if required:
            raise ProtocolError(ErrorCode.INVALID_REQUEST, f"missing {key} object", key, request_id)
        return None
    if not isinstance(v, dict):
        raise ProtocolError(ErrorCode.INVALID_REQUEST, f"expected an object, got {type(v).__name__}", key, request_id)
    return v


# ---------------------------------------------------------------- messages


_REQUEST_FIELDS = frozenset({"version", "scene", "committed", "request_id", "client_id", "timeout_ms"})


@dataclass(frozen=True)
class PlanRequest:
    """Query payload on ``<prefix>/plan``.

    Attributes:
        scene: The scene, format v1 (parsed by :func:`stepopt.scene.parse_scene`).
        committed: Steps already being executed, held fixed (``{"side","x","y","theta"}``).
        request_id: Echoed in the reply; the caller matches replies with it.
        client_id: Key of the warm-start state on the service (one per client); the
            Zenoh id of the client session by default.
        timeout_ms: Deadline of the solve [ms]: a slower solve is answered ``timeout``.
    """

    scene: dict[str, Any]
    committed: tuple[dict[str, Any], ...] = ()
    request_id: str | None = None
    client_id: str | None = None
    timeout_ms: float | None = None

    @classmethod
    def from_json(cls, obj: dict[str, Any], limits: Limits) -> PlanRequest:
        """Check the envelope (not the scene itself) and build the request."""
        request_id = _opt_str(obj, "request_id", limits)
        _check_version(obj, request_id)
        unknown = sorted(set(obj) - _REQUEST_FIELDS)
        if unknown:
            raise ProtocolError(
                ErrorCode.INVALID_REQUEST,
                f"unknown field; a plan request has {sorted(_REQUEST_FIELDS)}",
                unknown[0],
                request_id,
            )
        timeout_ms = _opt_number(obj, "timeout_ms", request_id)
        if timeout_ms is not None and not 0 < timeout_ms <= limits.max_timeout_ms:
            raise ProtocolError(
                ErrorCode.INVALID_REQUEST,
                f"must be in (0, {limits.max_timeout_ms:g}] ms, got {timeout_ms:g}",
                "timeout_ms",
                request_id,
            )
        return cls(
            scene=_object(obj, "scene", request_id, required=True) or {},
            committed=_committed(obj, limits, request_id),
            request_id=request_id,
            client_id=_opt_str(obj, "client_id", limits, request_id),
            timeout_ms=timeout_ms,
        )

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"version": PROTOCOL_VERSION, "scene": self.scene}
        if self.committed:
            out["committed"] = list(self.committed)
        for key in ("request_id", "client_id", "timeout_ms"):
            v = getattr(self, key)
            if v is not None:
                out[key] = v
        return out


@dataclass(frozen=True)
class TargetUpdate:
    """Put on ``<prefix>/target``: a new goal for continuous replanning.

    Attributes:
        seq: Sequence number chosen by the sender (echoed on ``plan/current``).
        stamp: Time of the observation on the sender's clock [s] (UNIX time).
        goal: Stance goal ``{"x","y","theta"}`` or hand goal ``{"hand": [x,y,z]}``.
        scene: Optional full scene that replaces the stream's base scene (needed once).
        obstacles: Optional obstacle list replacing the base scene's obstacles.
        committed: Optional steps being executed, held fixed.
    """

    seq: int
    stamp: float
    goal: dict[str, Any]
    scene: dict[str, Any] | None = None
    obstacles: tuple[Any, ...] | None = None
    committed: tuple[dict[str, Any], ...] = ()

    @classmethod
    def from_json(cls, obj: dict[str, Any], limits: Limits) -> TargetUpdate:
        _check_version(obj)
        seq = obj.get("seq")
        if isinstance(seq, bool) or not isinstance(seq, int) or seq < 0:
            raise ProtocolError(ErrorCode.INVALID_REQUEST, f"expected an integer >= 0, got {seq!r}", "seq")
        stamp = _opt_number(obj, "stamp")
        if stamp is None:
            raise ProtocolError(ErrorCode.INVALID_REQUEST, "missing time stamp [s]", "stamp")
        obstacles = obj.get("obstacles")
        if obstacles is not None and not isinstance(obstacles, list):
            raise ProtocolError(
                ErrorCode.INVALID_REQUEST, f"expected a list, got {type(obstacles).__name__}", "obstacles"
            )
        return cls(
            seq=seq,
            stamp=stamp,
            goal=_object(obj, "goal", None, required=True) or {},
            scene=_object(obj, "scene", None, required=False),
            obstacles=None if obstacles is None else tuple(obstacles),
            committed=_committed(obj, limits, None),
        )

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"version": PROTOCOL_VERSION, "seq": self.seq, "stamp": self.stamp, "goal": self.goal}
        if self.scene is not None:
            out["scene"] = self.scene
        if self.obstacles is not None:
            out["obstacles"] = list(self.obstacles)
        if self.committed:
            out["committed"] = list(self.committed)
        return out


def error_message(
    code: ErrorCode | str, message: str, field: str = "", request_id: str | None = None
) -> dict[str, Any]:
    """Error reply payload: ``{"version", "request_id"?, "error": {"code", "message", "field"}}``."""
    out: dict[str, Any] = {
        "version": PROTOCOL_VERSION,
        "error": {"code": str(code), "message": message, "field": field},
    }
    if request_id is not None:
        out["request_id"] = request_id
    return out


def plan_reply(plan: dict[str, Any], request_id: str | None, plan_ms: float | None = None) -> dict[str, Any]:
    """OK reply payload: the plan (format v1) with the ``request_id`` it answers.

    ``plan_ms`` [ms], when given, is the service's wall time of the planning call
    (``service.plan_ms``): round trip minus it is the cost of the service and network.
    The service adds ``service.handled_ms`` [ms], from the query's arrival to the reply
    being encoded (waiting for a worker, decoding, planning); round trip minus it is
    the cost of Zenoh, encoding and the client.
    """
    out = dict(plan)
    if request_id is not None:
        out["request_id"] = request_id
    if plan_ms is not None:
        out["service"] = {"plan_ms": plan_ms}
    return out


def plan_update(
    seq: int | None,
    stamp: float | None,
    *,
    plan: dict[str, Any] | None = None,
    error: dict[str, Any] | None = None,
    coalesced: int = 0,
) -> dict[str, Any]:
    """Payload on ``<prefix>/plan/current``.

    Args:
        seq: ``seq`` of the target this answers (``None`` if the update was unreadable).
        stamp: ``stamp`` of that target [s].
        plan: The plan (format v1), or
        error: the ``error`` object ``{"code","message","field"}``.
        coalesced: Targets received since the previous update and skipped for this newer one.
    """
    if (plan is None) == (error is None):
        raise ValueError("give exactly one of plan and error")
    out: dict[str, Any] = {"version": PROTOCOL_VERSION, "seq": seq, "stamp": stamp, "coalesced": coalesced}
    if plan is not None:
        out["plan"] = plan
    else:
        out["error"] = error
    return out
