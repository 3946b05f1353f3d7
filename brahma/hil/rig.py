"""The rig configuration (TOML): which node provides each subsystem, and whether it is simulated
or physical (thesis Fig. 1.1, §0 configurations), the rates and the link endpoints.

    rig = load_rig("hybrid")              # a bundled rig, or a path to a .toml file
    rig.provider("IV_theta5")             # -> "device_IV_theta5"
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from brahma.errors import ConfigError
from brahma.files import read_toml
from brahma.hil.defaults import (
    CONTROLLER_ID,
    DEVICE_ID_BASE,
    HALT_PERIODS,
    TARGET_ID,
    WATCHDOG_PERIODS,
)
from brahma.hil.rig_blocks import BlockEntry, parse_blocks
from brahma.model.params import FINGERS, JOINTS
from brahma.model.urdf import select_fingers

RIGS_DIR = Path(__file__).parent / "rigs"
# what serves a joint's DAC and encoder channel (ros2_control's hardware plugin, chosen here)
SIMULATED = "ip_quadrature"
INTERFACES = {SIMULATED: "simulated IP220 + IP-Quadrature boards in the target",
              "device_link": "a device node over the rig link (brahma device)",
              "canopen": "a CiA 402 drive over CANopen"}
PLANNED = ("canopen",)  # named, refused until its backend exists
SCHEMA_VERSION = 1
ROLES = ("target", "controller", "device", "host")
_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*")
_ENDPOINT = re.compile(r"tcp/(127\.\d{1,3}\.\d{1,3}\.\d{1,3}|\[::1\]|localhost|[A-Za-z0-9.-]+)"
                       r":(\d{1,5}|auto)")


@dataclass(frozen=True)
class Node:
    name: str
    role: str  # target | controller | device | host
    endpoint: str  # "tcp/127.0.0.1:PORT", or "tcp/127.0.0.1:auto" (a free port at launch)


@dataclass(frozen=True)
class Rig:
    """A validated rig: nodes, subsystem providers, rates, link budget."""

    name: str
    description: str
    fingers: tuple[str, ...]
    coupling: str  # plant coupling: rigid | flexible
    base_hz: int
    plant_divisor: int
    controller_divisor: int
    controller: str  # node name that runs the controller ("target": inside the target)
    actuators: dict[str, str]  # joint name -> node name providing its actuator + sensor
    nodes: dict[str, Node]
    watchdog_periods: int  # controller periods without a command before the safe state
    loss_threshold: float  # fraction of commands lost (over a window) before the safe state
    path: Path | None
    interfaces: dict[str, str] = field(default_factory=dict)  # joint -> its channel's interface
    halt_periods: int = HALT_PERIODS  # stop policy: more periods without a command, the run ends
    blocks: tuple[BlockEntry, ...] = ()  # blocks the rig adds to the target's diagram
    safety: Mapping[str, float | int] = field(default_factory=dict)  # SafetyLimits options

    @property
    def joint_names(self) -> list[str]:
        return [f"{f}_{j}" for f in self.fingers for j in JOINTS]

    @property
    def controller_period(self) -> float:
        return self.controller_divisor / self.base_hz

    def provider(self, joint: str) -> str:
        return self.actuators[joint]

    def physical_joints(self) -> list[str]:
        """Joints whose actuator is a device node (a physical motor or its stand-in)."""
        return [j for j, n in self.actuators.items() if self.nodes[n].role == "device"]

    def nodes_of(self, role: str) -> list[Node]:
        return [n for n in self.nodes.values() if n.role == role]


def _keys(table: Any, where: str, required: set[str], optional: set[str] = frozenset()) -> None:
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: expected a table, got {type(table).__name__}")
    missing, unknown = required - table.keys(), table.keys() - required - optional
    if missing:
        raise ConfigError(f"{where}: missing key(s) {sorted(missing)}")
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {sorted(unknown)}; "
                          f"expected {sorted(required | optional)}")


def _int(value: Any, where: str, lo: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < lo:
        raise ConfigError(f"{where}: expected an integer >= {lo}, got {value!r}")
    return value


def _rates(table: dict) -> tuple[int, int, int]:
    _keys(table, "rates", {"base_hz", "plant_hz", "controller_hz"})
    base = _int(table["base_hz"], "rates.base_hz")
    divisors = []
    for key in ("plant_hz", "controller_hz"):
        hz = table[key]
        if isinstance(hz, bool) or not isinstance(hz, (int, float)) or not hz > 0:
            raise ConfigError(f"rates.{key}: expected a positive rate in Hz, got {hz!r}")
        div = base / hz
        if abs(div - round(div)) > 1e-9 or round(div) < 1:
            raise ConfigError(f"rates.{key}: {hz} Hz is not the base rate {base} Hz divided by "
                              f"an integer (base/{key} = {div:g})")
        divisors.append(round(div))
    return base, divisors[0], divisors[1]


def _nodes(table: dict) -> dict[str, Node]:
    if not isinstance(table, dict) or not table:
        raise ConfigError("nodes: expected at least one [nodes.NAME] table")
    nodes = {}
    endpoints: dict[str, str] = {}
    for name, spec in table.items():
        where = f"nodes.{name}"
        if not _NAME.fullmatch(name):
            raise ConfigError(f"{where}: a node name is a letter then letters, digits or _")
        _keys(spec, where, {"role", "endpoint"})
        if spec["role"] not in ROLES:
            raise ConfigError(f"{where}.role: expected one of {ROLES}, got {spec['role']!r}")
        ep = spec["endpoint"]
        if not isinstance(ep, str) or not _ENDPOINT.fullmatch(ep):
            raise ConfigError(f"{where}.endpoint: expected 'tcp/HOST:PORT' or 'tcp/HOST:auto', "
                              f"got {ep!r}")
        port = ep.rsplit(":", 1)[1]
        if port != "auto" and not 0 < int(port) < 65536:
            raise ConfigError(f"{where}.endpoint: port {port} out of range 1..65535")
        if port != "auto" and ep in endpoints:
            raise ConfigError(f"{where}.endpoint: {ep} is already used by node "
                              f"{endpoints[ep]!r}")
        endpoints[ep] = name
        nodes[name] = Node(name=name, role=spec["role"], endpoint=ep)
    targets = [n for n in nodes.values() if n.role == "target"]
    if len(targets) != 1:
        raise ConfigError(f"nodes: expected exactly one node with role 'target', "
                          f"got {len(targets)}")
    return nodes


def _actuators(entries: Any, joints: list[str], nodes: dict[str, Node],
               target: str) -> tuple[dict[str, str], dict[str, str]]:
    """Every joint's actuator is simulated in the target (interface "ip_quadrature") unless an
    [[actuators]] entry says which device node provides it and through which interface
    (`INTERFACES`; default "device_link"; a device node may drive several channels, like a
    multi-axis drive). A joint wired twice is an error. Returns joint -> node, -> interface."""
    wiring = dict.fromkeys(joints, target)
    interfaces = dict.fromkeys(joints, SIMULATED)
    wired_by: dict[str, int] = {}
    if not isinstance(entries, list):
        raise ConfigError("actuators: expected a list of [[actuators]] tables")
    for i, entry in enumerate(entries):
        where = f"actuators[{i}]"
        _keys(entry, where, {"joint", "node"}, {"interface"})
        interface = entry.get("interface", "device_link")
        if interface not in INTERFACES or interface == SIMULATED:
            raise ConfigError(f"{where}.interface: expected one of "
                              f"{sorted(set(INTERFACES) - {SIMULATED})}, got {interface!r}")
        if interface in PLANNED:
            raise ConfigError(f"{where}.interface: {interface!r} ({INTERFACES[interface]}) is "
                              "not available yet; use 'device_link'")
        joint, node = entry["joint"], entry["node"]
        for key, value in (("joint", joint), ("node", node)):
            if not isinstance(value, str):
                raise ConfigError(f"{where}.{key}: expected a name (string), got {value!r}")
        if joint not in wiring:
            raise ConfigError(f"{where}.joint: {joint!r} is not a joint of this rig's fingers "
                              f"(expected one of {joints})")
        if node not in nodes:
            raise ConfigError(f"{where}.node: unknown node {node!r}; nodes are {sorted(nodes)}")
        if nodes[node].role != "device":
            raise ConfigError(f"{where}.node: {node!r} has role {nodes[node].role!r}; "
                              "an actuator is provided by a node with role 'device'")
        if joint in wired_by:
            raise ConfigError(f"{where}: joint {joint} is wired twice (also in "
                              f"actuators[{wired_by[joint]}])")
        wired_by[joint] = i
        wiring[joint] = node
        interfaces[joint] = interface
    return wiring, interfaces


def parse_rig(data: dict, path: Path | None = None) -> Rig:
    """Validate a parsed rig tree."""
    _keys(data, "rig file", {"schema_version", "name", "plant", "rates", "controller", "nodes"},
          {"description", "actuators", "link", "blocks", "safety"})
    if type(data["schema_version"]) is not int or data["schema_version"] != SCHEMA_VERSION:
        raise ConfigError(f"schema_version: expected {SCHEMA_VERSION}, "
                          f"got {data['schema_version']!r}")
    name = data["name"]
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise ConfigError(f"name: expected an identifier, got {name!r}")
    plant = data["plant"]
    _keys(plant, "plant", {"fingers"}, {"coupling"})
    if not isinstance(plant["fingers"], list):
        raise ConfigError(f"plant.fingers: expected a list like ['III', 'IV', 'V'] "
                          f"(of {FINGERS}), got {plant['fingers']!r}")
    fingers = select_fingers(plant["fingers"])
    coupling = plant.get("coupling", "flexible")
    if coupling not in ("rigid", "flexible"):
        raise ConfigError(f"plant.coupling: expected 'rigid' or 'flexible', got {coupling!r}")
    base, plant_div, ctrl_div = _rates(data["rates"])
    if plant_div != 1:
        raise ConfigError("rates.plant_hz: the plant runs at the base rate (plant_hz = base_hz)")
    nodes = _nodes(data["nodes"])
    target = next(n.name for n in nodes.values() if n.role == "target")
    ctrl = data["controller"]
    _keys(ctrl, "controller", {"node"})
    if not isinstance(ctrl["node"], str):
        raise ConfigError(f"controller.node: expected a node name, got {ctrl['node']!r}")
    if ctrl["node"] not in nodes:
        raise ConfigError(f"controller.node: unknown node {ctrl['node']!r}; "
                          f"nodes are {sorted(nodes)}")
    if nodes[ctrl["node"]].role not in ("target", "controller"):
        raise ConfigError(f"controller.node: {ctrl['node']!r} has role "
                          f"{nodes[ctrl['node']].role!r}; expected 'target' or 'controller'")
    joints = [f"{f}_{j}" for f in fingers for j in JOINTS]
    actuators, interfaces = _actuators(data.get("actuators", []), joints, nodes, target)
    unused = [n.name for n in nodes.values()
              if n.role == "device" and n.name not in actuators.values()]
    if unused:
        raise ConfigError(f"nodes: device node(s) {unused} provide no actuator "
                          "(add an [[actuators]] entry or remove the node)")
    link = data.get("link", {})
    _keys(link, "link", set(), {"watchdog_periods", "halt_periods", "loss_threshold"})
    watchdog = _int(link.get("watchdog_periods", WATCHDOG_PERIODS), "link.watchdog_periods")
    halt = _int(link.get("halt_periods", HALT_PERIODS), "link.halt_periods")
    loss = link.get("loss_threshold", 0.2)
    if isinstance(loss, bool) or not isinstance(loss, (int, float)) or not 0 < loss <= 1:
        raise ConfigError(f"link.loss_threshold: expected a fraction in (0, 1], got {loss!r}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ConfigError("description: expected a string")
    return Rig(name=name, description=description, fingers=fingers, coupling=coupling,
               base_hz=base, plant_divisor=plant_div, controller_divisor=ctrl_div,
               controller=ctrl["node"], actuators=actuators, nodes=nodes,
               watchdog_periods=watchdog, halt_periods=halt, loss_threshold=float(loss),
               path=path,
               interfaces=interfaces, blocks=parse_blocks(data.get("blocks", [])),
               safety=_safety(data.get("safety", {})))


# the rig file's [safety] keys (units in their names) -> SafetyLimits fields (SI)
SAFETY_KEYS = {"margin_rad": "margin", "speed_max_rad_s": "speed_max",
               "tracking_error_max_rad": "tracking_error_max",
               "tracking_periods": "tracking_periods", "motor_angle_max_rad": "motor_angle_max",
               "frozen_periods": "frozen_periods", "frozen_volts": "frozen_volts"}


def _safety(table: Any) -> dict[str, float | int]:
    """The safety monitor's limits of the rig file (`brahma.hil.safety`; the monitor itself is
    always on): each key optional, the defaults are SafetyLimits'."""
    _keys(table, "safety", set(), set(SAFETY_KEYS))
    out: dict[str, float | int] = {}
    for key, value in table.items():
        where = f"safety.{key}"
        if key.endswith("_periods"):
            out[SAFETY_KEYS[key]] = _int(value, where)
            continue
        lo_ok = (lambda v: v >= 0) if key == "margin_rad" else (lambda v: v > 0)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                math.isfinite(value) and lo_ok(value)):
            what = "a number >= 0" if key == "margin_rad" else "a positive number"
            raise ConfigError(f"{where}: expected {what}, got {value!r}")
        out[SAFETY_KEYS[key]] = float(value)
    return out


