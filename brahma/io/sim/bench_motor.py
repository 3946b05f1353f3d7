"""The bench motor, the "physical" actuator a device node plays (`brahma.hil.nodes.device`; as a
block, `brahma.blocks.bench_motor`): one Maxon DC motor with gearhead, encoder and a load,
of higher fidelity than the plant's drive model (spec §0 hybrid HIL, §3, §7 H2/H4; thesis
Fig. 5.24-5.26). It stands in for the real motor on the bench, so it has what the plant omits:

- the full armature (L, Ra; Eq. 3.8-3.11), integrated exactly over each sub-step for the rate
  held (the electrical pole, ~ -9100 rad/s, is stable at any step);
- Coulomb + static (Stribeck) friction at the motor shaft, as a Karnopp stick-slip model: a
  stuck shaft stays at omega = 0 while the other torques stay below the breakaway level, and
  friction can stop the shaft but never reverse it, so the motor really stops at any step;
- gearhead backlash: a dead zone of total width `backlash` (rad at the output) between theta_m/eta
  and the load, in series with the flexible coupling Kc, Bc (Fig. 5.21); in the gap no torque
  passes, in contact the spring-damper only pushes;
- the load: a joint with constant inertia, viscous damping and a gravity torque
  (Eq. 3.5 with D_c constant, C_c = 0, G_c = m g r sin(theta_c)), or a bare inertia;
- the IP220 DAC (12-bit codes in, `brahma.io.codes`), an amplifier with gain, offset, ±10 V limit
  and an enable line; the HEDS-55xx encoder (500 CPT x4, floor quantization, optional edge
  jitter) and a current monitor read through the IP320 ADC (12 bit, Gaussian noise);
- parameters that differ from the plant's nominal ones: a named `DeviceUnit` (e.g. "bench-1":
  Ra +8 %, Km -5 %, friction, backlash), optionally drawn within a manufacturing tolerance from
  a seed (`draw_unit`).

Model/Data separation: `DeviceModel` is immutable (`build_device`, `build_named`); `DeviceState`
is one run's data (`initial_state`); the algorithms are functions of the two (`set_dac_code`,
`advance`, `read_counts`, `read_current_code`). SI inside; codes and counts at the edges.
Mechanics by semi-implicit Euler (rates first, then angles) at `substep_s` (default 0.1 ms).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from brahma.errors import ConfigError
from brahma.io.codes import IP_BIPOLAR_10V_12BIT, BipolarConverter
from brahma.io.encoder import EncoderModel
from brahma.io.errors import ValueRangeError
from brahma.model.actuators import Drive
from brahma.model.params import JOINTS, Actuator, HandModel, load_hand
from brahma.model.sensors import floor_cells
from brahma.rates import DEVICE_SUBSTEP_S

DEFAULT_SUBSTEP_S = DEVICE_SUBSTEP_S
LOADS = ("finger", "inertia")


# --------------------------------------------------------------------------- parameters

@dataclass(frozen=True)
class Friction:
    """Motor-shaft dry friction (N*m): kinetic level `coulomb`, breakaway level `static`
    (>= coulomb), Stribeck velocity (rad/s) of the decay from one to the other."""

    coulomb: float = 0.0
    static: float = 0.0
    stribeck_velocity: float = 1.0

    def __post_init__(self) -> None:
        if not (0.0 <= self.coulomb <= self.static and self.stribeck_velocity > 0):
            raise ConfigError(f"friction: expected 0 <= coulomb <= static and a positive "
                              f"Stribeck velocity, got {self}")

    def level(self, omega: float) -> float:
        """Friction magnitude while sliding at `omega` (rad/s)."""
        x = omega / self.stribeck_velocity
        return self.coulomb + (self.static - self.coulomb) * math.exp(-x * x)


@dataclass(frozen=True)
class Load:
    """The joint side of the drive (Eq. 3.5 with constant D_c and C_c = 0):
    J theta_c'' + beta theta_c' + gravity_torque sin(theta_c) = tau_c. theta_c = 0 is the hanging
    rest; the load has no end stops (a bench pendulum)."""

    name: str
    inertia: float  # kg*m^2 about the joint axis
    gravity_torque: float  # N*m, m g r of the links the joint carries
    damping: float  # N*m*s/rad, beta

    def __post_init__(self) -> None:
        if not (self.inertia > 0 and self.gravity_torque >= 0 and self.damping >= 0):
            raise ConfigError(f"load {self.name!r}: expected inertia > 0, gravity_torque >= 0 "
                              f"and damping >= 0, got {self}")


@dataclass(frozen=True)
class DeviceUnit:
    """One physical unit: scale factors on the nominal datasheet values (1 = nominal) and the
    extras the plant does not model. Kb is the same constant as Km in SI units, so it gets the
    same scale. `tolerance`: (field, relative half-width) pairs for `draw_unit`."""

    name: str
    resistance_scale: float = 1.0
    inductance_scale: float = 1.0
    torque_constant_scale: float = 1.0
    inertia_scale: float = 1.0
    viscous_scale: float = 1.0
    friction: Friction = Friction()
    backlash_scale: float = 0.0  # times the parameter file's gearhead backlash
    amp_gain: float = 1.0  # V at the motor per V at the DAC
    amp_offset_v: float = 0.0
    tolerance: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        scales = (self.resistance_scale, self.inductance_scale, self.torque_constant_scale,
                  self.inertia_scale, self.amp_gain)
        if not all(math.isfinite(s) and s > 0 for s in scales) or self.viscous_scale < 0 \
                or self.backlash_scale < 0 or not math.isfinite(self.amp_offset_v):
            raise ConfigError(f"device unit {self.name!r}: scales must be positive and finite, "
                              f"got {self}")
        for name, rel in self.tolerance:
            if name not in _TOLERANT or not 0 <= rel < 1:
                raise ConfigError(f"device unit {self.name!r}: tolerance {name}={rel}; expected "
                                  f"one of {_TOLERANT} with 0 <= value < 1")


_TOLERANT = ("resistance_scale", "inductance_scale", "torque_constant_scale", "inertia_scale",
             "viscous_scale", "backlash_scale", "friction")

UNITS: Mapping[str, DeviceUnit] = MappingProxyType({
    # Exactly the parameter file's drive: no friction, no play, ideal amplifier.
    "nominal": DeviceUnit("nominal"),
    # Project default for the bench motor (the thesis gives no measured values): a winding
    # about 20 K warm (copper +0.39 %/K: Ra +8 %), Km and Kb 5 % low (a weaker magnet, within
    # the datasheet's spread), 3 % more inertia (encoder disc, hub), viscous friction x1.5,
    # dry friction of ~1 mN*m at the motor (a small motor with a 3-stage planetary gearhead;
    # ~28 mA of no-load current at Km), the file's 1 deg of backlash, a 5 mV amplifier offset.
    "bench-1": DeviceUnit(
        "bench-1", resistance_scale=1.08, torque_constant_scale=0.95, inertia_scale=1.03,
        viscous_scale=1.5, friction=Friction(coulomb=1.0e-3, static=1.3e-3,
                                             stribeck_velocity=2.0),
        backlash_scale=1.0, amp_gain=1.0, amp_offset_v=0.005,
        tolerance=(("resistance_scale", 0.04), ("inductance_scale", 0.1),
                   ("torque_constant_scale", 0.03), ("inertia_scale", 0.05),
                   ("viscous_scale", 0.2), ("backlash_scale", 0.2), ("friction", 0.2))),
})


def get_unit(name: str) -> DeviceUnit:
    if name not in UNITS:
        raise ConfigError(f"unknown device unit {name!r}; expected one of {sorted(UNITS)}")
    return UNITS[name]


def draw_unit(unit: DeviceUnit, seed: int | np.random.SeedSequence) -> DeviceUnit:
    """A manufactured sample of `unit`: each toleranced value times (1 + U(-tol, +tol)), drawn
    from `seed` (the same seed gives the same unit)."""
    rng = np.random.default_rng(seed)
    changes: dict[str, object] = {}
    for name, rel in unit.tolerance:
        factor = 1.0 + rel * (2.0 * rng.random() - 1.0)
        if name == "friction":
            f = unit.friction
            changes[name] = Friction(f.coulomb * factor, f.static * factor, f.stribeck_velocity)
        else:
            changes[name] = getattr(unit, name) * factor
    tag = seed.entropy if isinstance(seed, np.random.SeedSequence) else seed
    return dataclasses.replace(unit, name=f"{unit.name}~{tag}", tolerance=(), **changes)


@dataclass(frozen=True)
class Sensing:
    """Sensor extras: encoder edge jitter (std, in counts, of an angle noise added before the
    floor quantization; 0 = ideal optical encoder) and the amplifier's current monitor
    (V per A) read by the IP320 with Gaussian noise (V)."""

    encoder_jitter_counts: float = 0.0
    current_gain: float = 2.0  # V/A: +-1.9 A of stall current -> +-3.8 V
    current_noise_v: float = 0.002

    def __post_init__(self) -> None:
        if not (self.encoder_jitter_counts >= 0 and self.current_noise_v >= 0
                and math.isfinite(self.current_gain)):
            raise ConfigError(f"sensing: expected non-negative noise levels, got {self}")


def finger_load(hand: HandModel, finger: str = "IV", joint: str = "theta5") -> Load:
    """The load of one finger joint: the links it carries held straight (later joints at 0),
    their inertia about the joint axis (parallel axes) and their gravity moment m g r, hanging
    (the 'vertical' posture in the flexion plane). Default: the physical theta5 of H4 (the index
    finger, as in the bundled hybrid rig)."""
    if finger not in hand.fingers or joint not in JOINTS:
        raise ConfigError(f"finger load: expected a finger in {sorted(hand.fingers)} and a joint "
                          f"in {JOINTS}, got {finger!r}, {joint!r}")
    f = hand.fingers[finger]
    k = JOINTS.index(joint)
    inertia = moment = 0.0
    x0 = 0.0  # distance of link i's frame origin from the joint, along the straight finger
    for link in f.links[k:]:
        r = x0 + float(link.com[0])
        inertia += float(link.inertia[2, 2]) + link.mass * (r * r + float(link.com[1]) ** 2)
        moment += link.mass * r
        x0 += link.length
    return Load(f"{finger}_{joint}", inertia, hand.gravity * moment, f.joints[k].damping)


def inertia_load(inertia: float, damping: float = 0.0) -> Load:
    """A bare inertia on the gearhead output (a flywheel on the bench), no gravity."""
    return Load("inertia", inertia, 0.0, damping)


@dataclass(frozen=True)
class DeviceModel:
    """Everything constant about one device. `drive` holds the unit's actual values, `nominal`
    the parameter file's (what the plant model uses)."""

    drive: Drive
    nominal: Drive
    friction: Friction
    backlash: float  # rad, total play at the gearhead output
    load: Load
    encoder: EncoderModel
    dac: BipolarConverter
    adc: BipolarConverter
    sensing: Sensing
    amp_gain: float
    amp_offset_v: float
    substep_s: float
    unit: str

    def differences(self) -> dict[str, tuple[float, float]]:
        """(nominal, actual) of every drive value that differs, by field name."""
        out = {}
        for f in dataclasses.fields(Drive):
            a, b = getattr(self.nominal, f.name), getattr(self.drive, f.name)
            if a != b:
                out[f.name] = (a, b)
        return out


