"""The launcher's plan (processes, ports, node ids, device channels) and its start-up errors,
with short-lived stand-in processes; the real rigs run in test_rig_run.py."""

from __future__ import annotations

import argparse
import json
import stat
import subprocess
import sys
import time
from dataclasses import replace

import pytest

from brahma.errors import ConfigError
from brahma.hil.launcher import (
    NODE_MODULES,
    Launcher,
    LaunchError,
    LaunchOptions,
    describe_exit,
    plan_rig,
    port_of,
    resolve_endpoints,
)
from brahma.hil.plan import DevicePlan, TargetPlan
from brahma.hil.rig import device_channels, device_nodes, load_rig, node_ids, parse_rig
from brahma.host.commands import device as device_command


def test_plan_of_each_bundled_rig(tmp_path):
    opts = LaunchOptions(token="tok", headless=False)
    for name, roles in (("sil", ["target", "host"]),
                        ("classical", ["target", "controller", "host"]),
                        ("hybrid", ["target", "controller", "device", "host"]),
                        ("prototyping", ["target", "controller", "device", "host"])):
        plan = plan_rig(load_rig(name), tmp_path, opts)
        assert [p.role for p in plan.processes] == roles, name
        ports = [port_of(p.endpoint) for p in plan.processes]
        assert len(set(ports)) == len(ports) and all(0 < p < 65536 for p in ports), name
        target = plan.target.endpoint
        for p in plan.processes:
            if p.role in ("controller", "device"):
                assert p.plan.connect == (target,), (name, p.name)  # everyone reaches the target
            if p.role == "host":
                assert target in p.argv
            if p.role == "target":
                assert p.plan.listen == target and p.plan.wait_start and p.plan.token == "tok"
            if p.plan is not None:  # started from its plan file, and nothing else
                assert p.argv == (sys.executable, "-m", NODE_MODULES[p.role], "--plan",
                                  str(tmp_path / f"{p.name}.plan.json")), (name, p.name)
        assert plan.dashboard_url.startswith("http://127.0.0.1:")


def test_plan_files_hold_the_plans_and_the_token_is_on_no_command_line(tmp_path):
    """token_urlsafe tokens can start with "-"; the token is in the target's plan file (mode
    0600) and the dashboard's environment, in no command line and not in plan.json."""
    plan = plan_rig(load_rig("hybrid"), tmp_path, LaunchOptions(token="-Ab_9", headless=False,
                                                                grace_s=1.0))
    for p in plan.processes:
        assert "-Ab_9" not in " ".join(p.argv), p.name
    host = plan.process("host")
    assert host.env == {"BRAHMA_TOKEN": "-Ab_9"}
    plan = _stand_in_ready(plan, "controller")
    plan = _stand_in(plan, "device_IV_theta5", "import time; time.sleep(30)")
    plan = _stand_in_target_not_ready(plan, "stand-in", [])
    with pytest.raises(LaunchError, match="stand-in"):
        Launcher(plan).start()  # (the plan files are written first)
    for p in plan.processes:
        if p.plan is not None:
            assert stat.S_IMODE(p.plan_path.stat().st_mode) == 0o600, p.name
            assert type(p.plan).read(p.plan_path) == p.plan, p.name
    assert TargetPlan.read(plan.target.plan_path).token == "-Ab_9"
    text = (tmp_path / "plan.json").read_text()
    assert "-Ab_9" not in text
    assert [d["plan"] for d in json.loads(text)["processes"]] == [
        None if p.plan_path is None else str(p.plan_path) for p in plan.processes]


