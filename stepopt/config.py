"""One loader for every parameter dataclass: nested tables, unknown keys named with a suggestion.

``from_dict(PlannerConfig, {"bounds": {"dx_max": 0.3}, "solver": "sqp"})`` builds the frozen
dataclass from a mapping (a TOML, JSON or JSON5 table), recursing into fields whose type is
itself a dataclass, turning lists into tuples where the field is a tuple, and checking
``Literal`` choices. A key the dataclass does not have is an error that names it and
suggests the nearest known one::

    ConfigError: config.bounds.dx_mx: unknown option; did you mean 'dx_max'? (known: dx_max, dx_min, ...)

Checks done by the dataclass itself (``__post_init__``) raise their own domain error
(:class:`~stepopt.control.errors.ControlError`, :class:`~stepopt.walking.errors.WalkingError`, ...).
"""

from __future__ import annotations

import dataclasses
import difflib
import tomllib
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

from stepopt.errors import StepoptError

T = TypeVar("T")


class ConfigError(StepoptError, ValueError):
    """A parameter file or table is malformed.

    ``ConfigError(message)`` names no key; ``ConfigError(field, message)`` does.

    Attributes:
        field: Dotted path of the offending key, e.g. ``config.bounds.dx_max`` (``""``: none).
        message: What is wrong and what to change.
    """

    def __init__(self, field: str, message: str | None = None) -> None:
        if message is None:
            field, message = "", field
        super().__init__(f"{field}: {message}" if field else message)
        self.field = field
        self.message = message

    def to_json(self) -> dict[str, Any]:
        """``{"error": {"code": "invalid_config", "field", "message"}}``."""
        return {"error": {"code": "invalid_config", "field": self.field, "message": self.message}}


def suggestion(key: str, known: typing.Iterable[str]) -> str:
    """``"did you mean 'x'? "`` for the nearest of ``known`` to a misspelt ``key``, or ``""``."""
    close = difflib.get_close_matches(key, list(known), n=1, cutoff=0.6)
    return f"did you mean {close[0]!r}? " if close else ""


def check_keys(table: Mapping[str, Any], known: typing.Collection[str], where: str) -> None:
    """Raise :class:`ConfigError` for the first key of ``table`` not in ``known``, with a suggestion."""
    for key in table:
        if key not in known:
            raise ConfigError(
                f"{where}.{key}" if where else str(key),
                f"unknown option; {suggestion(str(key), known)}(known: {', '.join(sorted(known))})",
            )


def _convert(tp: Any, value: Any, where: str) -> Any:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if not isinstance(value, Mapping):
            raise ConfigError(where, f"expected a table of {tp.__name__} options, got {type(value).__name__}")
        return from_dict(tp, value, where)
    if origin is typing.Literal:
        choices = typing.get_args(tp)
        if value not in choices:
            raise ConfigError(where, f"must be one of {', '.join(repr(c) for c in choices)}; got {value!r}")
        return value
    if origin in (typing.Union, types.UnionType):
        members = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return _convert(members[0], value, where) if len(members) == 1 else value
    if origin is tuple and isinstance(value, list | tuple):
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{where}[{i}]") for i, v in enumerate(value))
        if args and len(args) != len(value):
            raise ConfigError(where, f"expected {len(args)} values, got {len(value)}")
        return (
            tuple(_convert(a, v, f"{where}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=False)))
            if args
            else tuple(value)
        )
    if tp is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if tp in (float, int) and isinstance(value, bool):
        raise ConfigError(where, f"expected a number, got {value!r}")
    if tp is float and not isinstance(value, float):
        raise ConfigError(where, f"expected a number, got {type(value).__name__} {value!r}")
    if tp is int and not isinstance(value, int):
        raise ConfigError(where, f"expected an integer, got {type(value).__name__} {value!r}")
    if tp is bool and not isinstance(value, bool):
        raise ConfigError(where, f"expected true or false, got {value!r}")
    if tp is str and not isinstance(value, str):
        raise ConfigError(where, f"expected a string, got {type(value).__name__} {value!r}")
    return value


def from_dict(cls: type[T], data: Mapping[str, Any], where: str = "") -> T:
    """Build the dataclass ``cls`` from ``data`` (see the module docstring).

    Args:
        cls: A dataclass whose fields all have defaults for the keys ``data`` may omit.
        data: Its options, nested tables for nested dataclasses.
        where: Dotted path of ``data`` in the file, for the messages (e.g. ``"planner"``).

    Raises:
        ConfigError: an unknown key (with a suggestion), a value of the wrong type, or a check
            of the dataclass that fails.
    """
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    if not isinstance(data, Mapping):
        raise ConfigError(where, f"expected a table, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls) if f.init]
    check_keys(data, names, where)
    kwargs = {k: _convert(hints.get(k, Any), v, f"{where}.{k}" if where else k) for k, v in data.items()}
    try:
        return cls(**kwargs)
    except StepoptError:
        raise  # the dataclass's own check: a domain error that names the option
    except (TypeError, ValueError) as exc:
        raise ConfigError(where, str(exc)) from None


def read_toml(path: str | Path) -> dict[str, Any]:
    """The tables of a TOML file.

    Raises:
        ConfigError: the file cannot be read or is not valid TOML (field ``file``).
    """
    p = Path(path)
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError("file", f"cannot read {p}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError("file", f"{p} is not valid TOML: {exc}") from None


def from_toml(cls: type[T], path: str | Path, table: str | None = None) -> T:
    """``cls`` from a TOML file: its table ``table`` if given and present, else the whole file."""
    data = read_toml(path)
    if table is not None and table in data:
        return from_dict(cls, data[table], table)
    return from_dict(cls, data)
