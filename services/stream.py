"""Continuous replanning from a target stream: ``<prefix>/target`` to ``<prefix>/plan/current``.

Target updates (:class:`~services.protocol.TargetUpdate`) are posted into a one-slot
mailbox: a newer update replaces an unsolved older one, so the solver always works on
the newest target and a burst never builds a backlog.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

import zenoh

from services.protocol import ErrorCode, Keys, Limits, ProtocolError, TargetUpdate, decode, plan_update
from services.requests import Planner, scene_error, solve
from stepopt.errors import SceneError
from stepopt.footsteps import Footstep
from stepopt.scene import Scene, parse_scene

log = logging.getLogger("stepopt.service.planner")


class TargetStream:
    """Continuous replanning of one robot from ``<prefix>/target`` to ``<prefix>/plan/current``.

    Updates are posted into a one-slot mailbox: a newer update replaces an unsolved
    older one (coalescing), so the solver always works on the newest target.
    """

    def __init__(
        self,
        keys: Keys,
        planner: Planner,
        publish: Callable[[dict[str, Any]], None],
        limits: Limits,
        base_scene: dict[str, Any] | None,
    ) -> None:
        self._keys = keys
        self._planner = planner
        self._publish = publish
        self._limits = limits
        self._base = base_scene
        self._cond = threading.Condition()
        self._pending: TargetUpdate | None = None
        self._skipped = 0
        self._stopping = False
        self._thread = threading.Thread(target=self._run, name=f"stream:{keys.prefix}", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout_s: float = 10.0) -> None:
        """Finish the solve in progress (its plan is published), then stop."""
        with self._cond:
            self._stopping = True
            self._cond.notify_all()
        self._thread.join(timeout_s)

    def on_sample(self, sample: zenoh.Sample) -> None:
        """Subscriber callback: decode and post; a bad update is answered on ``plan/current`` at once."""
        payload = sample.payload.to_bytes()
        try:
            update = TargetUpdate.from_json(decode(payload, self._limits), self._limits)
        except ProtocolError as e:
            log.info(
                "target",
                extra={
                    "fields": {
                        "robot": self._keys.robot,
                        "status": "error",
                        "code": e.code,
                        "field": e.field,
                        "bytes": len(payload),
                    }
                },
            )
            self._publish(plan_update(_peek_seq(payload), None, error=e.to_json()["error"]))
            return
        with self._cond:
            if self._pending is not None:
                self._skipped += 1
            self._pending = update
            self._cond.notify()

    def _take(self) -> tuple[TargetUpdate, int] | None:
        with self._cond:
            while self._pending is None and not self._stopping:
                self._cond.wait()
            if self._pending is None:
                return None
            update, skipped = self._pending, self._skipped
            self._pending, self._skipped = None, 0
            return update, skipped

    def _scene_for(self, update: TargetUpdate) -> tuple[Scene, list[Footstep]]:
        """The scene to solve: base scene (replaced by ``update.scene``), obstacles, then the new goal."""
        base = self._base
        if update.scene is not None:
            try:
                parse_scene(update.scene)
            except SceneError as e:
                raise scene_error(e, None, "scene.") from None
            base = dict(update.scene)
        if base is None:
            raise ProtocolError(
                ErrorCode.INVALID_REQUEST,
                'no base scene yet: send one target with a "scene", or start the service with service.stream_scene',
                "scene",
            )
        if update.obstacles is not None:
            base = {**base, "obstacles": list(update.obstacles)}
        try:
            scene = parse_scene({**base, "goal": update.goal})
            committed = [Footstep.from_json(s, field=f"committed[{i}]") for i, s in enumerate(update.committed)]
        except SceneError as e:
            top = e.field.startswith(("committed", "goal", "obstacles"))
            raise scene_error(e, None, "" if top else "scene.") from None
        self._base = base  # the new scene / obstacles hold for the next goals
        return scene, committed

    def _run(self) -> None:
        while (item := self._take()) is not None:
            update, skipped = item
            t0 = time.perf_counter()
            fields: dict[str, Any] = {"robot": self._keys.robot, "seq": update.seq, "coalesced": skipped}
            try:
                scene, committed = self._scene_for(update)
                body = solve(self._planner, scene, committed, None, float("inf"))
                msg = plan_update(update.seq, update.stamp, plan=body, coalesced=skipped)
                fields.update(status="ok", solve_ms=body.get("stats", {}).get("solve_ms"))
            except ProtocolError as e:
                msg = plan_update(update.seq, update.stamp, error=e.to_json()["error"], coalesced=skipped)
                fields.update(status="error", code=e.code, field=e.field)
            try:
                self._publish(msg)
            except Exception:
                log.exception("cannot publish plan", extra={"fields": fields})
            fields["total_ms"] = round((time.perf_counter() - t0) * 1e3, 3)
            log.info("target", extra={"fields": fields})


def _peek_seq(payload: bytes) -> int | None:
    """Best-effort ``seq`` of a target update that could not be parsed."""
    rid = None
    try:
        obj = decode(payload, Limits(max_payload_bytes=1 << 20))
        rid = obj.get("seq")
    except ProtocolError:
        pass
    return rid if isinstance(rid, int) and not isinstance(rid, bool) else None
