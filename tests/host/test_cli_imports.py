"""The `brahma` command line builds its parser without the heavy libraries the commands use
(they are imported when a command runs), and the constants its parsers read from module sources
(`brahma.host.source_constants`) are the modules' own values."""

from __future__ import annotations

import contextlib
import importlib
import io
import json
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

from brahma.host import cli, commands, source_constants
from brahma.host.source_constants import constant

# top-level packages that cost 0.1-2 s of imports each; no parser needs them
HEAVY = ("pinocchio", "zenoh", "matplotlib", "scipy", "control", "mujoco", "starlette",
         "uvicorn", "sympy", "numpy", "mcap")
COMMANDS = ("controller", "dashboard", "design", "device", "export", "ext", "linearize", "log",
            "reproduce", "run", "target")
# `brahma dashboard --help` lists brahma.host.dashboard's DEFAULT_SCOPES (objects, not literals),
# so that help imports the dashboard module; parsing its options does not
HELP_IMPORTS_HEAVY = {"dashboard"}

# in a fresh interpreter (argv: HEAVY as JSON, then brahma's arguments): build the parser (and
# parse the arguments, e.g. a command's --help), then report the heavy modules and the
# experiment chapters that got imported
PROBE = """
import contextlib, io, json, sys
import brahma.host.cli
parser = brahma.host.cli.build_parser()
out, code = io.StringIO(), None
if sys.argv[2:]:
    with contextlib.redirect_stdout(out):
        try:
            parser.parse_args(sys.argv[2:])
        except SystemExit as e:
            code = e.code
heavy = set(json.loads(sys.argv[1]))
loaded = sorted(m for m in sys.modules
                if m.split(".")[0] in heavy or m.startswith("brahma.experiments."))
print(json.dumps({"loaded": loaded, "code": code, "help": out.getvalue()}))
"""


def probe(*argv: str) -> dict:
    done = subprocess.run([sys.executable, "-c", PROBE, json.dumps(HEAVY), *argv],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def test_build_parser_imports_no_heavy_module() -> None:
    assert probe()["loaded"] == []


def test_the_probe_sees_heavy_imports() -> None:
    # the probe itself can fail: running a command's --help that imports them is seen
    assert "starlette" in probe("dashboard", "--help")["loaded"]


@pytest.mark.parametrize("command", sorted(set(COMMANDS) - HELP_IMPORTS_HEAVY))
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
    from brahma.host.dashboard import DEFAULT_SCOPES

    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit):
        cli.build_parser().parse_args(["dashboard", "--help"])
    text = " ".join(out.getvalue().split())  # argparse wraps the help
    for s in DEFAULT_SCOPES:
        assert f"{s.title}:{','.join(s.signals)}" in text


def test_constants_read_by_the_parsers_are_the_modules_values(monkeypatch) -> None:
    seen: list[tuple[str, str]] = []
    lookup = source_constants._constant

    def recording(module: str, name: str, stack: frozenset) -> object:
        seen.append((module, name))
        return lookup(module, name, stack)

    monkeypatch.setattr(source_constants, "_constant", recording)
    cli.build_parser()
    assert ("brahma.model.plant", "COUPLINGS") in seen
    assert ("brahma.sim.integrators", "METHODS") in seen  # via scenario's INTEGRATORS = METHODS
    for module, name in sorted(set(seen)):
        assert constant(module, name) == getattr(importlib.import_module(module), name), \
            f"{module}.{name}"


SAMPLE = '''
"""A module the lookup reads but must never run."""
from types import MappingProxyType
from json import JSONDecodeError as ALIAS_OF_CLASS
from string import digits as DIGITS

raise RuntimeError("imported")

NUMBERS = (1, 2.5, -3, "x", None)
NESTED = {"a": [1, 2], "b": {"c": (3,)}}
SAME = NUMBERS
FROZEN = MappingProxyType({"k": "v"})
TYPED: tuple[str, ...] = ("t",)
TWICE = 1
if DIGITS:
    TWICE = 2
CALL = sum((1, 2))
SELF = SELF
ANNOTATED_ONLY: int


def FUNC():
    HIDDEN = 1
'''


@pytest.fixture
def sample(tmp_path, monkeypatch) -> str:
    (tmp_path / "brahma_cli_sample.py").write_text(SAMPLE)
    monkeypatch.syspath_prepend(str(tmp_path))
    yield "brahma_cli_sample"
    assert "brahma_cli_sample" not in sys.modules


def test_lookup_evaluates_literals_names_and_imports(sample: str) -> None:
    assert constant(sample, "NUMBERS") == (1, 2.5, -3, "x", None)
    assert constant(sample, "NESTED") == {"a": [1, 2], "b": {"c": (3,)}}
    assert constant(sample, "SAME") == (1, 2.5, -3, "x", None)
    assert dict(constant(sample, "FROZEN")) == {"k": "v"}
    assert constant(sample, "TYPED") == ("t",)
    assert constant(sample, "DIGITS") == "0123456789"  # followed into the string module's source


def line(text: str) -> int:
    return SAMPLE.splitlines().index(text) + 1


@pytest.mark.parametrize(("name", "message"), [
    ("TWICE", f"TWICE: bound more than once (lines {line('TWICE = 1')}, "
              f"{line('    TWICE = 2')})"),
    ("CALL", f"CALL: not a literal constant (line {line('CALL = sum((1, 2))')}: Call)"),
    ("SELF", "SELF: defined in terms of itself"),
    ("ANNOTATED_ONLY", f"ANNOTATED_ONLY: not a literal constant (line "
                       f"{line('ANNOTATED_ONLY: int')}: AnnAssign)"),
    ("FUNC", f"FUNC: not a literal constant (line {line('def FUNC():')}: FunctionDef)"),
    ("HIDDEN", "brahma_cli_sample has no module-level binding of 'HIDDEN'"),
    # followed into json, then json.decoder (a relative import), to a class
    ("ALIAS_OF_CLASS", "json.decoder.JSONDecodeError: not a literal constant"),
])
def test_lookup_refuses_what_is_not_a_constant(sample: str, name: str, message: str) -> None:
    with pytest.raises(LookupError) as e:
        constant(sample, name)
    assert message in str(e.value)


def test_lookup_of_a_module_without_source() -> None:
    with pytest.raises(LookupError, match="no Python source"):
        constant("sys", "maxsize")
    with pytest.raises(LookupError, match="no Python source"):
        constant("brahma.no_such_module", "X")
