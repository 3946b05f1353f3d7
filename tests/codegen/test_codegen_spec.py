"""What the plant generator refuses, with a message naming why."""

from __future__ import annotations

import pytest

from brahma.codegen.errors import CodegenError
from brahma.codegen.plant_c import check_blocks, joint_blocks, plant_unit
from brahma.codegen.plant_spec import flexion_plant, plant_spec
from brahma.errors import ConfigError
from brahma.model.plant import build_plant


def test_joint_sets_other_than_whole_fingers_or_flexion_are_refused(hand) -> None:
    assert plant_spec(build_plant(hand, "IV"), 1e-3)[0].finger_joints == 4
    assert plant_spec(flexion_plant(hand, "IV"), 1e-3)[0].finger_joints == 3
    with pytest.raises(CodegenError, match=r"this model's joints are IV_theta3, IV_theta4$"):
        plant_spec(build_plant(hand, "IV", joints=["IV_theta3", "IV_theta4"]), 1e-3)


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


def test_flexion_plants_of_any_finger_set_build(hand) -> None:
    # build_plant(..., joints=...) once failed inside Pinocchio for finger sets whose URDF
    # order differs from the hand's (fixed in brahma.model.multibody)
    for fingers, first in (("II,III", "II_theta4"), ("all", "I_theta4")):
        spec, _ = plant_spec(flexion_plant(hand, fingers), 1e-3)
        assert spec.joint_names[0] == first and spec.finger_joints == 3


def test_bad_choices_keep_their_own_error(hand) -> None:
    with pytest.raises(ConfigError, match="coupling"):
        flexion_plant(hand, "II,III", coupling="springy")
    with pytest.raises(ConfigError, match="posture"):
        flexion_plant(hand, "IV", posture="upside_down")