def build_device(actuator: Actuator, load: Load, unit: DeviceUnit,
                 sensing: Sensing = Sensing(), substep_s: float = DEFAULT_SUBSTEP_S
                 ) -> DeviceModel:
    """The device from the parameter file's actuator, a load and a unit. Checks that the
    mechanical modes are resolved by the sub-step (else: ConfigError naming a smaller one)."""
    if not (math.isfinite(substep_s) and 0 < substep_s <= 1e-3):
        raise ConfigError(f"substep_s: expected 0 < substep <= 1 ms, got {substep_s!r}")
    nominal = Drive.from_actuator(actuator)
    m = actuator.motor
    drive = dataclasses.replace(
        nominal, resistance=m.resistance * unit.resistance_scale,
        inductance=m.inductance * unit.inductance_scale,
        torque_constant=m.torque_constant * unit.torque_constant_scale,
        back_emf_constant=m.back_emf_constant * unit.torque_constant_scale,
        inertia=nominal.inertia * unit.inertia_scale,
        viscous_friction=m.viscous_friction * unit.viscous_scale)
    model = DeviceModel(
        drive=drive, nominal=nominal, friction=unit.friction,
        backlash=actuator.gearhead.backlash * unit.backlash_scale, load=load,
        encoder=EncoderModel.from_actuator(actuator), dac=IP_BIPOLAR_10V_12BIT,
        adc=IP_BIPOLAR_10V_12BIT, sensing=sensing, amp_gain=unit.amp_gain,
        amp_offset_v=unit.amp_offset_v, substep_s=float(substep_s), unit=unit.name)
    _check_resolved(model)
    return model


