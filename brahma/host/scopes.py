"""The dashboard's plots (`Scope`) and its default ones, without `brahma.host.dashboard`'s imports
(Starlette, uvicorn, the External Mode client); that module re-exports them, and `brahma
dashboard --help` lists the defaults."""

from __future__ import annotations

from dataclasses import dataclass

from brahma.errors import ConfigError


@dataclass(frozen=True)
class Scope:
    """One plot: a title, the signals drawn on it, the unit of its axis."""

    title: str
    signals: tuple[str, ...]
    unit: str = ""

    @classmethod
    def parse(cls, text: str) -> Scope:
        """"TITLE:SIG1,SIG2[:UNIT]" (the `--scope` option)."""
        parts = text.split(":")
        if len(parts) not in (2, 3) or not parts[0] or not parts[1]:
            raise ConfigError(f"scope {text!r}: expected TITLE:SIGNAL[,SIGNAL...][:UNIT]")
        return cls(parts[0], tuple(s for s in parts[1].split(",") if s),
                   parts[2] if len(parts) == 3 else "")


# the signal names of the demo target and of `brahma target`; those a target lacks are left out
DEFAULT_SCOPES = (Scope("reference and response", ("reference", "position", "joint_angle"),
                        "rad"),
                  Scope("error", ("error",), "rad"), Scope("voltage", ("voltage",), "V"),
                  Scope("torque", ("torque", "motor_torque"), "N m"))
