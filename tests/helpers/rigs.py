"""Rig files for tests of something other than the safety monitor (the watchdog, a stale device
stream, a stalled target): a bundled rig with the monitor's limits opened wide, written to a
temporary file. On a loaded machine a free-running rig that a test stalls, or whose node it
kills, can overshoot its joints' ranges; the monitor rightly stops that run, which is not what
those tests look at (tests/reliability/test_faults_safety.py and test_safety_rig.py do)."""

from __future__ import annotations

import tomllib
from pathlib import Path

from brahma.hil.rig import RIGS_DIR, Rig, load_rig

WIDE_SAFETY = {"margin_rad": 100.0, "tracking_error_max_rad": 100.0,
               "motor_angle_max_rad": 1e6, "frozen_periods": 1_000_000}


def _toml(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return repr(value)


def rig_with_wide_safety(name: str, folder: Path) -> Rig:
    """The bundled rig `name` with WIDE_SAFETY, as a rig file in `folder`."""
    data = tomllib.loads((RIGS_DIR / f"{name}.toml").read_text())
    data["safety"] = dict(WIDE_SAFETY)
    lines: list[str] = []
    tables = {k: v for k, v in data.items() if isinstance(v, dict)}
    arrays = {k: v for k, v in data.items() if isinstance(v, list) and v and
              isinstance(v[0], dict)}
    for k, v in data.items():
        if k not in tables and k not in arrays:
            lines.append(f"{k} = {_toml(v)}")
    for k, v in tables.items():
        plain = {a: b for a, b in v.items() if not isinstance(b, dict)}
        lines.append(f"\n[{k}]")
        lines += [f"{a} = {_toml(b)}" for a, b in plain.items()]
        for sub, t in v.items():
            if isinstance(t, dict):
                lines.append(f"\n[{k}.{sub}]")
                lines += [f"{a} = {_toml(b)}" for a, b in t.items()]
    for k, items in arrays.items():
        for item in items:
            lines.append(f"\n[[{k}]]")
            lines += [f"{a} = {_toml(b)}" for a, b in item.items()]
    path = Path(folder) / f"{name}.toml"
    path.write_text("\n".join(lines) + "\n")
    rig = load_rig(path)
    assert rig.name == name and rig.safety["margin"] == 100.0
    return rig