def _check_resolved(model: DeviceModel) -> None:
    """Semi-implicit Euler needs h*omega_n and h*(damping/inertia) well below 1 for the stiffest
    mode: the coupling spring against the load inertia (and the reflected motor inertia)."""
    d, h, J = model.drive, model.substep_s, model.load.inertia
    reflected = d.inertia * d.ratio * d.transmission  # motor inertia seen at the joint
    j_min = min(J, reflected)
    rate = max(math.sqrt(d.coupling_stiffness / j_min),
               (d.coupling_damping + model.load.damping) / j_min)
    if h * rate > 0.2:
        raise ConfigError(f"substep_s {h:g} s does not resolve the coupling mode ({rate:.0f} "
                          f"rad/s with load inertia {J:g} kg*m^2); use at most "
                          f"{0.2 / rate:.2g} s")


def build_named(unit: str = "bench-1", *, seed: int = 0, tolerance: bool = True,
                load: str = "finger", finger: str = "IV", joint: str = "theta5",
                load_inertia: float = 1e-5, sensing: Sensing = Sensing(),
                substep_s: float = DEFAULT_SUBSTEP_S, hand: HandModel | None = None
                ) -> tuple[DeviceModel, np.random.SeedSequence]:
    """The device the CLI describes: a named unit (drawn within its tolerance from `seed`
    unless `tolerance` is False) and a named load. Returns the model and the seed sequence for
    the run's noise (`initial_state`), independent of the unit's draw."""
    hand = hand or load_hand()
    if load not in LOADS:
        raise ConfigError(f"unknown load {load!r}; expected one of {LOADS}")
    unit_seed, noise_seed = np.random.SeedSequence(seed).spawn(2)
    u = get_unit(unit)
    if tolerance and u.tolerance:
        u = dataclasses.replace(draw_unit(u, unit_seed), name=f"{u.name}~{seed}")
    ld = finger_load(hand, finger, joint) if load == "finger" else inertia_load(load_inertia)
    return build_device(hand.actuator, ld, u, sensing, substep_s), noise_seed


