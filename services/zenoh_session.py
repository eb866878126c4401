"""Opening a Zenoh session from a small, explicit configuration.

Every stepopt process opens its own session. The defaults keep everything on
loopback:

* the planner service runs in ``peer`` mode and listens on
  ``tcp/127.0.0.1:7447`` only;
* a client runs in ``peer`` mode, listens nowhere and connects to
  ``tcp/127.0.0.1:7447``;
* multicast scouting is off, so nothing is sent to or accepted from other
  interfaces unless an endpoint says so.

Several hosts meet through a router (``stepopt serve router``): the planner and
its clients then use ``mode = "client"`` with ``connect = ["tcp/<router>:7447"]``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from typing import Any, Literal

import zenoh

Mode = Literal["peer", "client", "router"]

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
"""The loopback endpoint the planner listens on and clients connect to by default."""

_MODES = ("peer", "client", "router")


@dataclass(frozen=True)
class ZenohConfig:
    """How a process joins the Zenoh network.

    Attributes:
        mode: ``peer`` (default), ``client`` (through a router only) or ``router``.
        listen: Endpoints to listen on, e.g. ``("tcp/127.0.0.1:7447",)``. Empty: listen nowhere.
        connect: Endpoints to connect to, e.g. ``("tcp/10.0.0.2:7447",)``.
        multicast_scouting: Discover peers by UDP multicast. Off by default: it would
            reach every interface.
        connect_timeout_s: How long a ``client``-mode session tries its ``connect``
            endpoints at open before giving up [s]; peers keep retrying in the background.
        retry_period_s: Initial period between reconnection attempts to a lost
            ``connect`` endpoint [s].
        zenoh_config_file: Optional native Zenoh JSON5 configuration loaded first; the
            fields above are applied on top of it.
    """

    mode: Mode = "peer"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = (DEFAULT_ENDPOINT,)
    multicast_scouting: bool = False
    connect_timeout_s: float = 5.0
    retry_period_s: float = 0.1
    zenoh_config_file: str | None = None

    def __post_init__(self) -> None:
        if self.mode not in _MODES:
            raise ValueError(f"zenoh.mode: {self.mode!r} is not one of {', '.join(_MODES)}")
        for name in ("listen", "connect"):
            endpoints = getattr(self, name)
            if isinstance(endpoints, str):
                raise ValueError(f"zenoh.{name}: give a list of endpoints, not the string {endpoints!r}")
            for ep in endpoints:
                if "/" not in ep:
                    raise ValueError(f"zenoh.{name}: {ep!r} is not an endpoint like 'tcp/127.0.0.1:7447'")
        if self.connect_timeout_s <= 0 or self.retry_period_s <= 0:
            raise ValueError("zenoh.connect_timeout_s and zenoh.retry_period_s must be > 0 [s]")

    @classmethod
    def service_default(cls) -> ZenohConfig:
        """Defaults of a serving process: peer, listen on loopback 7447, connect nowhere."""
        return cls(mode="peer", listen=(DEFAULT_ENDPOINT,), connect=())

    @classmethod
    def router_default(cls) -> ZenohConfig:
        """Defaults of ``stepopt serve router``: router mode listening on loopback 7447."""
        return cls(mode="router", listen=(DEFAULT_ENDPOINT,), connect=())

    @classmethod
    def from_dict(cls, d: dict[str, Any], base: ZenohConfig | None = None) -> ZenohConfig:
        """Build from a ``[zenoh]`` table of a TOML/JSON file; unknown keys are an error."""
        base = base if base is not None else cls()
        known = {f for f in cls.__dataclass_fields__}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"zenoh: unknown key(s) {sorted(unknown)}; known: {sorted(known)}")
        kw: dict[str, Any] = dict(d)
        for name in ("listen", "connect"):
            if name in kw:
                if not isinstance(kw[name], list | tuple):
                    raise ValueError(f"zenoh.{name}: expected a list of endpoints")
                kw[name] = tuple(kw[name])
        return replace(base, **kw)

    def to_zenoh(self) -> zenoh.Config:
        """Translate to a native :class:`zenoh.Config`."""
        conf = zenoh.Config.from_file(self.zenoh_config_file) if self.zenoh_config_file else zenoh.Config()
        conf.insert_json5("mode", json.dumps(self.mode))
        conf.insert_json5("listen/endpoints", json.dumps(list(self.listen)))
        conf.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
        conf.insert_json5("scouting/multicast/enabled", json.dumps(self.multicast_scouting))
        timeout_ms = int(self.connect_timeout_s * 1000)
        retry_ms = max(1, int(self.retry_period_s * 1000))
        # A client must find its router within the timeout; a peer keeps trying in the background.
        conf.insert_json5("connect/timeout_ms", json.dumps({"client": timeout_ms, "peer": -1, "router": -1}))
        conf.insert_json5("connect/exit_on_failure", json.dumps({"client": True, "peer": False, "router": False}))
        conf.insert_json5(
            "connect/retry",
            json.dumps({"period_init_ms": retry_ms, "period_max_ms": max(retry_ms, 1000), "period_increase_factor": 2}),
        )
        return conf


def open_session(config: ZenohConfig) -> zenoh.Session:
    """Open a Zenoh session configured by ``config``.

    Raises:
        ConnectionError: the session could not be opened (e.g. the listen port is in
            use, or a client found no router within ``connect_timeout_s``).
    """
    try:
        return zenoh.open(config.to_zenoh())
    except zenoh.ZError as e:
        raise ConnectionError(
            f"cannot open a Zenoh session (mode={config.mode}, listen={list(config.listen)}, "
            f"connect={list(config.connect)}): {e}. Check that the port is free or the router is up."
        ) from e


__all__ = ["DEFAULT_ENDPOINT", "Mode", "ZenohConfig", "open_session"]
