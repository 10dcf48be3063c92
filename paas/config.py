"""Typed service configuration, validated once at start-up.

Each service describes its settings as a dataclass; `load_config` fills it from,
lowest precedence first:

1. the dataclass defaults;
2. an optional TOML file (`--config FILE`) whose top-level keys are the fields;
3. environment variables `PAAS_<SERVICE>_<FIELD>` (e.g. `PAAS_PLANNER_INSTANCE`);
4. explicit overrides (command-line flags).

Unknown keys (in the file, or `PAAS_<SERVICE>_*` variables naming no field), wrong
types and bad values all raise `ConfigError`, whose message names the field and
where the value came from; the CLI prints it and exits with code 2.

Supported field types: str, int, float, bool, Literal[...] of str/int, lists of
those, and `X | None`. Per-field checks go in the field's metadata
(`field(default=..., metadata=about(doc, check=...))`); cross-field checks in a
`validate(self)` method that raises ValueError.
"""

from __future__ import annotations

import dataclasses
import os
import tomllib
import types
import typing
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar

C = TypeVar("C")

Check = Callable[[Any], "str | None"]
"""Returns None when the value is fine, else a short reason ('must be > 0')."""


class ConfigError(ValueError):
    """A setting is unknown, mistyped or out of range; the message names field and source."""


def about(doc: str = "", check: Check | None = None) -> dict[str, Any]:
    """Field metadata: a one-line description and an optional value check.

    x: int = dataclasses.field(default=3, metadata=about("how many", check=at_least(1)))
    """
    return {"doc": doc, "check": check}


# ------------------------------------------------------------------------ checks


def positive(value: float) -> str | None:
    return None if value > 0 else "must be > 0"


def at_least(low: float) -> Check:
    return lambda value: None if value >= low else f"must be >= {low}"


def each(check: Callable[[Any], Any]) -> Check:
    """Apply a validating callable (raises ValueError) to every list element."""

    def run(values: list[Any]) -> str | None:
        for value in values:
            try:
                check(value)
            except ValueError as exc:
                return str(exc)
        return None

    return run


def validator(check: Callable[[Any], Any]) -> Check:
    """Adapt a callable that raises ValueError into a Check."""

    def run(value: Any) -> str | None:
        try:
            check(value)
        except ValueError as exc:
            return str(exc)
        return None

    return run


def instance_of(service: str) -> Check:
    """Valid instance id of `service` (it forms the liveliness key paas/alive/<service>/<instance>)."""
    from schemas import keys

    return validator(lambda value: keys.alive(service, value))


def session_id() -> Check:
    """Valid simulation session id (it forms the keys paas/session/<id>/...)."""
    from schemas import keys

    return validator(keys.session)


# ------------------------------------------------------------ bus field factories
# The bus settings every service config repeats (same names, docs, checks and env variables
# PAAS_<SERVICE>_SESSION / _CONNECT / _INSTANCE / _CONNECT_TIMEOUT), as dataclass field factories:
#
#     session: str = session_field()
#     connect: list[str] = connect_field()
#     instance: str = instance_field(SERVICE)
#     connect_timeout: float = connect_timeout_field()


def session_field(doc: str = "simulation session id") -> Any:
    """A required session id (validated: it forms the keys paas/session/<id>/...)."""
    return dataclasses.field(metadata=about(doc, session_id()))


def connect_field() -> Any:
    """Router endpoints, default empty (then `$PAAS_ZENOH_CONNECT` or the local router), each validated."""
    from paas import bus

    return dataclasses.field(
        default_factory=list,
        metadata=about(
            f"router endpoints (empty: ${bus.CONNECT_ENV} or {bus.DEFAULT_CONNECT})", each(bus.check_endpoint)
        ),
    )


def instance_field(service: str) -> Any:
    """The instance id of `service`, default `<hostname>-<pid>` (validated as a liveliness key chunk)."""
    from paas import bus

    return dataclasses.field(default_factory=bus.default_instance, metadata=about("instance id", instance_of(service)))


def connect_timeout_field(default: float = 10.0) -> Any:
    """Seconds to keep retrying the router at start-up (>= 0)."""
    return dataclasses.field(default=default, metadata=about("seconds to keep retrying the router", at_least(0.0)))


# ----------------------------------------------------------------------- loading


def env_prefix(service: str) -> str:
    return f"PAAS_{service.upper().replace('-', '_')}_"


