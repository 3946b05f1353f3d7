"""The `brahma` command line builds its parser, and shows every command's --help, without the
heavy libraries the commands use (they are imported when a command runs). The constants its
parsers show live in small standard-library-only modules, which their heavy owners import (one
definition, re-exported)."""

from __future__ import annotations

import ast
import contextlib
import importlib
import inspect
import io
import json
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

from brahma.host import cli, commands

# top-level packages that cost 0.1-2 s of imports each; no parser needs them
HEAVY = ("pinocchio", "zenoh", "matplotlib", "scipy", "control", "mujoco", "starlette",
         "uvicorn", "sympy", "numpy", "mcap")
COMMANDS = ("codegen", "controller", "dashboard", "design", "device", "export", "ext",
            "linearize", "log", "reproduce", "run", "target")
# (heavy owner, constant a parser shows, the light module that defines it)
LIGHT_CONSTANTS = (
    ("brahma.model.plant", "COUPLINGS", "brahma.model.choices"),
    ("brahma.model.plant", "ARMATURES", "brahma.model.choices"),
    ("brahma.model.params", "FINGERS", "brahma.model.choices"),
    ("brahma.sim.integrators", "METHODS", "brahma.sim.choices"),
    ("brahma.hil.scenario", "REFERENCE_KINDS", "brahma.hil.scenario_choices"),
    ("brahma.hil.scenario", "INTEGRATORS", "brahma.hil.scenario_choices"),
    ("brahma.hil.external.server", "DEFAULT_PORT", "brahma.hil.external.defaults"),
    ("brahma.host.client", "TOKEN_ENV", "brahma.host.client_defaults"),
    ("brahma.hil.launcher", "LaunchOptions", "brahma.hil.plan"),
    ("brahma.hil.nodes.controller", "ControllerPlan", "brahma.hil.plan"),
    ("brahma.hil.nodes.device", "DevicePlan", "brahma.hil.plan"),
    ("brahma.hil.nodes.target", "TargetPlan", "brahma.hil.plan"),
    ("brahma.hil.plan", "Plan", "brahma.hil.plan_codec"),
    ("brahma.hil.rig", "TARGET_ID", "brahma.hil.defaults"),
    ("brahma.hil.scenario", "BASE_RATE_HZ", "brahma.hil.defaults"),
    ("brahma.control.eigsets", "THESIS_EIGENVALUE_SETS", "brahma.control.choices"),
    ("brahma.host.dashboard", "Scope", "brahma.host.scopes"),
    ("brahma.host.dashboard", "DEFAULT_SCOPES", "brahma.host.scopes"),
)

# in a fresh interpreter (argv: HEAVY as JSON, a module to import first or "", then brahma's
# arguments): build the parser (and parse the arguments, e.g. a command's --help), then report
# the heavy modules and the experiment chapters that got imported
PROBE = """
import contextlib, importlib, io, json, sys
if sys.argv[2]:
    importlib.import_module(sys.argv[2])
import brahma.host.cli
parser = brahma.host.cli.build_parser()
out, code = io.StringIO(), None
if sys.argv[3:]:
    with contextlib.redirect_stdout(out):
        try:
            parser.parse_args(sys.argv[3:])
        except SystemExit as e:
            code = e.code
heavy = set(json.loads(sys.argv[1]))
loaded = sorted(m for m in sys.modules
                if m.split(".")[0] in heavy or m.startswith("brahma.experiments."))
print(json.dumps({"loaded": loaded, "code": code, "help": out.getvalue()}))
"""


