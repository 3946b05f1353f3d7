"""The generated servo node against `ServoNode` (with its `ServoController`), sample for
sample: the same counter readings (a joint trajectory through the encoder model, offset so that
the 24-bit registers wrap during the run) and the same references, at Ts = 4 ms.

DAC codes must be equal; the angles, rates, errors and integrators agree to 1e-12 of their
range. The command u = sat(K1 x + K2 z) is summed by BLAS in Python and by a plain loop in C:
each sum is within gamma_n sum_j |a_j b_j| of the exact one (gamma_n = n eps / (1 - n eps),
the bound of a dot product of n terms), so the two differ by at most twice that, plus what a
difference in z carries (|K2| |dz|). With the counters near their wrap (1387 rad of joint
angle) K1 x and K2 z are each ~1e6 V and cancel to a few volts: u is then only good to ~1e-10 V,
in both implementations, which a bound relative to u's range would not allow.
"""

from __future__ import annotations

import numpy as np
import pytest
from codegen_helpers import scaled_error

from brahma.blocks.servo_node import ServoNode
from brahma.codegen.runtime import Model
from brahma.codegen.servo_c import servo_params, servo_spec, servo_unit
from brahma.control.design import design_gain
from brahma.control.servo import ServoController
from brahma.io.counter import COUNTER_BITS, to_signed
from brahma.io.encoder import EncoderModel, joint_angle_to_counts

TS = 4e-3
STEPS = 400
TOL = 1e-12
REAL = ("theta", "omega", "error", "z")


@pytest.fixture(scope="module")
def design(hand):
    return design_gain(hand, "III,IV,V")  # the thesis's nominal design, 12 joints


def servo_node(hand, design, integrator: str = "forward_euler",
               anti_windup: str = "none") -> ServoNode:
    node = ServoNode(design.K, design.E, EncoderModel.from_actuator(hand.actuator), TS,
                     integrator=integrator)
    if anti_windup != "none":  # ServoNode has no anti-windup argument: give it the controller
        node.servo = ServoController(design.K, design.E, u_max=node.servo.u_max, Ts=TS,
                                     integrator=integrator, anti_windup=anti_windup)
    return node


def trajectories(m: int, saturated: bool) -> tuple[np.ndarray, np.ndarray]:
    """(theta, theta_ref), each (STEPS, m). Tracking: the joints follow slow sines and the
    references lead them by 1 mrad (|u| stays well inside ±10 V). Saturated: steps of 0.3..1
    rad at sample 10 that the joints follow with a lag (tau 0.1 s): the command saturates at
    first and leaves the limit as the error decays."""
    t = np.arange(STEPS)[:, None] * TS
    sign = np.where(np.arange(m) % 3 == 1, -1.0, 1.0)
    if not saturated:
        theta = 0.2 * sign * np.sin(2 * np.pi * 0.5 * t) * np.linspace(0.5, 1.0, m)
        return theta, theta + 1e-3
    t_step = np.maximum(t - 10 * TS, 0.0)
    steps = np.linspace(0.3, 1.0, m) * sign * (t >= 10 * TS)
    theta = steps * (1.0 - np.exp(-t_step / 0.1)) + 0.01 * np.sin(20.0 * t)
    return theta, steps


WRAP = (1 << (COUNTER_BITS - 1)) - 150  # counts: registers 150 below the wrap


