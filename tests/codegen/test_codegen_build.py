"""Building the generated code: warning-free under the strict flags (gcc, and clang if this
machine has it), the build cache keyed by sources and flags, and the missing-compiler error."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from brahma.blocks.appendix_c import AppendixCBlock
from brahma.blocks.servo_node import ServoNode
from brahma.codegen import build as cbuild
from brahma.codegen.appendix_c_c import appendix_c_params, appendix_c_spec, appendix_c_unit
from brahma.codegen.boards_c import boards_spec, boards_unit
from brahma.codegen.errors import BuildError, CompilerNotFoundError
from brahma.codegen.plant_c import plant_unit
from brahma.codegen.plant_spec import METHODS, flexion_plant, plant_spec
from brahma.codegen.reference_c import reference_params, reference_unit
from brahma.codegen.servo_c import servo_params, servo_spec, servo_unit
from brahma.codegen.unit import CUnit
from brahma.control.appendix_c import AppendixCServo
from brahma.control.servo import ServoController
from brahma.io.codes import IP_BIPOLAR_10V_12BIT
from brahma.io.encoder import EncoderModel
from brahma.model.plant import build_plant

STRICT = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic")


def units(hand) -> list[CUnit]:
    """Every variant the generators write: plant couplings, armatures and integrators, servo
    integrators and anti-windups, the Appendix C servo, the reference generator, the boards
    (last)."""
    out = []
    for coupling in ("rigid", "flexible"):
        for armature in ("reduced", "full"):
            model = flexion_plant(hand, "IV,V", coupling=coupling, armature=armature)
            for method in METHODS:
                out.append(plant_unit(*plant_spec(model, 1e-3, method, 2)))
    model = flexion_plant(hand, "IV", saturate=False)
    out.append(plant_unit(*plant_spec(model, 1e-3)))
    for coupling in ("rigid", "flexible"):  # theta3 free: the chain form
        out.append(plant_unit(*plant_spec(build_plant(hand, "IV,V", coupling=coupling), 1e-3)))
    enc = EncoderModel.from_actuator(hand.actuator)
    K = [[1.0, 0.5, 2.0]]
    for integrator in ("forward_euler", "trapezoidal"):
        for aw in ("none", "conditional", "back_calculation"):
            node = ServoNode(K, [[1.0, 0.0]], enc, 4e-3, integrator=integrator)
            node.servo = ServoController(K, [[1.0, 0.0]], Ts=4e-3, integrator=integrator,
                                         anti_windup=aw)
            out.append(servo_unit(servo_spec(node), servo_params(node)))
    for zero in (True, False):
        block = AppendixCBlock(AppendixCServo(zero_encoder_on_reset=zero), enc, ("a", "b"), 4)
        out.append(appendix_c_unit(appendix_c_spec(block), appendix_c_params(block)))
    values = {"reference.kind": "sine", "reference.amplitude": [0.1, 0.2], "reference.t0": 0.5,
              "reference.period": 2.0, "reference.duty": 0.5, "reference.omega": 5.0}
    out.append(reference_unit(reference_params(values)))
    out.append(boards_unit(boards_spec(5, enc, 24, IP_BIPOLAR_10V_12BIT)))
    return out


@pytest.mark.parametrize("compiler", ["gcc", "clang"])
def test_generated_sources_compile_without_warnings(hand, compiler: str) -> None:
    if shutil.which(compiler) is None:
        pytest.skip(f"{compiler} is not installed")
    for unit in units(hand):  # -O2: some warnings (uninitialized use) need the optimizer
        diagnostics = cbuild.compile_check(unit, compiler, (*STRICT, "-O2"))
        assert diagnostics == "", f"{unit.name}: {diagnostics}"


def test_a_warning_fails_the_strict_build(hand) -> None:
    if shutil.which("gcc") is None:
        pytest.skip("gcc is not installed")
    unit = units(hand)[-1]
    bad = CUnit(unit.name, unit.header, unit.source + "\nstatic int unused_fn(void) "
                "{ return 0; }\n", unit.cdef)
    with pytest.raises(BuildError, match="unused_fn"):
        cbuild.compile_check(bad, "gcc", STRICT)


def test_missing_compiler_is_named(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("PATH", str(tmp_path))  # an empty folder: no compiler on PATH
    monkeypatch.delenv("CC", raising=False)
    with pytest.raises(CompilerNotFoundError, match="'cc', 'gcc', 'clang'"):
        cbuild.find_compiler()
    monkeypatch.setenv("CC", "my-cross-gcc")
    with pytest.raises(CompilerNotFoundError, match="'my-cross-gcc'"):
        cbuild.find_compiler()
    with pytest.raises(CompilerNotFoundError, match="'tcc'"):
        cbuild.find_compiler("tcc")


def test_build_is_cached_by_sources_and_flags(hand, build_c, tmp_path: Path,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    unit = units(hand)[-1]
    first = cbuild.build(unit, tmp_path)
    calls = []
    real_run = subprocess.run

    def counting_run(args, *a, **k):
        calls.append(args)
        return real_run(args, *a, **k)

    monkeypatch.setattr(cbuild.subprocess, "run", counting_run)
    assert cbuild.build(unit, tmp_path) == first  # cached: the compiler is not run
    assert not [c for c in calls if "-shared" in c]
    changed = CUnit(unit.name, unit.header, unit.source + "\n/* changed */\n", unit.cdef)
    second = cbuild.build(changed, tmp_path)
    assert second != first and second.is_file()
    third = cbuild.build(unit, tmp_path, flags=(*cbuild.FLAGS, "-O1"))
    assert third not in (first, second)
    assert len([c for c in calls if "-shared" in c]) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        p.name for p in (first, second, third))  # no temporary folders left


def test_load_needs_the_compiler_its_cache_is_keyed_by(
        hand, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    unit = units(hand)[-1]
    cbuild.load(unit, tmp_path)
    monkeypatch.setenv("PATH", str(tmp_path / "nothing"))
    monkeypatch.delenv("CC", raising=False)
    with pytest.raises(CompilerNotFoundError):  # the compiler is part of the key
        cbuild.load(unit, tmp_path)
