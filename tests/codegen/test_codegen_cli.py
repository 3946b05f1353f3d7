"""`brahma codegen`: what it writes for a rig, its errors, and a --help without heavy imports."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from brahma.codegen.plant_spec import plant_spec
from brahma.codegen.runtime import view
from brahma.codegen.unit import CUnit
from brahma.hil.rig import load_rig
from brahma.host.cli import main
from brahma.model.plant import build_plant

HEAVY = ("numpy", "scipy", "sympy", "pinocchio", "cffi", "control")


def unit_from(out: Path, name: str) -> CUnit:
    """A written unit read back (its declarations: the header between the #include and the
    closing #endif)."""
    header = (out / f"{name}.h").read_text()
    body = header.split("#include <stdint.h>\n", 1)[1].rsplit("#endif", 1)[0]
    return CUnit(name, header, (out / f"{name}.c").read_text(), body)


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int]:
    out = tmp_path_factory.mktemp("codegen-out") / "classical"
    return out, main(["codegen", "--rig", "classical", "--out", str(out)])


def test_writes_the_rigs_units(written, capsys) -> None:
    out, rc = written
    assert rc == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(f"brahma_{u}.{e}" for u in ("plant", "servo", "boards", "reference")
                           for e in ("c", "h"))


def test_written_plant_holds_the_rigs_parameters(written, hand, build_c) -> None:
    out, _ = written
    rig = load_rig("classical")
    model = build_plant(hand, rig.fingers, coupling=rig.coupling)  # all 12 joints
    _, params = plant_spec(model, 1.0 / rig.base_hz)
    loaded = build_c(unit_from(out, "brahma_plant"))
    p = loaded.ffi.new("brahma_plant_P *")
    loaded.lib.brahma_plant_default_params(p)
    for name in ("p", "armature", "Wp", "Q"):  # the C literals read back exactly
        assert np.array_equal(view(loaded.ffi, getattr(p, name)), getattr(params, name)), name
    assert p.u_lim == params.u_lim and p.ratio == params.ratio


def test_written_servo_reference_and_boards_load(written, build_c) -> None:
    out, _ = written
    servo = build_c(unit_from(out, "brahma_servo"))
    p = servo.ffi.new("brahma_servo_P *")
    servo.lib.brahma_servo_default_params(p)
    K1 = view(servo.ffi, p.K1)
    assert K1.shape == (12, 24) and np.abs(K1).max() > 1.0  # the design's gain, 12 joints
    assert p.enable == 1
    ref = build_c(unit_from(out, "brahma_reference"))
    p = ref.ffi.new("brahma_reference_P *")
    ref.lib.brahma_reference_default_params(p)
    amp = view(ref.ffi, p.amplitude)  # Eq. 4.17's steps, theta3 first
    assert p.kind == 0 and amp[0] == 0.1 and amp[-1] == 1.0 and len(amp) == 12
    boards = build_c(unit_from(out, "brahma_boards"))
    m = boards.ffi.new("brahma_boards_M *")
    boards.lib.brahma_boards_init(m)
    assert np.all(view(boards.ffi, m.dac_codes) == 2048)


def test_appendix_c_on_request(tmp_path: Path, build_c) -> None:
    out = tmp_path / "gen"
    assert main(["codegen", "--rig", "prototyping", "--out", str(out), "--appendix-c"]) == 0
    loaded = build_c(unit_from(out, "brahma_appendix_c"))
    m = loaded.ffi.new("brahma_appendix_c_M *")
    p = loaded.ffi.new("brahma_appendix_c_P *")
    loaded.lib.brahma_appendix_c_default_params(p)
    loaded.lib.brahma_appendix_c_init(m, p)
    assert p.k_x2 == -2834.0 and len(view(loaded.ffi, m.dac_codes)) == 4  # finger IV's joints


@pytest.mark.parametrize(("argv", "message"), [
    (["--rig", "no_such_rig"], "rig 'no_such_rig': no such file"),
    (["--rig", "classical", "--integrator", "zoh"], "'zoh' is not generated yet"),
    (["--rig", "classical", "--integrator", "leapfrog"], "integrator: expected one of"),
    (["--rig", "classical", "--substeps", "0"], "--substeps: expected a positive integer"),
])
def test_bad_input_is_named(tmp_path: Path, capsys, argv: list[str], message: str) -> None:
    assert main(["codegen", *argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("brahma codegen: error: ") and message in err, err
    assert not (tmp_path / "out").exists()


def test_out_must_be_a_folder(tmp_path: Path, capsys) -> None:
    f = tmp_path / "file.c"
    f.write_text("")
    assert main(["codegen", "--rig", "classical", "--out", str(f)]) == 2
    assert "exists and is not a folder" in capsys.readouterr().err


PROBE = """
import contextlib, io, json, sys
import brahma.host.cli
with contextlib.redirect_stdout(io.StringIO()) as out:
    try:
        brahma.host.cli.build_parser().parse_args(["codegen", "--help"])
    except SystemExit:
        pass
heavy = set(json.loads(sys.argv[1]))
print(json.dumps({"help": out.getvalue(),
                  "loaded": sorted(m for m in sys.modules if m.split(".")[0] in heavy)}))
"""


def test_help_imports_nothing_heavy() -> None:
    done = subprocess.run([sys.executable, "-c", PROBE, json.dumps(HEAVY)], capture_output=True,
                          text=True, timeout=120, check=True)
    r = json.loads(done.stdout)
    assert r["help"].startswith("usage: brahma codegen ")
    assert r["loaded"] == []
