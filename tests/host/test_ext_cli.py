"""`brahma ext ...` and `brahma dashboard` option checks, against the demo target process."""

import json

import numpy as np
import pytest
from helpers.demo_target import motor_model

from brahma.control.linear_model import save_linear_model
from brahma.host.cli import main


@pytest.fixture
def ext(fresh, target, capsys, monkeypatch):
    monkeypatch.delenv("BRAHMA_TOKEN", raising=False)

    def run(*args, token=None):
        capsys.readouterr()
        argv = ["ext", "--connect", target.endpoint, *(("--token", token) if token else ()),
                *args]
        code = main(list(argv))
        out, err = capsys.readouterr()
        return code, out, err
    return run


def test_params_signals_and_get(ext):
    code, out, _ = ext("params")
    assert code == 0
    rows = {line.split()[0]: line.split() for line in out.splitlines()[1:]}
    assert rows["kp"][1:4] == ["float", "()", "0.85"] and "V/rad" in rows["kp"]
    assert rows["mode"][3] == '"p"' and "p|servo" in rows["mode"]
    code, out, _ = ext("signals")
    assert code == 0 and ["voltage", "()", "250"] in [ln.split() for ln in out.splitlines()]
    code, out, _ = ext("get", "K")
    assert code == 0 and np.array(json.loads(out)).shape == (1, 3)


def test_set_with_json_values_and_the_token_from_the_environment(ext, fresh, monkeypatch, target):
    code, out, _ = ext("set", "kp", "1.5", token=target.token)
    assert code == 0 and out.startswith("kp = 1.5: ok at tick ") and "(kp v" in out
    assert fresh.get("kp") == 1.5
    monkeypatch.setenv("BRAHMA_TOKEN", target.token)
    code, out, _ = ext("set", "mode", "servo")  # a bare word is a string
    assert code == 0 and fresh.get("mode") == "servo"
    code, _, _ = ext("set", "K", "[[-1.5, -0.1, 6.0]]")
    assert code == 0
    np.testing.assert_array_equal(fresh.get("K"), [[-1.5, -0.1, 6.0]])
    code, out, _ = ext("set-many", '{"kp": 2, "ref_amplitude": -3}')
    assert code == 0 and "kp v" in out and "ref_amplitude v" in out
    assert (fresh.get("kp"), fresh.get("ref_amplitude")) == (2.0, -3.0)


def test_refusals_exit_2_with_the_reason(ext, fresh, target):
    code, _, err = ext("set", "kp", "2")
    assert code == 2 and "unauthorized" in err and "token" in err
    code, _, err = ext("estop")
    assert code == 2 and "unauthorized" in err
    code, _, err = ext("set", "kp", "99", token=target.token)
    assert code == 2 and "outside the range [0.0, 20.0]" in err
    code, _, err = ext("set-many", "[1, 2]", token=target.token)
    assert code == 2 and "JSON object" in err
    assert fresh.get("kp") == 0.85
    assert main(["ext", "--connect", "tcp/127.0.0.1:9", "--timeout", "0.5", "status"]) == 2


def test_commands_stream_status_and_eigs(ext, fresh, target, tmp_path):
    code, out, _ = ext("stream", "voltage", "speed", "--seconds", "0.6", "--rate", "25")
    assert code == 0
    lines = [line.split() for line in out.splitlines()]
    names = {ln[0] for ln in lines}
    assert names == {"voltage", "speed"}
    ticks = [int(ln[1]) for ln in lines if ln[0] == "speed"]
    assert len(ticks) >= 3 and np.all(np.diff(np.array(ticks) // 40) >= 1)
    code, out, _ = ext("status")
    assert code == 0 and out.startswith("state running, tick ")
    assert "plant" in out and "controller" in out and "auth_rejected" in out
    save_linear_model(tmp_path / "m.npz", motor_model())
    code, out, _ = ext("eigs", "--model", str(tmp_path / "m.npz"), "--eigs", "-9,-10,-11",
                       token=target.token)
    assert code == 0 and "cond(V)" in out and "K: ok at tick" in out
    code, out, _ = ext("estop", token=target.token)
    assert code == 0 and out.startswith("estop: ok at tick")
    code, out, _ = ext("status")
    assert out.startswith("state estop")


def test_dashboard_refuses_a_non_loopback_address_and_a_missing_model(target, capsys):
    code = main(["dashboard", "--connect", target.endpoint, "--host", "0.0.0.0"])
    assert code == 2 and "not on loopback" in capsys.readouterr().err
    code = main(["dashboard", "--connect", target.endpoint, "--model", "/nonexistent.npz"])
    assert code == 2 and "no such file" in capsys.readouterr().err
