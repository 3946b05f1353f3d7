"""The generated finger plant against the project's Python plant, sample for sample: the same
model, the same initial state and the same voltages, stepped at the rig's 1 ms by `PlantNode`
(Pinocchio's ABA) and by the C (the closed form of Appendix A and a Cholesky solve per finger).
Two models of fingers III, IV, V: the classical rig's plant (`build_plant`, all 12 joints,
theta3 free: the chain form) and `flexion_plant` (theta4..6 free, theta3 locked).

The two compute the joint accelerations by different algorithms and sum the matrix products
in different orders (BLAS against a plain loop), so they are not bit-identical; the bound is
1e-12 of each signal's range over the run (`scaled_error`). The closed-form terms themselves
are the same operations as `brahma.model.lagrange_generated` and are compared to 0 ulp.
"""

from __future__ import annotations

import numpy as np
import pytest
from codegen_helpers import scaled_error

from brahma.blocks.plant_node import PlantNode
from brahma.codegen.plant_c import plant_unit
from brahma.codegen.plant_spec import METHODS, flexion_plant, plant_spec
from brahma.codegen.runtime import Model, view
from brahma.model import lagrange
from brahma.model import lagrange_generated as gen
from brahma.model.lagrange_derivation import chain_params
from brahma.model.plant import build_plant

H = 1e-3  # the rig's base tick
STEPS = 300
TOL = 1e-12
SIGNALS = ("joint_angle", "motor_angle", "voltage", "motor_torque")


def voltages(kind: str, nj: int) -> np.ndarray:
    """(STEPS, nj): a step at 20 ms with a different height per joint, or a 12 V sine that
    the ±10 V amplifier limit clips."""
    t = np.arange(STEPS) * H
    j = np.arange(nj)
    if kind == "step":
        return np.where(t[:, None] >= 0.02, 6.0 * np.sin(1.0 + 2.0 * j)[None, :], 0.0)
    return 12.0 * np.sin(2 * np.pi * 4.0 * t[:, None] + 0.5 * j[None, :])


PLANTS = {"rig": build_plant, "flexion": flexion_plant}  # theta3 free / locked


def run_both(hand, build_c, coupling: str, method: str, kind: str, armature: str = "reduced",
             q0: float = 0.2, plant: str = "rig") -> dict[str, float]:
    model = PLANTS[plant](hand, "III,IV,V", coupling=coupling, armature=armature)
    node = PlantNode(model, H, method)  # auto substeps, as the loop builds it
    spec, params = plant_spec(model, H, method, node.substeps)
    c = Model(build_c(plant_unit(spec, params)), params)
    st = node.create_state(np.full(model.n_inputs, q0))
    c["x"][:] = st.x
    py = {k: [] for k in ("x", *SIGNALS, "shaft_angle")}
    cc = {k: [] for k in py}
    for k, u in enumerate(voltages(kind, model.n_inputs)):
        c["in_volts"][:] = u
        c.step()
        py["joint_angle"].append(node.joint_angles(st).copy())
        py["motor_angle"].append(node.motor_angles(st))
        st.volts[:] = u
        py["voltage"].append(node.applied_volts(st))
        py["motor_torque"].append(node.motor_torques(st))
        node.step(st, k * H, u)
        py["shaft_angle"].append(node.motor_angles(st))
        py["x"].append(st.x.copy())
        for name in cc:
            cc[name].append(c[name].copy())
    assert int(c.m.tick) == STEPS
    return {name: scaled_error(np.array(cc[name]), np.array(py[name])) for name in py}


@pytest.mark.parametrize("plant", ["rig", "flexion"])
@pytest.mark.parametrize("kind", ["step", "sine"])
@pytest.mark.parametrize("coupling", ["rigid", "flexible"])
def test_loop_integrator_matches_python(hand, build_c, coupling: str, kind: str,
                                        plant: str) -> None:
    errors = run_both(hand, build_c, coupling, "imex_midpoint", kind, plant=plant)
    assert max(errors.values()) <= TOL, errors


@pytest.mark.parametrize("plant", ["rig", "flexion"])
@pytest.mark.parametrize("method", [m for m in METHODS if m != "imex_midpoint"])
@pytest.mark.parametrize("coupling", ["rigid", "flexible"])
def test_other_integrators_match_python(hand, build_c, coupling: str, method: str,
                                        plant: str) -> None:
    errors = run_both(hand, build_c, coupling, method, "sine", plant=plant)
    assert max(errors.values()) <= TOL, errors