def bundled_rigs() -> list[str]:
    return sorted(p.stem for p in RIGS_DIR.glob("*.toml"))


def load_rig(name_or_path: str | Path) -> Rig:
    """A bundled rig by name (`sil`, `classical`, `hybrid`, `prototyping`) or a TOML file."""
    text = str(name_or_path)
    path = RIGS_DIR / f"{text}.toml" if text in bundled_rigs() else Path(text)
    if not path.exists():
        raise ConfigError(f"rig {text!r}: no such file, and not a bundled rig "
                          f"({', '.join(bundled_rigs())})")
    return parse_rig(read_toml(path, "rig file"), path)


# ----------------------------------------------------------------------------- topology

DAC_CHANNELS = 16  # one IP220: the device channels are the first board's


def device_channels(rig: Rig) -> dict[str, int]:
    """Physical joint -> device channel: its DAC channel, the joint's index in the rig."""
    out = {}
    for j in rig.physical_joints():
        k = rig.joint_names.index(j)
        if k >= DAC_CHANNELS:
            raise ConfigError(f"joint {j} (channel {k}) is on a second IP220; device nodes serve "
                              f"the first board's channels 0..{DAC_CHANNELS - 1} only")
        out[j] = k
    return out


def device_nodes(rig: Rig) -> dict[str, dict[str, int]]:
    """Device node -> its physical joints and their channels ({joint: channel}, in joint
    order): what one device process serves."""
    out: dict[str, dict[str, int]] = {}
    for joint, channel in device_channels(rig).items():
        out.setdefault(rig.provider(joint), {})[joint] = channel
    return out


def node_ids(rig: Rig) -> dict[str, int]:
    """Link node id of each process name: target 1, controller node 2, device node 16 + its
    lowest channel."""
    ids = {target_name(rig): TARGET_ID}
    if rig.controller != target_name(rig):
        ids[rig.controller] = CONTROLLER_ID
    for node, served in device_nodes(rig).items():
        ids[node] = DEVICE_ID_BASE + min(served.values())
    return ids


def target_name(rig: Rig) -> str:
    return rig.nodes_of("target")[0].name


def device_process_name(rig: Rig, joint: str) -> str:
    """The process serving `joint`'s actuator: its device node's (one process per node)."""
    return rig.provider(joint)
