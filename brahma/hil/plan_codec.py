"""Typed JSON for the frozen dataclasses of `brahma.hil.plan`: every field checked against its
annotation (bool, int, float, str, Path, `X | None`, `tuple[X, ...]`, a nested dataclass),
unknown and missing fields refused, each error naming the field. Plan files are written with
mode 0600: a plan may hold a secret (the target's External Mode token)."""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
import types
from pathlib import Path
from typing import Any, ClassVar, Self, Union, get_args, get_origin, get_type_hints

from brahma.errors import ConfigError

PLAN_VERSION = 1


class PlanError(ConfigError):
    """A plan, or its file, with a bad, unknown or missing field (the message names it)."""

    def __init__(self, message: str, field: str | None = None, text: str = "") -> None:
        super().__init__(message)
        self.field, self.text = field, text


class _FieldError(Exception):
    def __init__(self, path: str, text: str) -> None:
        super().__init__(text)
        self.path, self.text = path, text


class Plan:
    """Base of a plan dataclass (`@dataclass(frozen=True)` subclasses with a `KIND`): its
    fields are checked and normalized on construction (a list to a tuple, a str to a Path, an
    int to a float, a dict to the nested dataclass)."""

    KIND: ClassVar[str]

    def __post_init__(self) -> None:
        try:
            for name, value in _coerce_fields(type(self), self._values()).items():
                object.__setattr__(self, name, value)
        except _FieldError as e:
            raise self.error(e.path, e.text) from None

    def _values(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @classmethod
    def from_args(cls, args: Any, **more: Any) -> Self:
        """The plan of parsed command-line options whose dests are its field names (the
        others ignored), and `more`."""
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in vars(args).items() if k in names}, **more)

    @classmethod
    def error(cls, field: str, text: str, source: str = "") -> PlanError:
        """A PlanError naming this kind of plan, its file (if any) and the field."""
        where = f"{cls.KIND} plan" + (f" {source}" if source else "")
        return PlanError(f"{where}: field {field!r}: {text}", field, text)

    def require(self, ok: bool, field: str, expected: str) -> None:
        """A value check of `__post_init__`: PlanError naming `field` unless `ok`."""
        if not ok:
            raise self.error(field, f"expected {expected}, got {getattr(self, field)!r}")

    # ---- JSON and files
    def to_json(self) -> str:
        return json.dumps({"plan": self.KIND, "version": PLAN_VERSION, **_encode(self)},
                          indent=2)

    @classmethod
    def from_json(cls, text: str, source: str = "") -> Self:
        """The plan in `text`; PlanError naming the field (and `source`) otherwise."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise PlanError(f"{cls.KIND} plan {source}: not JSON ({e})") from None
        if not isinstance(data, dict):
            raise PlanError(f"{cls.KIND} plan {source}: expected a JSON object")
        kind, version = data.pop("plan", None), data.pop("version", None)
        if kind != cls.KIND:
            raise cls.error("plan", f"expected {cls.KIND!r}, got {kind!r}", source)
        if version != PLAN_VERSION:
            raise cls.error("version", f"expected {PLAN_VERSION}, got {version!r}", source)
        try:
            return _build(cls, data, "")
        except _FieldError as e:
            raise cls.error(e.path, e.text, source) from None
        except PlanError as e:  # a value check of __post_init__: name the file too
            if e.field is None:
                raise
            raise cls.error(e.field, e.text, source) from None

    def write(self, path: Path) -> Path:
        """The plan into `path`, readable by its owner only (mode 0600)."""
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "w") as f:
            os.fchmod(fd, 0o600)  # also when the file was there with another mode
            f.write(self.to_json() + "\n")
        return path

    @classmethod
    def read(cls, path: Path) -> Self:
        try:
            text = Path(path).read_text()
        except OSError as e:
            raise PlanError(f"{cls.KIND} plan {path}: cannot read it ({e.strerror})") from None
        return cls.from_json(text, str(path))


# ----------------------------------------------------------------------------- the codec

@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return get_type_hints(cls)


def _coerce_fields(cls: type, values: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    hints = _hints(cls)
    return {name: _coerce(hints[name], v, f"{prefix}{name}") for name, v in values.items()}


def _build(cls: type, data: dict[str, Any], prefix: str) -> Any:
    """`cls` from a JSON object: unknown and missing fields refused, each value checked."""
    fields = [f for f in dataclasses.fields(cls) if f.init]
    names = [f.name for f in fields]
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise _FieldError(prefix + unknown[0], f"unknown field (fields: {', '.join(names)})")
    missing = [f.name for f in fields if f.name not in data
               and f.default is dataclasses.MISSING
               and f.default_factory is dataclasses.MISSING]
    if missing:
        raise _FieldError(prefix + missing[0], "missing")
    return cls(**_coerce_fields(cls, data, prefix))


_EXPECTED = {bool: "true or false", int: "an integer", float: "a finite number",
             str: "a string", Path: "a file path (a string)"}


def _describe(tp: Any) -> str:
    if get_origin(tp) in (Union, types.UnionType):
        return " or ".join("null" if a is type(None) else _describe(a) for a in get_args(tp))
    if get_origin(tp) is tuple:
        return f"a list of {_describe(get_args(tp)[0])}"
    if dataclasses.is_dataclass(tp):
        return f"an object ({tp.__name__})"
    return _EXPECTED.get(tp, getattr(tp, "__name__", str(tp)))


def _coerce(tp: Any, value: Any, path: str) -> Any:
    """`value` as the annotation `tp` says, or _FieldError naming `path`."""
    origin = get_origin(tp)
    if origin in (Union, types.UnionType):
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        rest = [a for a in args if a is not type(None)]
        if len(rest) == 1 and value is not None:
            try:
                return _coerce(rest[0], value, path)
            except _FieldError as e:
                if e.path != path:  # inside a list or an object: that item's error
                    raise
    elif origin is tuple and isinstance(value, list | tuple):
        item = get_args(tp)[0]
        return tuple(_coerce(item, v, f"{path}[{i}]") for i, v in enumerate(value))
    elif dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if isinstance(value, dict):
            return _build(tp, value, f"{path}.")
    elif tp is bool and isinstance(value, bool):
        return value
    elif tp is int and isinstance(value, int) and not isinstance(value, bool):
        return value
    elif (tp is float and isinstance(value, int | float) and not isinstance(value, bool)
          and math.isfinite(value)):
        return float(value)
    elif tp is str and isinstance(value, str):
        return value
    elif tp is Path and isinstance(value, str | os.PathLike) and str(value):
        return Path(value)
    raise _FieldError(path, f"expected {_describe(tp)}, got {value!r}")


def _encode(value: Any) -> Any:
    if dataclasses.is_dataclass(value):
        return {f.name: _encode(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, tuple | list):
        return [_encode(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    return value