def probe(*argv: str, first: str = "") -> dict:
    done = subprocess.run([sys.executable, "-c", PROBE, json.dumps(HEAVY), first, *argv],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def test_build_parser_imports_no_heavy_module() -> None:
    assert probe()["loaded"] == []


def test_the_probe_sees_heavy_imports() -> None:
    # the probe itself can fail: a heavy module imported in its interpreter is seen
    loaded = probe("dashboard", "--help", first="brahma.host.dashboard")["loaded"]
    assert "starlette" in loaded and "numpy" in loaded


@pytest.mark.parametrize("command", COMMANDS)
def test_command_help_imports_no_heavy_module(command: str) -> None:
    r = probe(command, "--help")
    assert r["code"] == 0
    assert r["help"].startswith(f"usage: brahma {command} ")
    assert r["loaded"] == []


def test_every_command_module_is_checked() -> None:
    assert [m.name for m in pkgutil.iter_modules(commands.__path__)] == list(COMMANDS)


def run_brahma(*argv: str) -> subprocess.CompletedProcess:
    script = Path(sys.executable).with_name("brahma")  # the console script of this venv
    if not script.is_file():
        pytest.skip(f"no console script {script} (brahma not installed in this environment)")
    return subprocess.run([str(script), *argv], capture_output=True, text=True, timeout=120)


def test_brahma_help_lists_every_command() -> None:
    r = run_brahma("--help")
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("usage: brahma ")
    listed = [line.split()[0] for line in r.stdout.splitlines() if line.startswith("    ")
              and not line.startswith("     ")]  # argparse's subcommand rows
    assert listed == list(COMMANDS)


@pytest.mark.parametrize("argv", [("log", "--help"), ("target", "--help"), ("ext", "--help"),
                                  ("ext", "status", "--help"), ("dashboard", "--help")])
def test_brahma_command_help(argv: tuple[str, ...]) -> None:
    r = run_brahma(*argv)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith(f"usage: brahma {' '.join(argv[:-1])} ")


def test_dashboard_help_lists_the_default_scopes() -> None:
    from brahma.host.scopes import DEFAULT_SCOPES

    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit):
        cli.build_parser().parse_args(["dashboard", "--help"])
    text = " ".join(out.getvalue().split())  # argparse wraps the help
    for s in DEFAULT_SCOPES:
        assert f"{s.title}:{','.join(s.signals)}" in text


LIGHT_PROBE = """
import importlib, json, sys
before = set(sys.modules)
for name in json.loads(sys.argv[1]):
    importlib.import_module(name)
print(json.dumps(sorted(set(sys.modules) - before)))
"""


def test_light_modules_import_only_the_standard_library() -> None:
    light = sorted({m for _, _, m in LIGHT_CONSTANTS})
    done = subprocess.run([sys.executable, "-c", LIGHT_PROBE, json.dumps(light)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    new = json.loads(done.stdout)
    assert set(light) <= set(new)  # the probe saw them
    foreign = [m for m in new if m.split(".")[0] not in (*sys.stdlib_module_names, "brahma")]
    assert foreign == []
    # and of brahma, only packages, the light modules and the dependency-free base modules
    assert sorted(m for m in new if m.startswith("brahma.") and m not in light
                  and not hasattr(importlib.import_module(m), "__path__")) == [
        "brahma.errors", "brahma.rates"]


def bindings(module: str, name: str) -> list[ast.stmt]:
    """The top-level statements of `module`'s source that bind `name`."""
    found = []
    for stmt in ast.parse(inspect.getsource(importlib.import_module(module))).body:
        if isinstance(stmt, ast.Assign | ast.AnnAssign):
            targets = stmt.targets if isinstance(stmt, ast.Assign) else [stmt.target]
            bound = [t.id for t in targets if isinstance(t, ast.Name)]
        elif isinstance(stmt, ast.ImportFrom | ast.Import):
            bound = [a.asname or a.name for a in stmt.names]
        elif isinstance(stmt, ast.ClassDef | ast.FunctionDef):
            bound = [stmt.name]
        else:
            bound = []
        if name in bound:
            found.append(stmt)
    return found


@pytest.mark.parametrize(("owner", "name", "light"), LIGHT_CONSTANTS,
                         ids=[f"{o}.{n}" for o, n, _ in LIGHT_CONSTANTS])
def test_owner_reexports_the_light_definition(owner: str, name: str, light: str) -> None:
    # the owner's name is the light module's object, bound once, by importing it from there (an
    # equal copy in the owner could drift from what the parsers show)
    assert getattr(importlib.import_module(owner), name) is \
        getattr(importlib.import_module(light), name)
    found = bindings(owner, name)
    assert len(found) == 1, f"{owner} binds {name} {len(found)} times"
    assert isinstance(found[0], ast.ImportFrom) and found[0].module == light, \
        f"{owner}.{name} is not imported from {light} (line {found[0].lineno})"
