"""What the plant generator refuses, with a message naming why."""

from __future__ import annotations

import pytest

from brahma.codegen.errors import CodegenError
from brahma.codegen.plant_c import check_blocks, joint_blocks, plant_unit
from brahma.codegen.plant_spec import flexion_plant, plant_spec
from brahma.errors import ConfigError
from brahma.model.plant import build_plant


def test_theta3_free_is_refused(hand) -> None:
    with pytest.raises(CodegenError, match="theta3 locked"):
        plant_spec(build_plant(hand, "IV"), 1e-3)


@pytest.mark.parametrize(("method", "substeps", "message"), [
    ("zoh", 1, "'zoh' is not generated yet"),
    ("imex_midpoint", 0, "substeps: expected a positive integer"),
])
def test_unsupported_integrator_or_substeps(hand, method: str, substeps: int,
                                            message: str) -> None:
    with pytest.raises(CodegenError, match=message):
        plant_spec(flexion_plant(hand, "IV"), 1e-3, method, substeps)


def test_joint_blocks_cover_the_state_once(hand) -> None:
    for coupling, armature in (("rigid", "reduced"), ("flexible", "full")):
        spec, _ = plant_spec(flexion_plant(hand, "IV,V", coupling=coupling,
                                           armature=armature), 1e-3)
        blocks = joint_blocks(spec)
        states = sorted(i for b in blocks for i in b[:-1])
        assert states == list(range(spec.n))
        assert [b[-1] for b in blocks] == list(range(spec.n, spec.n + spec.nj))


def test_drives_coupled_across_joints_are_refused(hand) -> None:
    spec, params = plant_spec(flexion_plant(hand, "IV", coupling="flexible"), 1e-3)
    check_blocks(spec, params)  # the project's plant: one drive per joint
    params.Wp[spec.n, spec.n + 1] = 1.0  # joint 0's torque from joint 1's voltage
    with pytest.raises(CodegenError, match="one drive per joint"):
        plant_unit(spec, params)
    params.Wp[spec.n, spec.n + 1] = 0.0
    params.Q[0, 1] = 1e-3  # joint 0's angle from joint 1's
    with pytest.raises(CodegenError, match="one drive per joint"):
        check_blocks(spec, params)


def test_fingers_the_project_cannot_lock_give_a_clear_error(hand) -> None:
    # build_plant(..., joints=...) fails inside Pinocchio for finger sets whose URDF order
    # differs from the hand's (see docs/codegen.md): the generator then says so, it does not
    # pass Pinocchio's ValueError on (once that is fixed, the model simply builds)
    try:
        model = flexion_plant(hand, "II,III")
    except CodegenError as exc:
        assert "cannot lock theta3 of fingers II, III" in str(exc)
    else:
        assert model.joint_names[0] == "II_theta4"


def test_bad_choices_keep_their_own_error(hand) -> None:
    with pytest.raises(ConfigError, match="coupling"):
        flexion_plant(hand, "II,III", coupling="springy")
    with pytest.raises(ConfigError, match="posture"):
        flexion_plant(hand, "IV", posture="upside_down")