@pytest.mark.parametrize("plant", ["rig", "flexion"])
def test_full_armature_matches_python(hand, build_c, plant: str) -> None:
    errors = run_both(hand, build_c, "flexible", "imex_midpoint", "step", armature="full",
                      plant=plant)
    assert max(errors.values()) <= TOL, errors


def test_the_rig_plant_moves_theta3(hand, build_c) -> None:
    # theta3 is a state of the C plant and the voltages move it (not a locked zero)
    model = build_plant(hand, "III,IV,V", coupling="flexible")
    node = PlantNode(model, H)
    spec, params = plant_spec(model, H, node.method, node.substeps)
    c = Model(build_c(plant_unit(spec, params)), params)
    c["x"][:] = node.create_state(np.zeros(12)).x
    for u in voltages("step", 12):
        c["in_volts"][:] = u
        c.step()
    theta3 = [model.joint_names.index(f"{f}_theta3") for f in ("III", "IV", "V")]
    assert np.all(np.abs(c["joint_angle"][theta3]) > 1e-3)


def test_the_comparison_sees_a_wrong_plant(hand, build_c) -> None:
    # the same run with the C's finger masses off by 1e-9: the check must fail
    model = flexion_plant(hand, "IV", coupling="flexible")
    node = PlantNode(model, H)
    spec, params = plant_spec(model, H, node.method, node.substeps)
    params.p[:, 0] *= 1 + 1e-9
    c = Model(build_c(plant_unit(spec, params)), params)
    st = node.create_state(np.full(3, 0.2))
    c["x"][:] = st.x
    worst = 0.0
    for k, u in enumerate(voltages("step", 3)):
        c["in_volts"][:] = u
        c.step()
        node.step(st, k * H, u)
        worst = max(worst, float(np.max(np.abs(c["x"] - st.x) / np.max(np.abs(st.x)))))
    assert worst > TOL


def test_closed_form_terms_are_bit_identical(hand, build_c) -> None:
    model = flexion_plant(hand, "IV")
    spec, params = plant_spec(model, H)
    loaded = build_c(plant_unit(spec, params))
    ffi, lib = loaded.ffi, loaded.lib
    fd = lagrange.finger_dynamics(hand, "IV", 0.0, model.posture)
    p = ffi.new("double[16]", list(fd.params))
    q, dq, out = ffi.new("double[3]"), ffi.new("double[3]"), ffi.new("double[9]")
    rng = np.random.default_rng(5)
    for _ in range(500):
        qs, dqs = rng.uniform(-np.pi, np.pi, 3), rng.uniform(-20.0, 20.0, 3)
        q[0:3], dq[0:3] = list(qs), list(dqs)
        lib.brahma_plant_finger_mass_matrix(q, p, out)
        assert np.array_equal(view(ffi, out).reshape(3, 3), gen.mass_matrix(qs, fd.params))
        lib.brahma_plant_finger_coriolis_torque(q, dq, p, out)
        assert np.array_equal(view(ffi, out)[:3], gen.coriolis_torque(qs, dqs, fd.params))
        lib.brahma_plant_finger_gravity(q, p, out)
        assert np.array_equal(view(ffi, out)[:3], gen.gravity(qs, fd.params))


def test_chain_terms_are_bit_identical(hand, build_c) -> None:
    model = build_plant(hand, "IV")
    spec, params = plant_spec(model, H)
    loaded = build_c(plant_unit(spec, params))
    ffi, lib = loaded.ffi, loaded.lib
    values = chain_params(hand, "IV", model.posture)
    p = ffi.new(f"double[{len(values)}]", list(values))
    q, dq, out = ffi.new("double[4]"), ffi.new("double[4]"), ffi.new("double[16]")
    rng = np.random.default_rng(6)
    for _ in range(500):
        qs, dqs = rng.uniform(-np.pi, np.pi, 4), rng.uniform(-20.0, 20.0, 4)
        q[0:4], dq[0:4] = list(qs), list(dqs)
        lib.brahma_plant_finger_mass_matrix(q, p, out)
        assert np.array_equal(view(ffi, out).reshape(4, 4), gen.chain_mass_matrix(qs, values))
        lib.brahma_plant_finger_coriolis_torque(q, dq, p, out)
        assert np.array_equal(view(ffi, out)[:4], gen.chain_coriolis_torque(qs, dqs, values))
        lib.brahma_plant_finger_gravity(q, p, out)
        assert np.array_equal(view(ffi, out)[:4], gen.chain_gravity(qs, values))
