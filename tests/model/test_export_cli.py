"""`brahma export urdf|mjcf`: writes loadable files, and rejects bad input with a clear error."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import mujoco
import pinocchio as pin
import pytest

from brahma.host.cli import main
from brahma.model.params import DEFAULT_PARAMS

BRAHMA = Path(sys.executable).parent / "brahma"


def test_export_urdf_all_fingers(tmp_path):
    out = tmp_path / "hand.urdf"
    assert main(["export", "urdf", "--out", str(out)]) == 0
    model = pin.buildModelFromXML(out.read_text())
    assert model.nq == 20 and all(model.existFrame(f"{f}_tip") for f in ("I", "III", "V"))


def test_export_mjcf_subset_with_params(tmp_path):
    out = tmp_path / "hand.xml"
    rc = main(["export", "mjcf", "--out", str(out), "--params", str(DEFAULT_PARAMS),
               "--fingers", "III,IV,V"])
    assert rc == 0
    m = mujoco.MjModel.from_xml_string(out.read_text())
    assert m.njnt == 12 and m.joint(0).name == "III_theta3"


@pytest.mark.parametrize(("argv", "message"), [
    (["--fingers", "IV,VI"], "--fingers 'IV,VI'"),
    (["--fingers", "IV,IV"], "at most once"),
    (["--fingers", ""], "non-empty subset"),
    (["--params", "/nonexistent/hand.toml"], "parameter file not found"),
])
def test_bad_input_is_reported(tmp_path, capsys, argv, message):
    out = tmp_path / "x.urdf"
    assert main(["export", "urdf", "--out", str(out), *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not out.exists()


def test_unwritable_path_is_reported(tmp_path, capsys):
    for bad in (tmp_path / "missing" / "hand.xml", tmp_path):
        assert main(["export", "mjcf", "--out", str(bad)]) == 2
        assert f"--out {bad}: cannot write" in capsys.readouterr().err


def test_unknown_format_is_an_argparse_error(tmp_path):
    with pytest.raises(SystemExit) as exc:
        main(["export", "sdf", "--out", str(tmp_path / "x")])
    assert exc.value.code == 2


def test_installed_command(tmp_path):
    out = tmp_path / "hand.urdf"
    run = subprocess.run([str(BRAHMA), "export", "urdf", "--out", str(out), "--fingers", "IV"],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert pin.buildModelFromXML(out.read_text()).nq == 4
    stdout = subprocess.run([str(BRAHMA), "export", "mjcf", "--out", "-", "--fingers", "V"],
                            capture_output=True, text=True, timeout=120)
    assert stdout.returncode == 0
    assert mujoco.MjModel.from_xml_string(stdout.stdout).njnt == 4