@pytest.mark.parametrize("role", ["target", "controller", "device"])
def test_a_node_refuses_a_bad_plan_file_naming_the_field(tmp_path, role):
    plan = plan_rig(load_rig("hybrid"), tmp_path, LaunchOptions(token="t"))
    spec = next(p for p in plan.processes if p.role == role)
    data = json.loads(spec.plan.to_json())
    data["no_such_option"] = 1
    path = tmp_path / "bad.plan.json"
    path.write_text(json.dumps(data))
    done = subprocess.run([sys.executable, "-m", NODE_MODULES[role], "--plan", str(path)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    assert f"{role} plan {path}: field 'no_such_option': unknown field" in done.stderr


def test_run_options_reach_the_target(tmp_path, capsys):
    """`brahma run`'s checks of its own options, and the lag guard's reaching the target."""
    from brahma.host.cli import main

    for opts, lag_s in ((LaunchOptions(token="t"), 0.1), (LaunchOptions(token="t", max_lag_s=0),
                                                            0.0)):
        assert plan_rig(load_rig("classical"), tmp_path, opts).target.plan.max_lag_s == lag_s
    for bad, words in ((["--max-lag-ms", "-5"], "--max-lag-ms"),
                       (["--max-lag-ms", "nan"], "--max-lag-ms"),
                       (["--stale-after", "0"], "--stale-after"),
                       (["--sync-wait-s", "2"], "--sync-wait-s")):
        assert main(["run", "--out", str(tmp_path / "x"), *bad]) == 2
        assert words in capsys.readouterr().err


def test_device_wiring(tmp_path):
    hybrid, proto = load_rig("hybrid"), load_rig("prototyping")
    assert device_channels(hybrid) == {"IV_theta5": 6}  # its index among the 12 joints
    assert node_ids(hybrid) == {"target": 1, "controller": 2, "device_IV_theta5": 22}
    assert device_channels(proto) == {f"IV_theta{k}": k - 3 for k in range(3, 7)}
    # one device node for the four joints: one process, named as the node, id 16 + channel 0
    assert device_nodes(proto) == {"drive_IV": {f"IV_theta{k}": k - 3 for k in range(3, 7)}}
    assert node_ids(proto) == {"target": 1, "controller": 2, "drive_IV": 16}
    plan = plan_rig(proto, tmp_path, LaunchOptions(token="t"))
    devices = [p for p in plan.processes if p.role == "device"]
    assert [(p.name, p.node, p.node_id) for p in devices] == [("drive_IV", "drive_IV", 16)]
    dev = devices[0]
    assert dev.channels == (0, 1, 2, 3)
    assert dev.joints == tuple(f"IV_theta{k}" for k in range(3, 7))
    assert dev.endpoint == plan.endpoints["drive_IV"]
    d = dev.plan
    assert d.node_id == 16 and d.listen == (dev.endpoint,) and d.period_s == 1e-3
    # each channel with its joint, seed and substep, in the same order
    assert [(c.channel, c.finger, c.joint, c.seed) for c in d.channels] == [
        (k - 3, "IV", f"theta{k}", k - 3) for k in range(3, 7)]
    # the distal joint's light link needs a finer device substep than the others
    sub = dict(zip(dev.joints, (c.substep_s for c in d.channels), strict=True))
    assert sub["IV_theta6"] < sub["IV_theta3"] == sub["IV_theta4"] == sub["IV_theta5"]
    # `brahma device` builds the same plan from the options that say it
    args = ["device", "--node-id", "16", "--listen", dev.endpoint, "--connect",
            plan.target.endpoint, "--rig", proto.name, "--finger", "IV",
            "--idle-timeout-s", f"{d.idle_timeout_s!r}", "--link-key", str(d.link_key)]
    assert d.link_key == tmp_path / "link.key" and d.link_senders == (1, 2, 16)
    for sender in d.link_senders:
        args += ["--link-sender", str(sender)]
    for c in d.channels:
        args += ["--channel", str(c.channel), "--joint", c.joint, "--seed", str(c.seed),
                 "--substep-s", repr(c.substep_s)]
    parser = argparse.ArgumentParser()
    device_command.register(parser.add_subparsers())
    parsed = parser.parse_args(args)
    assert DevicePlan.from_args(parsed, channels=device_command.per_channel(parsed)) == d
    hybrid_dev = plan_rig(hybrid, tmp_path, LaunchOptions(token="t")).process(
        "device_IV_theta5")
    assert hybrid_dev.channels == (6,) and hybrid_dev.node_id == 22


def test_fixed_ports_are_kept_and_auto_ports_avoid_them(tmp_path):
    import tomllib

    from brahma.hil.rig import RIGS_DIR
    with (RIGS_DIR / "classical.toml").open("rb") as fh:
        data = tomllib.load(fh)
    data["nodes"]["target"]["endpoint"] = "tcp/127.0.0.1:47011"
    rig = parse_rig(data)
    endpoints, spare = resolve_endpoints(rig, extra=2)
    assert endpoints["target"] == "tcp/127.0.0.1:47011"
    ports = [port_of(e) for e in (*endpoints.values(), *spare)]
    assert len(set(ports)) == len(ports) == 5


def test_as_fast_as_possible_refuses_device_nodes(tmp_path):
    with pytest.raises(ConfigError, match="lockstep"):
        plan_rig(load_rig("hybrid"), tmp_path, LaunchOptions(token="t", realtime=False))
    plan = plan_rig(load_rig("hybrid"), tmp_path, LaunchOptions(token="t", realtime=False,
                                                                device_mode="lockstep"))
    dev = plan.process("device_IV_theta5").plan
    assert dev.mode == "lockstep" and dev.period_s == 1e-3
    assert not plan.target.plan.realtime and plan.target.plan.device_mode == "lockstep"
    plan = plan_rig(load_rig("classical"), tmp_path, LaunchOptions(token="t", inject="drop=0.1"))
    assert plan.target.plan.inject == "drop=0.1"
    ctl = plan.process("controller").plan
    assert ctl.inject == "drop=0.1" and ctl.node_name == "controller"


def _stand_in(plan, name, code):
    """Replace a process's command by a Python one-liner."""
    procs = tuple(replace(p, argv=(sys.executable, "-c", code)) if p.name == name else p
                  for p in plan.processes)
    return replace(plan, processes=procs)


def test_a_node_that_fails_is_named_with_its_stderr(tmp_path):
    plan = plan_rig(load_rig("classical"), tmp_path, LaunchOptions(token="t", grace_s=1.0,
                                                                   ready_timeout_s=20))
    plan = _stand_in(plan, "controller",
                     "import sys; print('cannot reach the target: boom', file=sys.stderr); "
                     "sys.exit(7)")
    plan = _stand_in(plan, "target", "import time; time.sleep(30)")
    launcher = Launcher(plan)
    t0 = time.monotonic()
    with pytest.raises(LaunchError) as exc:
        launcher.start()
    msg = str(exc.value)
    assert "'controller'" in msg and "exit code 7" in msg and "boom" in msg
    assert time.monotonic() - t0 < 15
    # everything was stopped: the stand-in target too
    assert launcher.nodes["target"].returncode is not None
    assert (tmp_path / "controller.err").read_text().strip().endswith("boom")


def test_a_missing_ready_line_times_out_naming_the_node(tmp_path):
    plan = plan_rig(load_rig("sil"), tmp_path, LaunchOptions(token="t", grace_s=1.0,
                                                             ready_timeout_s=1.5))
    plan = _stand_in(plan, "target", "import time; print('not json', flush=True); "
                     "time.sleep(30)")
    with pytest.raises(LaunchError, match=r"'target'.*did not report READY in time"):
        Launcher(plan).start()


def _stand_in_ready(plan, name):
    """`name` prints READY and stays up."""
    return _stand_in(plan, name, "import json, time; print(json.dumps({'ready': True}), "
                     "flush=True); time.sleep(30)")


def _stand_in_target_not_ready(plan, error, missing):
    """The target reports that `missing` did not come up, with `error`."""
    line = json.dumps({"ready": False, "error": error, "missing": missing})
    return _stand_in(plan, "target", f"print({line!r}, flush=True)")


def test_the_target_blames_the_missing_node(tmp_path):
    plan = plan_rig(load_rig("classical"), tmp_path, LaunchOptions(token="t", grace_s=1.0))
    plan = _stand_in_ready(plan, "controller")
    plan = _stand_in_target_not_ready(plan, "controller node did not answer a ping",
                                      ["controller"])
    with pytest.raises(LaunchError, match=r"node\(s\) \['controller'\] did not come up"):
        Launcher(plan).start()


def test_a_device_node_missing_on_several_channels_is_named_once(tmp_path):
    """The target names the node of each silent channel: one 4-channel node, named once."""
    plan = plan_rig(load_rig("prototyping"), tmp_path, LaunchOptions(token="t", grace_s=1.0))
    plan = _stand_in_ready(plan, "controller")
    plan = _stand_in(plan, "drive_IV", "import sys, time; print('no counts', file=sys.stderr, "
                     "flush=True); time.sleep(30)")
    plan = _stand_in_target_not_ready(plan, "no counts on channel(s) 0, 1, 2, 3",
                                      ["drive_IV"] * 4)
    with pytest.raises(LaunchError) as exc:
        Launcher(plan).start()
    msg = str(exc.value)
    assert "node(s) ['drive_IV'] did not come up" in msg
    assert msg.count("--- drive_IV") == 1 and "no counts" in msg


def test_describe_exit():
    assert describe_exit(None) == "running" and describe_exit(0) == "exit code 0"
    assert describe_exit(-9) == "killed by SIGKILL"
