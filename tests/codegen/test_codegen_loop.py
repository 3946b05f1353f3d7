"""The three generated units in a closed loop against the Python blocks in the same loop:
plant (flexible coupling, imex_midpoint at 1 ms) -> encoders -> counters -> servo (4 ms) ->
DAC -> plant, with steps of the references (Eq. 4.17's amplitudes for the 12 joints of
fingers III-V) at 0.1 s. DAC codes and counts must be equal at every sample, the plant state
within 1e-12 of its range.

The plant is the classical rig's (`build_plant`: fingers III-V, every joint, theta3 free) and
the servo's gain the thesis's nominal design for it."""

from __future__ import annotations

import numpy as np
import pytest
from codegen_helpers import scaled_error

from brahma.blocks.plant_node import PlantNode
from brahma.blocks.servo_node import ServoNode
from brahma.blocks.sim_boards import SimBoardSet
from brahma.codegen.boards_c import boards_spec, boards_unit
from brahma.codegen.plant_c import plant_unit
from brahma.codegen.plant_spec import plant_spec
from brahma.codegen.runtime import Model, view
from brahma.codegen.servo_c import servo_params, servo_spec, servo_unit
from brahma.control.design import design_gain
from brahma.model.plant import build_plant

H, DIVISOR, TICKS = 1e-3, 4, 1200
EQ_4_17 = np.array([0.1, 0.2, 0.3, 0.4, 0.31, 0.5, 0.6, 0.7, 0.61, 0.8, 0.9, 1.0])  # spec §4


@pytest.fixture(scope="module")
def loop(hand):
    model = build_plant(hand, "III,IV,V", coupling="flexible")
    node = PlantNode(model, H)
    d = design_gain(hand, "III,IV,V")
    assert d.plant.joint_names == model.joint_names
    servo = ServoNode(d.K, d.E, node.encoder, H * DIVISOR)
    return model, node, servo, EQ_4_17


def test_closed_loop_matches_python(loop, build_c) -> None:
    model, node, servo, steps = loop
    nj = model.n_inputs
    pspec, pparams = plant_spec(model, H, node.method, node.substeps)
    plant = Model(build_c(plant_unit(pspec, pparams)), pparams)
    ctrl = Model(build_c(servo_unit(servo_spec(servo), servo_params(servo))),
                 servo_params(servo))
    bl = build_c(boards_unit(boards_spec(nj, node.encoder, servo.counter_bits,
                                         servo.converter)))
    bm = bl.ffi.new("brahma_boards_M *")
    lib = bl.lib
    lib.brahma_boards_init(bm)
    b = {k: view(bl.ffi, getattr(bm, k)) for k in ("in_codes", "pin_volts", "in_shaft_angle",
                                                  "counts")}
    boards = SimBoardSet(nj, node.encoder)
    st, ss = node.create_state(), servo.create_state()
    boards.set_motor_angles(node.motor_angles(st))
    boards.bring_up()
    b["in_shaft_angle"][:] = node.motor_angles(st)
    lib.brahma_boards_encoder_shafts(bm)
    lib.brahma_boards_activate(bm)
    xs, xc, codes_py, codes_c = [], [], [], []
    for k in range(TICKS):
        ref = steps * (k * H >= 0.1)
        if k % DIVISOR == 0:  # controller rate: counters -> servo -> DAC
            counts = boards.read_counts().copy()
            boards.write_codes(servo.step(ss, counts, ref))
            lib.brahma_boards_read_counts(bm)
            assert np.array_equal(b["counts"], counts), k
            ctrl["in_counts"][:] = b["counts"]
            ctrl["in_theta_ref"][:] = ref
            ctrl.step()
            b["in_codes"][:] = ctrl["codes"]
            assert lib.brahma_boards_write_codes(bm) == 0
            codes_py.append(boards.dac_codes())
            codes_c.append(b["in_codes"].copy())
        # base rate: DAC pins -> plant -> encoder shafts
        volts = boards.dac_volts().copy()
        node.step(st, k * H, volts)
        boards.set_motor_angles(node.motor_angles(st))
        lib.brahma_boards_dac_pins(bm)
        plant["in_volts"][:] = b["pin_volts"]
        plant.step()
        b["in_shaft_angle"][:] = plant["shaft_angle"]
        assert lib.brahma_boards_encoder_shafts(bm) == 0
        xs.append(st.x.copy())
        xc.append(plant["x"].copy())
    codes_py, codes_c = np.array(codes_py), np.array(codes_c)
    assert np.array_equal(codes_c, codes_py)
    assert scaled_error(np.array(xc), np.array(xs)) <= 1e-12
    # the loop did something: the joints moved toward the references and the DAC saturated
    q = np.array(xs)[-1, model.layout.q]
    assert np.all(np.sign(q) == np.sign(steps)) and np.all(np.abs(q) > 0.3 * np.abs(steps))
    assert {0, 4095} & set(codes_py.ravel().tolist())
