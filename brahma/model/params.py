"""The hand's parameters: one TOML file (SI units, a source for every value), loaded into an
immutable `HandModel` and validated at the edge."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from brahma.errors import ConfigError
from brahma.files import read_toml
from brahma.model.choices import FINGERS

DEFAULT_PARAMS = Path(__file__).parent / "data" / "brahma_hand.toml"
JOINTS = ("theta3", "theta4", "theta5", "theta6")
LINKS = ("abduction", "proximal", "middle", "distal")  # moved by theta3..theta6 (Eq. 2.2-2.5)
SCHEMA_VERSION = 1


def _frozen(a: Any) -> np.ndarray:
    arr = np.array(a, dtype=float)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class Link:
    """A rigid link in its own frame (x along the link, z the joint axis)."""

    length: float  # m (0 for the abduction block)
    mass: float  # kg
    com: np.ndarray  # (3,) m, in the link frame
    inertia: np.ndarray  # (3, 3) kg*m^2, about the centre of mass, in the link frame


@dataclass(frozen=True)
class Joint:
    name: str  # e.g. "IV_theta5"
    lower: float  # rad
    upper: float  # rad
    damping: float  # N*m*s/rad, beta of Eq. 3.1


@dataclass(frozen=True)
class Finger:
    """One finger: palm placement (Eq. 2.5-2.6), joints theta3..theta6 and the links they move."""

    id: str  # "I" .. "V"
    label: str  # "little", ..., "thumb"
    dA: float  # m, MCP offset along z0
    aA: float  # m, MCP offset along x0
    phi_m: float  # rad, fixed metacarpal angle added to theta3
    phi_p: float  # rad, fixed thumb rotation about x3 (0 for I-IV)
    joints: tuple[Joint, Joint, Joint, Joint]
    links: tuple[Link, Link, Link, Link]

    @property
    def lengths(self) -> tuple[float, float, float]:
        """(aB, aC, aD): proximal, middle and distal lengths."""
        return (self.links[1].length, self.links[2].length, self.links[3].length)


@dataclass(frozen=True)
class Motor:
    resistance: float  # ohm, Ra
    inductance: float  # H, L
    torque_constant: float  # N*m/A, Km
    back_emf_constant: float  # V*s/rad, Kb
    rotor_inertia: float  # kg*m^2
    viscous_friction: float  # N*m*s/rad, at the motor shaft
    voltage_limit: float  # V


@dataclass(frozen=True)
class Gearhead:
    ratio: float  # eta, motor turns per joint turn
    efficiency: float
    inertia: float  # kg*m^2, at the motor shaft
    backlash: float  # rad, at the output


@dataclass(frozen=True)
class Encoder:
    counts_per_turn: int  # lines per motor turn (CPT)
    quadrature: int  # decoding factor

    @property
    def counts_per_motor_turn(self) -> int:
        return self.counts_per_turn * self.quadrature


@dataclass(frozen=True)
class Coupling:
    stiffness: float  # N*m/rad, Kc (Fig. 5.21), at the joint
    damping: float  # N*m*s/rad, Bc


@dataclass(frozen=True)
class Actuator:
    """The drive of every joint: motor, gearhead, encoder and coupling (spec §3)."""

    motor: Motor
    gearhead: Gearhead
    encoder: Encoder
    coupling: Coupling


@dataclass(frozen=True)
class HandModel:
    """The whole hand, immutable. Per-run state never lives here."""

    fingers: dict[str, Finger]
    actuator: Actuator
    gravity: float  # m/s^2
    postures: dict[str, np.ndarray]  # unit gravity direction in the palm frame
    default_posture: str
    sources: dict[str, str]
    path: Path

    @property
    def joint_names(self) -> list[str]:
        return [j.name for f in self.fingers.values() for j in f.joints]

    def gravity_vector(self, posture: str | None = None) -> np.ndarray:
        """Gravity (m/s^2) in the palm frame for a named posture."""
        name = posture or self.default_posture
        if name not in self.postures:
            raise ConfigError(f"unknown posture {name!r}; expected one of {sorted(self.postures)}")
        return self.gravity * self.postures[name]


class _Reader:
    """Walks the TOML tree, checking keys and turning `{value, source}` leaves into numbers."""

    def __init__(self, sources: dict[str, str]) -> None:
        self.sources = sources

    @staticmethod
    def keys(table: Any, where: str, required: set[str], optional: set[str] = frozenset()) -> None:
        if not isinstance(table, dict):
            raise ConfigError(f"{where}: expected a table, got {type(table).__name__}")
        missing = required - table.keys()
        unknown = table.keys() - required - optional
        if missing:
            raise ConfigError(f"{where}: missing key(s) {sorted(missing)}")
        if unknown:
            raise ConfigError(f"{where}: unknown key(s) {sorted(unknown)}; "
                              f"expected {sorted(required | optional)}")

    def leaf(self, table: dict, key: str, where: str) -> Any:
        path = f"{where}.{key}"
        item = table[key]
        if not isinstance(item, dict):
            raise ConfigError(f"{path}: expected {{ value = ..., source = ... }}, got {item!r}")
        self.keys(item, path, {"value", "source"})
        if item["source"] not in self.sources:
            raise ConfigError(f"{path}: source {item['source']!r} is not defined in [sources]")
        return item["value"]

    def number(self, table: dict, key: str, where: str, *, positive: bool = False,
               nonnegative: bool = False, integer: bool = False) -> float:
        path = f"{where}.{key}"
        v = self.leaf(table, key, where)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f"{path}: expected a number, got {v!r}")
        if integer and not isinstance(v, int):
            raise ConfigError(f"{path}: expected an integer, got {v!r}")
        if not np.isfinite(v):
            raise ConfigError(f"{path}: expected a finite number, got {v!r}")
        if positive and v <= 0:
            raise ConfigError(f"{path}: expected a positive value, got {v!r}")
        if nonnegative and v < 0:
            raise ConfigError(f"{path}: expected a non-negative value, got {v!r}")
        return int(v) if integer else float(v)

    def vector(self, table: dict, key: str, where: str, n: int) -> np.ndarray:
        path = f"{where}.{key}"
        v = self.leaf(table, key, where)
        if (not isinstance(v, list) or len(v) != n
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)):
            raise ConfigError(f"{path}: expected a list of {n} numbers, got {v!r}")
        arr = np.array(v, dtype=float)
        if not np.all(np.isfinite(arr)):
            raise ConfigError(f"{path}: expected finite numbers, got {v!r}")
        return arr


def _inertia(r: _Reader, table: dict, where: str) -> np.ndarray:
    ixx, iyy, izz, ixy, ixz, iyz = r.vector(table, "inertia", where, 6)
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    eig = np.linalg.eigvalsh(inertia)
    if eig[0] <= 0:
        raise ConfigError(f"{where}.inertia: expected a positive-definite inertia, "
                          f"got principal moments {eig.tolist()}")
    if eig[2] > eig[0] + eig[1] * (1 + 1e-9):
        raise ConfigError(f"{where}.inertia: principal moments {eig.tolist()} violate the "
                          "triangle inequality (no rigid body has them)")
    return inertia


def _link(r: _Reader, table: dict, where: str, has_length: bool) -> Link:
    fields = {"mass", "com", "inertia"} | ({"length"} if has_length else set())
    r.keys(table, where, fields)
    length = r.number(table, "length", where, positive=True) if has_length else 0.0
    return Link(length=length, mass=r.number(table, "mass", where, positive=True),
                com=_frozen(r.vector(table, "com", where, 3)),
                inertia=_frozen(_inertia(r, table, where)))


def _joint(r: _Reader, table: dict, where: str, name: str) -> Joint:
    r.keys(table, where, {"lower", "upper", "damping"})
    lower = r.number(table, "lower", where)
    upper = r.number(table, "upper", where)
    if not lower < upper:
        raise ConfigError(f"{where}: expected lower < upper, got lower={lower}, upper={upper}")
    return Joint(name=name, lower=lower, upper=upper,
                 damping=r.number(table, "damping", where, nonnegative=True))


def _finger(r: _Reader, fid: str, table: dict) -> Finger:
    where = f"fingers.{fid}"
    r.keys(table, where, {"label", "dA", "aA", "phi_m", "phi_p", "joints", "links"})
    if not isinstance(table["label"], str):
        raise ConfigError(f"{where}.label: expected a string")
    r.keys(table["joints"], f"{where}.joints", set(JOINTS))
    r.keys(table["links"], f"{where}.links", set(LINKS))
    joints = tuple(_joint(r, table["joints"][j], f"{where}.joints.{j}", f"{fid}_{j}")
                   for j in JOINTS)
    links = tuple(_link(r, table["links"][k], f"{where}.links.{k}", k != "abduction")
                  for k in LINKS)
    return Finger(id=fid, label=table["label"], dA=r.number(table, "dA", where),
                  aA=r.number(table, "aA", where), phi_m=r.number(table, "phi_m", where),
                  phi_p=r.number(table, "phi_p", where), joints=joints, links=links)


def _actuator(r: _Reader, table: dict) -> Actuator:
    w = "actuator"
    r.keys(table, w, {"motor", "gearhead", "encoder", "coupling"})
    m, g, e, c = table["motor"], table["gearhead"], table["encoder"], table["coupling"]
    motor_keys = {"resistance", "inductance", "torque_constant", "back_emf_constant",
                  "rotor_inertia", "viscous_friction", "voltage_limit"}
    r.keys(m, f"{w}.motor", motor_keys)
    r.keys(g, f"{w}.gearhead", {"ratio", "efficiency", "inertia", "backlash"})
    r.keys(e, f"{w}.encoder", {"counts_per_turn", "quadrature"})
    r.keys(c, f"{w}.coupling", {"stiffness", "damping"})
    motor = Motor(**{k: r.number(m, k, f"{w}.motor", positive=k != "viscous_friction",
                                 nonnegative=True) for k in sorted(motor_keys)})
    eff = r.number(g, "efficiency", f"{w}.gearhead", positive=True)
    if eff > 1:
        raise ConfigError(f"{w}.gearhead.efficiency: expected a value in (0, 1], got {eff}")
    gear = Gearhead(ratio=r.number(g, "ratio", f"{w}.gearhead", positive=True), efficiency=eff,
                    inertia=r.number(g, "inertia", f"{w}.gearhead", nonnegative=True),
                    backlash=r.number(g, "backlash", f"{w}.gearhead", nonnegative=True))
    enc = Encoder(counts_per_turn=int(r.number(e, "counts_per_turn", f"{w}.encoder",
                                               positive=True, integer=True)),
                  quadrature=int(r.number(e, "quadrature", f"{w}.encoder",
                                          positive=True, integer=True)))
    coup = Coupling(stiffness=r.number(c, "stiffness", f"{w}.coupling", positive=True),
                    damping=r.number(c, "damping", f"{w}.coupling", nonnegative=True))
    return Actuator(motor=motor, gearhead=gear, encoder=enc, coupling=coup)


def parse_hand(data: dict, path: Path = DEFAULT_PARAMS) -> HandModel:
    """Validate a parsed parameter tree and build the `HandModel`."""
    _Reader.keys(data, "parameter file",
                 {"schema_version", "sources", "environment", "actuator", "fingers"})
    if type(data["schema_version"]) is not int or data["schema_version"] != SCHEMA_VERSION:
        raise ConfigError(f"schema_version: expected {SCHEMA_VERSION}, "
                          f"got {data['schema_version']!r}")
    sources = data["sources"]
    if not isinstance(sources, dict) or not all(isinstance(v, str) for v in sources.values()):
        raise ConfigError("sources: expected a table of KEY = \"description\" strings")
    r = _Reader(sources)
    env = data["environment"]
    r.keys(env, "environment", {"gravity", "default_posture", "postures"})
    postures = {}
    r.keys(env["postures"], "environment.postures", set(), set(env["postures"]))
    for name in env["postures"]:
        d = r.vector(env["postures"], name, "environment.postures", 3)
        if abs(np.linalg.norm(d) - 1.0) > 1e-9:
            raise ConfigError(f"environment.postures.{name}: expected a unit vector, got {d}")
        postures[name] = _frozen(d)
    default_posture = env["default_posture"]
    if default_posture not in postures:
        raise ConfigError(f"environment.default_posture: {default_posture!r} is not one of "
                          f"{sorted(postures)}")
    r.keys(data["fingers"], "fingers", set(FINGERS))
    fingers = {fid: _finger(r, fid, data["fingers"][fid]) for fid in FINGERS}
    for fid in FINGERS[:4]:
        if fingers[fid].phi_p != 0.0:
            raise ConfigError(f"fingers.{fid}.phi_p: expected 0 (only the thumb has phi_p, "
                              f"Table 2.1), got {fingers[fid].phi_p}")
    return HandModel(fingers=fingers, actuator=_actuator(r, data["actuator"]),
                     gravity=r.number(env, "gravity", "environment", positive=True),
                     postures=postures, default_posture=default_posture,
                     sources=dict(sources), path=Path(path))


def load_hand(path: str | Path | None = None) -> HandModel:
    """Load and validate a hand parameter file (default: the bundled BRAHMA hand)."""
    p = Path(path) if path is not None else DEFAULT_PARAMS
    return parse_hand(read_toml(p, "parameter file"), p)