# --------------------------------------------------------------------------- state

@dataclass
class DeviceState:
    """One run of one device (SI; angles in rad at the motor shaft or the joint)."""

    current: float  # A, armature
    theta_m: float
    omega_m: float
    theta_c: float
    omega_c: float
    stuck: bool  # the motor shaft is held by static friction
    dac_volts: float  # the IP220 output latched from the last code
    enabled: bool  # the amplifier's enable line
    time_s: float
    rng: np.random.Generator

    @property
    def finite(self) -> bool:
        isfinite = math.isfinite  # checked every tick: no generator
        return (isfinite(self.current) and isfinite(self.theta_m) and isfinite(self.omega_m)
                and isfinite(self.theta_c) and isfinite(self.omega_c))


def initial_state(model: DeviceModel, seed: int | np.random.SeedSequence | None = None,
                  theta_c: float = 0.0) -> DeviceState:
    """At rest: the load at `theta_c` (0 = hanging), the motor at eta * theta_c (the middle of
    the backlash gap), no current, amplifier disabled, DAC at 0 V. `seed` drives the sensor
    noise."""
    eta = model.drive.ratio
    return DeviceState(current=0.0, theta_m=eta * theta_c, omega_m=0.0, theta_c=theta_c,
                       omega_c=0.0, stuck=True, dac_volts=0.0, enabled=False, time_s=0.0,
                       rng=np.random.default_rng(seed))


def set_dac_code(model: DeviceModel, state: DeviceState, code: int) -> None:
    """Latch one IP220 code (0..4095, offset binary) and enable the amplifier."""
    if isinstance(code, bool) or not isinstance(code, int | np.integer) \
            or not 0 <= code <= model.dac.max_code:
        raise ValueRangeError(f"device: DAC code must be an int in 0..{model.dac.max_code}, "
                              f"got {code!r}")
    state.dac_volts = float(model.dac.code_to_volts(int(code)))
    state.enabled = True


def set_enabled(state: DeviceState, enabled: bool) -> None:
    """The amplifier's enable line; disabled, the armature sees 0 V (the device's watchdog)."""
    state.enabled = bool(enabled)


def armature_voltage(model: DeviceModel, state: DeviceState) -> float:
    """Va = sat(gain * V_dac + offset) while enabled, else 0 V (§4.7 limit)."""
    if not state.enabled:
        return 0.0
    lim = model.drive.voltage_limit
    return min(lim, max(-lim, model.amp_gain * state.dac_volts + model.amp_offset_v))


def backlash_torque(model: DeviceModel, delta: float, delta_rate: float) -> float:
    """Torque on the joint through the gearhead play and the coupling (Fig. 5.21 with a dead
    zone): delta = theta_m/eta - theta_c; nothing inside |delta| <= b/2; outside, Kc times the
    penetration plus Bc delta_rate, pushing only (without play: the plain coupling)."""
    d = model.drive
    return _play_torque(d.coupling_stiffness, d.coupling_damping, 0.5 * model.backlash, delta,
                        delta_rate)


