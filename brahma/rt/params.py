"""The parameter server: named tunable parameters, changed atomically at tick boundaries.

This is the project's form of the thesis's External Mode parameter tuning ("update model
parameters instantly, without stopping the simulation", spec §6). `request` validates a new value
at once (from any thread) and queues it; `apply_pending(tick)`, called by the executive at a tick
boundary, makes every queued change take effect together by swapping one snapshot reference.
Readers therefore see all-old or all-new values; arrays are read-only, so nothing can be changed
in place.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Literal

import numpy as np

from brahma.errors import ConfigError

Kind = Literal["float", "int", "bool", "enum"]
Value = float | int | bool | str | np.ndarray


class ParameterError(ConfigError):
    """A parameter request was rejected; the message names the parameter and what was expected."""


@dataclass(frozen=True)
class ParamSpec:
    """What values a parameter accepts.

    kind: "float", "int", "bool" or "enum" (a str from `choices`; scalar only).
    shape: () for a scalar, e.g. (12, 36) for a gain matrix.
    range: inclusive (min, max) for float/int values, elementwise; None = unbounded.
    finite: float values must not be NaN or +-Inf.
    """

    kind: Kind = "float"
    shape: tuple[int, ...] = ()
    range: tuple[float, float] | None = None
    choices: tuple[str, ...] = ()
    finite: bool = True
    unit: str = ""
    doc: str = ""

    def __post_init__(self) -> None:
        if self.kind not in ("float", "int", "bool", "enum"):
            raise ValueError(f"kind must be float, int, bool or enum, got {self.kind!r}")
        object.__setattr__(self, "shape", tuple(int(n) for n in self.shape))
        if self.kind == "enum" and (not self.choices or self.shape != ()):
            raise ValueError("an enum parameter needs choices and shape ()")
        if self.range is not None:
            lo, hi = self.range
            if self.kind not in ("float", "int") or not lo <= hi:
                raise ValueError(f"range {self.range} needs a float/int kind and min <= max")


@dataclass(frozen=True)
class ChangeRecord:
    """One applied change: the parameter, its new version, the tick it took effect at, the value,
    and how many earlier requests in the same tick it replaced."""

    name: str
    version: int
    tick: int
    value: Value
    superseded: int = 0


class ChangeLog:
    """The applied changes, numbered from 0 in the order applied; the last `capacity` are kept
    (the run log has them all: its pump drains this), so a long run with many live writes does
    not grow. `len` is the number ever appended; `log[a:b]` and `log[i]` take those absolute
    numbers (negative: from the end), and `first` is the oldest still kept: a reader whose
    cursor is below it missed `first - cursor` changes. One thread appends; any may read."""

    def __init__(self, capacity: int = 4096) -> None:
        if capacity < 1:
            raise ValueError(f"change log capacity must be >= 1, got {capacity}")
        self._kept: deque[ChangeRecord] = deque(maxlen=capacity)
        self._count = 0
        self._lock = threading.Lock()

    @property
    def capacity(self) -> int:
        return self._kept.maxlen or 0

    @property
    def first(self) -> int:
        return self._count - len(self._kept)

    def extend(self, records: Iterable[ChangeRecord]) -> None:
        with self._lock:
            for r in records:
                self._kept.append(r)
                self._count += 1

    def __len__(self) -> int:
        return self._count

    def __iter__(self) -> Iterator[ChangeRecord]:
        with self._lock:
            return iter(list(self._kept))

    def __getitem__(self, key: int | slice) -> Any:
        with self._lock:
            first, n = self._count - len(self._kept), self._count
            if isinstance(key, slice):
                if key.step not in (None, 1):
                    raise ValueError("change log slices take no step")
                a, b, _ = key.indices(n)
                a = max(a, first)
                return [self._kept[i - first] for i in range(a, max(a, b))]
            i = key + n if key < 0 else key
            if not first <= i < n:
                raise IndexError(f"change {key} is not kept (kept: {first}..{n - 1})")
            return self._kept[i - first]

    def __eq__(self, other: object) -> bool:
        if isinstance(other, ChangeLog | list):
            return list(self) == list(other)
        return NotImplemented

    __hash__ = None  # type: ignore[assignment]


class ParamSnapshot(Mapping[str, Value]):
    """An immutable view of every parameter as of one apply (consistent across parameters).

    `versions[name]` is each parameter's version, `tick` the tick of the apply that made it
    (-1: before any apply)."""

    __slots__ = ("_data", "tick", "versions")

    def __init__(self, data: Mapping[str, Value], versions: Mapping[str, int], tick: int) -> None:
        self._data = MappingProxyType(dict(data))
        self.versions = MappingProxyType(dict(versions))
        self.tick = tick

    def __getitem__(self, name: str) -> Value:
        return self._data[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)


def _describe(spec: ParamSpec) -> str:
    what = {"float": "float", "int": "int", "bool": "bool", "enum": "one of"}[spec.kind]
    if spec.kind == "enum":
        return f"{what} {list(spec.choices)}"
    return f"{what} of shape {spec.shape}" if spec.shape else f"scalar {what}"


def validate(name: str, spec: ParamSpec, value: Any) -> Value:
    """Check `value` against `spec`; return it as stored (Python scalar or read-only array).

    Raises ParameterError naming the parameter and what was expected.
    """

    def fail(why: str) -> ParameterError:
        return ParameterError(f"parameter {name!r}: {why} (expected {_describe(spec)})")

    if spec.kind == "enum":
        if not isinstance(value, str):
            raise fail(f"got {type(value).__name__} {value!r}")
        if value not in spec.choices:
            raise fail(f"{value!r} is not a valid choice")
        return value
    if isinstance(value, str):
        raise fail(f"got str {value!r}")
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as e:
        raise fail(f"cannot be read as an array ({e})") from None
    if arr.dtype == object:
        raise fail(f"got a ragged or non-numeric value of type {type(value).__name__}")
    if arr.shape != spec.shape:
        raise fail(f"got shape {arr.shape}")
    dk = arr.dtype.kind
    if spec.kind == "bool":
        if dk != "b":
            raise fail(f"got dtype {arr.dtype}")
        arr = arr.astype(bool)
    elif spec.kind == "int":
        if dk not in "iu":
            raise fail(f"got dtype {arr.dtype}")
        if dk == "u" and arr.size and int(arr.max()) > np.iinfo(np.int64).max:
            raise fail(f"value {int(arr.max())} does not fit in int64")
        arr = arr.astype(np.int64)
    else:
        if dk not in "iuf":
            raise fail(f"got dtype {arr.dtype}")
        arr = arr.astype(np.float64)
        if spec.finite and not np.all(np.isfinite(arr)):
            bad = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0]) if arr.ndim else ()
            raise fail(f"value {arr[bad]} at index {bad} is not finite (NaN/Inf not allowed)")
    if spec.range is not None:
        lo, hi = spec.range
        out = ~((arr >= lo) & (arr <= hi))  # a NaN is outside every range
        if np.any(out):
            bad = tuple(int(i) for i in np.argwhere(out)[0]) if arr.ndim else ()
            raise fail(f"value {arr[bad]} at index {bad} is outside the range [{lo}, {hi}]")
    if spec.shape == ():
        return arr.item()
    arr = arr.copy()
    arr.flags.writeable = False
    return arr


Listener = Callable[[ChangeRecord], None]


class ParamServer:
    """Named parameters with specs, versions and a change log.

    Any thread may `request`; one thread (the executive's boundary) calls `apply_pending`.
    `listener(record)`, if given, is called for every applied change (e.g. the run log).
    """

    def __init__(self, listener: Listener | None = None) -> None:
        self._specs: dict[str, ParamSpec] = {}
        self._snap = ParamSnapshot(data={}, versions={}, tick=-1)
        self._pending: dict[str, tuple[Value, int]] = {}  # name -> (value, superseded)
        self._lock = threading.Lock()
        self._listener = listener
        self.change_log = ChangeLog()

    def declare(self, name: str, spec: ParamSpec, initial: Any) -> None:
        """Add a parameter with its initial value (version 0)."""
        if not name:
            raise ValueError("a parameter needs a non-empty name")
        with self._lock:
            if name in self._specs:
                raise ValueError(f"parameter {name!r} is already declared")
            value = validate(name, spec, initial)
            self._specs[name] = spec
            old = self._snap
            self._snap = ParamSnapshot(data={**old, name: value},
                                       versions={**old.versions, name: 0}, tick=old.tick)

    def spec(self, name: str) -> ParamSpec:
        return self._spec(name)

    def _spec(self, name: str) -> ParamSpec:
        try:
            return self._specs[name]
        except KeyError:
            raise ParameterError(f"no parameter named {name!r}; known: "
                                 f"{sorted(self._specs)}") from None

    def names(self) -> list[str]:
        return list(self._specs)

    def request(self, name: str, value: Any) -> None:
        """Validate `value` now (raises ParameterError) and queue it for the next tick boundary.
        A later request for the same parameter before that boundary replaces this one."""
        self.request_all({name: value})

    def request_all(self, values: Mapping[str, Any]) -> None:
        """Validate every value, then queue them together: they take effect at the same tick.
        If any is invalid, none is queued."""
        stored = {name: validate(name, self._spec(name), v) for name, v in values.items()}
        with self._lock:
            for name, v in stored.items():
                prev = self._pending.get(name)
                self._pending[name] = (v, 0 if prev is None else prev[1] + 1)

    def pending(self) -> int:
        """Number of parameters with a queued change."""
        return len(self._pending)

    def apply_pending(self, tick: int) -> tuple[ChangeRecord, ...]:
        """Make every queued change take effect at once, as of `tick`; returns the changes."""
        if not self._pending:  # fast path, no lock: the executive calls this every tick
            return ()
        with self._lock:
            pending, self._pending = self._pending, {}
            old = self._snap
            values, versions = dict(old), dict(old.versions)
            records = []
            for name, (value, superseded) in pending.items():
                values[name] = value
                versions[name] += 1
                records.append(ChangeRecord(name, versions[name], tick, value, superseded))
            self._snap = ParamSnapshot(data=values, versions=versions, tick=tick)
        self.change_log.extend(records)
        if self._listener is not None:
            for r in records:
                self._listener(r)
        return tuple(records)

    def snapshot(self) -> ParamSnapshot:
        """All parameters as of the last apply. Take one per step in multi-task mode."""
        return self._snap

    def get(self, name: str) -> Value:
        """The current value of one parameter."""
        snap = self._snap
        if name not in snap:
            self._spec(name)
        return snap[name]

    def version(self, name: str) -> int:
        snap = self._snap
        if name not in snap.versions:
            self._spec(name)
        return snap.versions[name]