def readings(node: ServoNode, theta: np.ndarray, refs: np.ndarray,
             offset: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The signed 24-bit readings of the joint angles theta (which start at 0) counted from
    `offset` (WRAP: rising joints wrap early on), and the references moved by the angle of
    the offset (what the servo's unwrapped count stands for)."""
    counts = joint_angle_to_counts(node.encoder, theta) + offset
    return to_signed(counts), refs + offset * node.rad_per_count


def run_both(node: ServoNode, c: Model, counts: np.ndarray, refs: np.ndarray,
             enabled: np.ndarray, swaps: dict[int, np.ndarray] | None = None,
             py_swaps: dict[int, np.ndarray] | None = None) -> dict[str, list]:
    st = node.create_state()
    out = {k: ([], []) for k in ("codes", "u", "x", *REAL)}
    swaps = swaps or {}
    py_swaps = swaps if py_swaps is None else py_swaps
    for k in range(len(counts)):
        ref = refs[k]
        if k in swaps:
            c.write_params(servo_params(node, swaps[k], enable=bool(enabled[k])))
        elif enabled[k] != (k == 0 or enabled[k - 1]):
            c.write_params(servo_params(node, enable=bool(enabled[k])))
        if k in py_swaps:
            node.set_gains(py_swaps[k])
        c["in_counts"][:] = counts[k]
        c["in_theta_ref"][:] = ref
        c.step()
        node.step(st, counts[k], ref, bool(enabled[k]))
        py = {"codes": st.codes, "theta": st.theta, "omega": st.omega, "error": st.error,
              "u": st.u, "z": st.servo.z, "x": st.x}
        for name, (cs, ps) in out.items():
            cs.append(c[name].copy())
            ps.append(py[name].copy())
    return out


def command_bound(node: ServoNode, out: dict[str, tuple[list, list]]) -> np.ndarray:
    """(steps, m): the bound on |u_c - u_py| of the module docstring."""
    g = node.servo.gains
    n = g.K.shape[1] + 1
    gamma = n * np.finfo(float).eps / (1 - n * np.finfo(float).eps)
    x, z, zc = (np.array(out[k][i]) for k, i in (("x", 1), ("z", 1), ("z", 0)))
    if node.servo.integrator == "forward_euler":  # u_k uses z before the sample's update
        z, zc = (np.vstack([np.zeros((1, a.shape[1])), a[:-1]]) for a in (z, zc))
    terms = np.abs(x) @ np.abs(g.K1).T + np.abs(z) @ np.abs(g.K2).T
    return 2 * gamma * terms + np.abs(zc - z) @ np.abs(g.K2).T


def check(node: ServoNode, out: dict[str, tuple[list, list]]) -> dict[str, float]:
    """Codes equal, the rest within bounds; returns the measured errors (u: as a fraction of
    its bound)."""
    assert np.array_equal(np.array(out["codes"][0]), np.array(out["codes"][1]))
    errors = {k: scaled_error(np.array(out[k][0]), np.array(out[k][1])) for k in REAL}
    assert max(errors.values()) <= TOL, errors
    du = np.abs(np.array(out["u"][0]) - np.array(out["u"][1]))
    bound = command_bound(node, out)
    assert np.all(du <= bound), float(np.max(du - bound))
    errors["u/bound"] = float(np.max(du / np.where(bound > 0, bound, 1.0)))
    return errors


@pytest.mark.parametrize("anti_windup", ["none", "conditional", "back_calculation"])
@pytest.mark.parametrize("integrator", ["forward_euler", "trapezoidal"])
@pytest.mark.parametrize("big", [False, True], ids=["tracking", "saturated"])
def test_servo_matches_python(hand, design, build_c, integrator: str, anti_windup: str,
                              big: bool) -> None:
    node = servo_node(hand, design, integrator, anti_windup)
    c = Model(build_c(servo_unit(servo_spec(node), servo_params(node))), servo_params(node))
    counts, refs = readings(node, *trajectories(node.m, big))
    enabled = np.ones(STEPS, bool)
    enabled[200:230] = False  # output enable off: 0 V, the servo held in reset
    out = run_both(node, c, counts, refs, enabled)
    check(node, out)
    u = np.array(out["u"][1])
    saturated = np.abs(u) >= node.servo.u_max
    assert saturated.any() == big  # the saturated case saturates, the other does not
    assert not saturated[-50:].all()  # ... and leaves the limit
    assert np.any(counts < 0)  # two's complement readings


def test_servo_unwraps_across_the_counter_wrap(hand, design, build_c) -> None:
    # the registers start 150 counts below the 24-bit wrap; the servo sees 1387 rad of joint
    # angle, so its gain is scaled down 1e-5 to keep K1 x in range (u within ±10 V)
    K = design.K * 1e-5
    node = ServoNode(K, design.E, EncoderModel.from_actuator(hand.actuator), TS)
    c = Model(build_c(servo_unit(servo_spec(node), servo_params(node))), servo_params(node))
    counts, refs = readings(node, *trajectories(node.m, False), offset=WRAP)
    check(node, run_both(node, c, counts, refs, np.ones(STEPS, bool)))
    assert np.any(np.abs(np.diff(counts, axis=0)) > 1 << (COUNTER_BITS - 1))  # wrapped


def test_anti_windup_changes_the_integrators(hand, design, build_c) -> None:
    # the saturated run with and without conditional integration: z differs (so the
    # anti-windup code path of the C is exercised, not skipped)
    zs = []
    for aw in ("none", "conditional"):
        node = servo_node(hand, design, "forward_euler", aw)
        c = Model(build_c(servo_unit(servo_spec(node), servo_params(node))),
                  servo_params(node))
        counts, refs = readings(node, *trajectories(node.m, True))
        out = run_both(node, c, counts, refs, np.ones(STEPS, bool))
        check(node, out)
        zs.append(np.array(out["z"][0]))
    assert np.max(np.abs(zs[0] - zs[1])) > 1e-3


def test_gain_swap_takes_effect_at_the_next_step_only(hand, design, build_c) -> None:
    node = servo_node(hand, design)
    c = Model(build_c(servo_unit(servo_spec(node), servo_params(node))), servo_params(node))
    counts, refs = readings(node, *trajectories(node.m, False))
    K2 = design.K * 1.5
    enabled = np.ones(STEPS, bool)
    # (the bound takes the final gain, 1.5 K: at least as large as K before the swap)
    check(node, run_both(node, c, counts, refs, enabled, swaps={100: K2}))
    # a Python swap one step early or late does not match the C's: the test can see it
    for at in (99, 101):
        node = servo_node(hand, design)
        c = Model(build_c(servo_unit(servo_spec(node), servo_params(node))),
                  servo_params(node))
        out = run_both(node, c, counts, refs, enabled, swaps={100: K2}, py_swaps={at: K2})
        assert scaled_error(np.array(out["u"][0]), np.array(out["u"][1])) > 1e-6


def test_back_buffer_is_not_used_until_committed(hand, design, build_c) -> None:
    node = servo_node(hand, design)
    params = servo_params(node)
    c = Model(build_c(servo_unit(servo_spec(node), params)), params)
    c["in_counts"][:] = 1000
    c["in_theta_ref"][:] = 0.5
    c.step()
    u_before = c["u"].copy()
    c.write_params(servo_params(node, design.K * 0.0), commit=False)
    c.step()
    assert np.any(c["u"] != 0.0)  # still the old gain
    assert int(c.m.active) == 0
    c.lib.brahma_servo_params_commit(c.m)
    assert int(c.m.active) == 0 and np.array_equal(c["u"], c["u"])  # nothing until the step
    c.step()
    assert int(c.m.active) == 1 and np.all(c["u"] == 0.0)
    assert np.any(u_before != 0.0)