def _play_torque(kc: float, bc: float, half: float, delta: float, rate: float) -> float:
    if half == 0.0:
        return kc * delta + bc * rate
    if delta > half:
        return max(0.0, kc * (delta - half) + bc * rate)
    if delta < -half:
        return min(0.0, kc * (delta + half) + bc * rate)
    return 0.0


def advance(model: DeviceModel, state: DeviceState, duration_s: float) -> None:
    """Integrate over `duration_s` with the armature voltage held (zero-order hold), in
    n = round(duration / substep) equal sub-steps (at least 1)."""
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise ValueRangeError(f"device: duration must be a positive number of seconds, got "
                              f"{duration_s!r}")
    n = max(1, round(duration_s / model.substep_s))
    h = duration_s / n
    d, fr, ld = model.drive, model.friction, model.load
    Ra, Km, Kb, Jm, Bm = (d.resistance, d.torque_constant, d.back_emf_constant, d.inertia,
                          d.viscous_friction)
    eta, gear = d.ratio, d.transmission
    Jc, beta, mgr = ld.inertia, ld.damping, ld.gravity_torque
    decay = math.exp(-Ra * h / d.inductance)
    V = armature_voltage(model, state)
    fs, kc, bc, half = fr.static, d.coupling_stiffness, d.coupling_damping, 0.5 * model.backlash
    i, tm, wm, tc, wc, stuck = (state.current, state.theta_m, state.omega_m, state.theta_c,
                                state.omega_c, state.stuck)
    for _ in range(n):
        # armature (Eq. 3.8-3.10), exact for the rate held over the sub-step
        i_ss = (V - Kb * wm) / Ra
        i = i_ss + (i - i_ss) * decay
        tau_c = _play_torque(kc, bc, half, tm / eta - tc, wm / eta - wc)
        # motor (Eq. 3.4, Eq. 3.11) with Karnopp stick-slip friction
        tau = Km * i - Bm * wm - tau_c / gear
        if stuck or wm == 0.0:
            if abs(tau) <= fs:
                wm, stuck = 0.0, True
            else:
                stuck = False
                wm = h * (tau - math.copysign(fs, tau)) / Jm
        else:
            free = wm + h * tau / Jm
            wm_new = free - h * math.copysign(fr.level(wm), wm) / Jm
            if fs > 0.0 and wm_new * wm <= 0.0 and free * wm > 0.0:
                wm_new, stuck = 0.0, True  # friction stops the shaft, it cannot reverse it
            wm = wm_new
        tm += h * wm
        # joint (Eq. 3.5: constant D_c, C_c = 0, G_c = m g r sin)
        wc += h * (tau_c - beta * wc - mgr * math.sin(tc)) / Jc
        tc += h * wc
    state.current, state.theta_m, state.omega_m = i, tm, wm
    state.theta_c, state.omega_c, state.stuck = tc, wc, stuck
    state.time_s += n * h


def read_counts(model: DeviceModel, state: DeviceState) -> int:
    """The encoder's absolute count of the motor angle (floor; `brahma.io.encoder`), with edge
    jitter if configured. Unbounded: the counter board wraps it to 24 bits. One shaft in plain
    floats (`floor_cells`), as `angle_to_counts` quantizes it without its array checks, ten
    times slower: a device node reads every channel every period."""
    angle = state.theta_m
    jitter = model.sensing.encoder_jitter_counts
    if jitter > 0.0:
        angle += jitter * model.encoder.rad_per_count * float(state.rng.standard_normal())
    if not math.isfinite(angle):
        raise ValueRangeError(f"encoder: angle must be finite, got {angle!r}")
    return int(floor_cells(angle, model.encoder.rad_per_count))


def read_current_code(model: DeviceModel, state: DeviceState) -> int:
    """IP320 code of the current monitor: current_gain * Ia + Gaussian noise (V)."""
    s = model.sensing
    volts = s.current_gain * state.current
    if s.current_noise_v > 0.0:
        volts += s.current_noise_v * float(state.rng.standard_normal())
    return int(model.adc.volts_to_code(volts))


def steady_speed(drive: Drive, volts: float, friction: float = 0.0) -> float:
    """Motor rate (rad/s) at no load in steady state, reduced armature:
    Km (V - Kb w)/Ra = Bm w + friction (Eq. 3.4, 3.11)."""
    torque = drive.torque_constant * volts / drive.resistance
    if abs(torque) <= friction:
        return 0.0
    gain = drive.electrical_damping + drive.viscous_friction
    return (torque - math.copysign(friction, torque)) / gain
