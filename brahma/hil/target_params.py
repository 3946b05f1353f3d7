"""The target's tunable parameters (the parameter server's entries) and the `--params` file.

Parameters (changed live, applied at a tick boundary, every change logged):
    K                    float (m, 3m)  servo gain, u = K [x; z] (Eq. 4.7)
    reference.kind       enum           step | pulse | sine | zero (`brahma.hil.scenario`)
    reference.amplitude  float (m,)     rad, per joint (default Eq. 4.17)
    reference.t0         float          s, start of the step, pulse train or sine
    reference.period     float          s, pulse period
    reference.duty       float          fraction of the pulse period that is on
    reference.omega      float          rad/s, angular frequency of the half-wave sine
    output.enable        bool           False: DAC at 0 V and the servo held in reset

Parameter file (TOML, or JSON by the .json suffix): initial values, and timed changes.
    [reference]                 # nested tables name the dotted parameters
    kind = "pulse"
    period = 2.0
    K = "gain.npz"              # K may be a path (relative to the file) to a .npz with array K,
                                # e.g. written by `brahma design`
    [[schedule]]                # each entry: t (s) and the values that change then; they take
    t = 3.0                     # effect together at the first tick boundary at or after t
    reference.kind = "sine"
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from brahma.blocks.reference import reference_param_specs
from brahma.blocks.servo import servo_param_specs
from brahma.errors import ConfigError
from brahma.files import read_npz
from brahma.hil.scenario import Scenario, step_amplitudes
from brahma.rt.params import ParamServer, ParamSpec, validate


def param_specs(m: int) -> dict[str, ParamSpec]:
    """The parameter specs of an m-joint target: its servo's and its reference's blocks'."""
    return {**servo_param_specs(m), **reference_param_specs(m)}


def default_values(scenario: Scenario, joint_names: tuple[str, ...],
                   K: np.ndarray) -> dict[str, Any]:
    amp = (step_amplitudes(joint_names) if scenario.amplitude is None
           else np.asarray(scenario.amplitude, dtype=float))
    return {"K": K, "reference.kind": scenario.reference, "reference.amplitude": amp,
            "reference.t0": scenario.t0, "reference.period": scenario.period,
            "reference.duty": scenario.duty, "reference.omega": scenario.omega,
            "output.enable": True}


@dataclass(frozen=True)
class ParamsFile:
    """A parsed parameter file: initial values and (time s, values) changes, both validated."""

    initial: dict[str, Any]
    schedule: tuple[tuple[float, dict[str, Any]], ...]


def _flatten(table: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(_flatten(value, name + "."))
        else:
            out[name] = value
    return out


def _resolve(name: str, value: Any, base: Path, specs: Mapping[str, ParamSpec],
             where: str) -> Any:
    if name not in specs:
        raise ConfigError(f"{where}: unknown parameter {name!r}; known: {', '.join(specs)}")
    if name == "K" and isinstance(value, str):
        path = (base / value) if not Path(value).is_absolute() else Path(value)
        try:
            arrays = read_npz(path, "K file")
        except ConfigError as exc:
            raise ConfigError(f"{where}: cannot read K: {exc}") from None
        if "K" not in arrays:
            raise ConfigError(f"{where}: {path} has no array 'K' "
                              f"(arrays: {', '.join(arrays)})")
        value = arrays["K"]
    return validate(name, specs[name], value)


def load_params_file(path: str | Path, specs: Mapping[str, ParamSpec]) -> ParamsFile:
    """Read and validate a parameter file (format in the module docstring)."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except OSError as exc:
        raise ConfigError(f"parameter file {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"parameter file {path}: not valid "
                          f"{'JSON' if path.suffix == '.json' else 'TOML'} (not UTF-8: {exc})"
                          ) from None
    try:
        data = json.loads(text) if path.suffix == ".json" else tomllib.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"parameter file {path}: not valid "
                          f"{'JSON' if path.suffix == '.json' else 'TOML'}: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"parameter file {path}: expected a table at the top level")
    raw_schedule = data.pop("schedule", [])
    if not isinstance(raw_schedule, list):
        raise ConfigError(f"parameter file {path}: 'schedule' must be an array of tables")
    base = path.parent
    initial = {n: _resolve(n, v, base, specs, f"parameter file {path}")
               for n, v in _flatten(data).items()}
    schedule = []
    for i, entry in enumerate(raw_schedule):
        where = f"parameter file {path}, schedule[{i}]"
        if not isinstance(entry, dict) or "t" not in entry:
            raise ConfigError(f"{where}: expected a table with a time t (s) and values")
        entry = dict(entry)
        t = entry.pop("t")
        if isinstance(t, bool) or not isinstance(t, int | float) or not (
                math.isfinite(t) and t >= 0):
            raise ConfigError(f"{where}: t must be a time >= 0 in s, got {t!r}")
        values = {n: _resolve(n, v, base, specs, where) for n, v in _flatten(entry).items()}
        if not values:
            raise ConfigError(f"{where}: no parameter values")
        schedule.append((float(t), values))
    schedule.sort(key=lambda e: e[0])
    return ParamsFile(initial=initial, schedule=tuple(schedule))


class ParamSchedule:
    """A boundary hook that requests timed changes one tick early, so that the parameter
    server (whose apply runs first at each boundary) applies them at their own tick."""

    def __init__(self, server: ParamServer, schedule: tuple[tuple[float, dict[str, Any]], ...],
                 base_rate_hz: float) -> None:
        self._server = server
        self._items = [(math.ceil(t * base_rate_hz - 1e-9), v) for t, v in schedule]
        self._next = 0

    @property
    def ticks(self) -> list[int]:
        """The tick each change takes effect at (at the latest: skipped ticks delay it)."""
        return [k for k, _ in self._items]

    def prime(self) -> None:
        """Request the changes due at tick 0 (before the run: applied at its first boundary)."""
        self(-1)

    def __call__(self, tick: int) -> None:
        items, i = self._items, self._next
        while i < len(items) and items[i][0] - 1 <= tick:
            self._server.request_all(items[i][1])
            i += 1
        self._next = i
