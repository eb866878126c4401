"""What a session records about itself: which build, which robot, which configuration.

Written first in every file (MCAP metadata ``stepopt.session`` and attachment
``config.json``), so that even a file whose process was killed says what made it.
``config.json`` is the JSON of the configuration the process ran with; by
convention its ``"planner"`` entry is a :class:`stepopt.planner.PlannerConfig` as a
dict (:func:`planner_config_json`), which replay uses to rebuild the planner.
"""

from __future__ import annotations

import hashlib
import json
import platform
import re
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import stepopt
from stepopt.record.errors import RecordingError

SESSION_METADATA = "stepopt.session"
"""Name of the MCAP metadata record describing the session."""
CONFIG_ATTACHMENT = "config.json"
"""Name of the MCAP attachment holding the configuration."""
_SHA = re.compile(r"^[0-9a-f]{40}$")


def canonical_json(obj: Any) -> bytes:
    """``obj`` as JSON with sorted keys and no spaces (the bytes the config hash is taken of)."""
    try:
        return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False).encode("utf-8")
    except (TypeError, ValueError) as e:
        raise RecordingError(f"config is not JSON-serialisable ({e}): pass plain dicts, lists, numbers, strings") from e


def config_hash(config: Mapping[str, Any]) -> str:
    """SHA-256 (hex) of :func:`canonical_json` of ``config``."""
    return hashlib.sha256(canonical_json(dict(config))).hexdigest()


def planner_config_json(config: Any) -> dict[str, Any]:
    """A :class:`~stepopt.planner.PlannerConfig` as the dict ``PlannerConfig.from_dict`` reads back."""
    return asdict(config)


def git_commit(start: Path | None = None) -> str | None:
    """The commit checked out in the git work tree holding ``start`` (default: the stepopt package), or ``None``.

    Reads ``.git`` (a directory, or a ``gitdir:`` file for worktrees), ``HEAD``, the loose
    ref or ``packed-refs`` (no ``git`` process: the library starts none).
    """
    here = (start or Path(stepopt.__file__)).resolve()
    gitdir = None
    for d in [here, *here.parents]:
        dot = d / ".git"
        if dot.is_dir():
            gitdir = dot
        elif dot.is_file():
            text = dot.read_text(encoding="utf-8", errors="replace").strip()
            if text.startswith("gitdir:"):
                gitdir = (d / text[len("gitdir:") :].strip()).resolve()
        if gitdir is not None:
            break
    if gitdir is None:
        return None
    try:
        head = (gitdir / "HEAD").read_text(encoding="utf-8").strip()
        if not head.startswith("ref:"):
            return head if _SHA.match(head) else None
        ref = head[len("ref:") :].strip()
        common = gitdir
        if (gitdir / "commondir").is_file():
            common = (gitdir / (gitdir / "commondir").read_text(encoding="utf-8").strip()).resolve()
        for base in (gitdir, common):
            if (base / ref).is_file():
                sha = (base / ref).read_text(encoding="utf-8").strip()
                return sha if _SHA.match(sha) else None
        packed = common / "packed-refs"
        if packed.is_file():
            for line in packed.read_text(encoding="utf-8").splitlines():
                parts = line.split()
                if len(parts) == 2 and parts[1] == ref and _SHA.match(parts[0]):
                    return parts[0]
    except OSError:
        return None
    return None


@dataclass(frozen=True)
class SessionInfo:
    """The description written at the start of a session.

    Attributes:
        robot: Robot name (the URDF's, e.g. ``hrp2like``).
        config: The configuration, JSON-serialisable (attached as ``config.json``).
        role: Which process records (``planner``, ``controller``, ``simulate``, ``demo``, ``replay``...).
        stepopt_version: ``stepopt.__version__``.
        git_commit: Commit of the source tree, ``None`` when not run from a git checkout.
        started_ns: Wall time the session started [ns since the UNIX epoch].
        extra: More ``key: value`` strings for the metadata record.
    """

    robot: str
    config: Mapping[str, Any] = field(default_factory=dict)
    role: str = ""
    stepopt_version: str = stepopt.__version__
    git_commit: str | None = None
    started_ns: int = 0
    extra: Mapping[str, str] = field(default_factory=dict)

    @classmethod
    def create(
        cls,
        robot: str,
        config: Mapping[str, Any] | None = None,
        role: str = "",
        extra: Mapping[str, str] | None = None,
        commit: str | None = None,
    ) -> SessionInfo:
        """A session starting now; ``commit`` defaults to :func:`git_commit`."""
        config = dict(config or {})
        canonical_json(config)  # fail here, in the caller's thread, if it cannot be written
        return cls(
            robot,
            config,
            role,
            stepopt.__version__,
            commit if commit is not None else git_commit(),
            time.time_ns(),
            dict(extra or {}),
        )

    @property
    def config_json(self) -> bytes:
        """The ``config.json`` attachment (indented, sorted keys)."""
        return json.dumps(dict(self.config), sort_keys=True, indent=2, allow_nan=False).encode("utf-8")

    def metadata(self) -> dict[str, str]:
        """The ``stepopt.session`` metadata record (MCAP metadata values are strings)."""
        out = {
            "stepopt_version": self.stepopt_version,
            "git_commit": self.git_commit or "",
            "robot": self.robot,
            "config_hash": config_hash(self.config),
            "role": self.role,
            "started_ns": str(self.started_ns),
            "python": platform.python_version(),
        }
        for k, v in self.extra.items():
            if k in out:
                raise RecordingError(f"session extra key {k!r} is reserved; choose another name")
            out[str(k)] = str(v)
        return out