def load_config(
    cls: type[C],
    service: str,
    *,
    file: str | os.PathLike[str] | None = None,
    env: Mapping[str, str] | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> C:
    """Build and validate `cls` from defaults, `file`, environment and `overrides` (None = unset)."""
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    hints = typing.get_type_hints(cls)
    values: dict[str, Any] = {}
    sources: dict[str, str] = {}

    if file is not None:
        where = f"config file {os.fspath(file)}"
        try:
            data = tomllib.loads(Path(file).read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ConfigError(f"{where}: no such file") from None
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            raise ConfigError(f"{where}: {exc}") from None
        for name, raw in data.items():
            if name not in fields:
                raise ConfigError(f"unknown setting {name!r} in {where}; known: {', '.join(fields)}")
            values[name] = _coerce(raw, hints[name], name, where, from_text=False)
            sources[name] = where

    prefix = env_prefix(service)
    environ = os.environ if env is None else env
    for var, text in environ.items():
        if not var.startswith(prefix):
            continue
        name = var[len(prefix) :].lower()
        where = f"environment variable {var}"
        if name not in fields:
            known = ", ".join(prefix + n.upper() for n in fields)
            raise ConfigError(f"unknown setting in {where}; known: {known}")
        values[name] = _coerce(text, hints[name], name, where, from_text=True)
        sources[name] = where

    for name, raw in (overrides or {}).items():
        if raw is None:
            continue
        if name not in fields:
            raise ConfigError(f"unknown setting {name!r} in command-line override")
        where = f"command line (--{name.replace('_', '-')})"
        values[name] = _coerce(raw, hints[name], name, where, from_text=isinstance(raw, str))
        sources[name] = where

    for name, value in values.items():
        check = fields[name].metadata.get("check")
        reason = check(value) if check else None
        if reason:
            raise ConfigError(f"{name} = {value!r} from {sources[name]}: {reason}")
    try:
        config = cls(**values)
    except TypeError as exc:  # a required field without default was not given anywhere
        raise ConfigError(f"{cls.__name__}: {exc}") from None
    for name, f in fields.items():
        check = f.metadata.get("check")
        if name not in values and check and (reason := check(getattr(config, name))):
            raise ConfigError(f"{name} = {getattr(config, name)!r} (default): {reason}")
    validate = getattr(config, "validate", None)
    if callable(validate):
        try:
            validate()
        except ValueError as exc:
            raise ConfigError(f"{cls.__name__}: {exc}") from None
    return config


def describe(cls: type) -> list[tuple[str, str, str]]:
    """(field, type, description) rows, e.g. for `--help` epilogues and docs."""
    hints = typing.get_type_hints(cls)
    return [(f.name, _type_name(hints[f.name]), f.metadata.get("doc", "")) for f in dataclasses.fields(cls)]


# ---------------------------------------------------------------------- coercion

_TRUE = {"1", "true", "yes", "on"}
_FALSE = {"0", "false", "no", "off"}


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _fail(name: str, where: str, value: Any, expected: str) -> ConfigError:
    return ConfigError(f"{name} = {value!r} from {where}: expected {expected}")


def _coerce(value: Any, tp: Any, name: str, where: str, *, from_text: bool) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        inner = [a for a in args if a is not type(None)]
        if type(None) in args and (value is None or (from_text and value.strip().lower() in ("", "none"))):
            return None
        if len(inner) != 1:
            raise TypeError(f"unsupported config type {tp!r} for {name}")
        return _coerce(value, inner[0], name, where, from_text=from_text)
    if origin is list:
        (item,) = args
        if from_text and isinstance(value, str):
            value = [part.strip() for part in value.split(",") if part.strip()]
        if not isinstance(value, list | tuple):
            raise _fail(name, where, value, f"a list of {_type_name(item)}")
        return [_coerce(v, item, f"{name}[{i}]", where, from_text=from_text) for i, v in enumerate(value)]
    if origin is typing.Literal:
        choices = args
        if from_text and isinstance(value, str) and all(isinstance(c, int) for c in choices):
            value = _coerce(value, int, name, where, from_text=True)
        if value not in choices or isinstance(value, bool):
            raise _fail(name, where, value, "one of " + ", ".join(repr(c) for c in choices))
        return value
    if tp is bool:
        if isinstance(value, bool):
            return value
        if from_text and isinstance(value, str) and value.strip().lower() in _TRUE | _FALSE:
            return value.strip().lower() in _TRUE
        raise _fail(name, where, value, "a boolean (true/false)")
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if from_text and isinstance(value, str):
            try:
                return int(value.strip())
            except ValueError:
                pass
        raise _fail(name, where, value, "an integer")
    if tp is float:
        if isinstance(value, int | float) and not isinstance(value, bool):
            result = float(value)
        elif from_text and isinstance(value, str):
            try:
                result = float(value.strip())
            except ValueError:
                raise _fail(name, where, value, "a number") from None
        else:
            raise _fail(name, where, value, "a number")
        if result != result or result in (float("inf"), float("-inf")):
            raise _fail(name, where, value, "a finite number")
        return result
    if tp is str:
        if isinstance(value, str):
            return value
        raise _fail(name, where, value, "a string")
    if tp is Path:
        if isinstance(value, str | os.PathLike):
            return Path(value)
        raise _fail(name, where, value, "a path")
    raise TypeError(f"unsupported config type {tp!r} for {name}")
