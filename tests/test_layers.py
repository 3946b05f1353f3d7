"""The layers of ../shared/DESIGN.md: imports point downward only, and there are no import
cycles (issue 11). The source is parsed, not imported (`helpers.import_graph`)."""

from pathlib import Path

from helpers.import_graph import Import, import_cycles, layer_violations, ranks, scan

PACKAGE = Path(__file__).resolve().parents[1] / "brahma"

# Lowest first; a tuple is one rank whose layers may not import each other. "base" is
# brahma/__init__.py, errors.py, files.py and rates.py. blocks and codegen may not exist yet.
ORDER = ("base", "model", ("control", "sim"), "rt", "io", "logs", "blocks", "codegen", "wire",
         "hil", "experiments", "host")
RANK = ranks(ORDER)


def _lines(found: list[str]) -> str:
    return "\n  " + "\n  ".join(found)


def test_the_scan_sees_the_package() -> None:
    imports = scan(PACKAGE)
    assert len(imports) > 500, "the scan found almost no imports: wrong folder?"
    assert any(i.deferred for i in imports) and any(i.type_only for i in imports)


def test_imports_point_downward() -> None:
    found = layer_violations(scan(PACKAGE), RANK)
    assert not found, f"imports from a lower layer to a higher one (order {ORDER}):{_lines(found)}"


def test_no_import_cycles() -> None:
    found = import_cycles(scan(PACKAGE))
    assert not found, f"import cycles:{_lines(found)}"


# ----------------------------------------------------------------------------- the checker

def _graph(edges: dict[str, list[str]], deferred: set[tuple[str, str]] = frozenset()
           ) -> list[Import]:
    return [Import(a, b, f"{a}:1", deferred=(a, b) in deferred)
            for a, targets in edges.items() for b in targets]


def test_checker_reports_upward_imports_and_cycles() -> None:
    imports = _graph({
        "brahma.model.a": ["brahma.model.b", "brahma.errors"],
        "brahma.model.b": ["brahma.model.c"],
        "brahma.model.c": ["brahma.model.a", "brahma.hil.rig"],  # a cycle, and up to hil
        "brahma.control.x": ["brahma.sim.y"],  # one rank: not allowed either
        "brahma.hil.rig": ["brahma.host.cli"],  # up, in a function
        "brahma.host.cli": ["brahma.hil.rig", "brahma.gadgets.z"],  # a layer not in the order
    }, deferred={("brahma.hil.rig", "brahma.host.cli")})
    assert layer_violations(imports, RANK) == [
        "brahma.control.x:1: brahma.control.x (control) imports brahma.sim.y (sim)",
        "brahma.hil.rig:1: brahma.hil.rig (hil) imports brahma.host.cli (host) (deferred)",
        "brahma.host.cli:1: layer 'gadgets' is not in the layer order",
        "brahma.model.c:1: brahma.model.c (model) imports brahma.hil.rig (hil)",
    ]
    model = ("brahma.model.a -> brahma.model.b (brahma.model.a:1) -> brahma.model.c "
             "(brahma.model.b:1) -> brahma.model.a (brahma.model.c:1)  "
             "[component: brahma.model.a, brahma.model.b, brahma.model.c]")
    hil = ("brahma.hil.rig -> brahma.host.cli (brahma.hil.rig:1) -> brahma.hil.rig "
           "(brahma.host.cli:1)  [component: brahma.hil.rig, brahma.host.cli]")
    assert sorted(import_cycles(imports)) == [hil, model]
    assert import_cycles(imports, deferred=False) == [model]


def test_scanner_finds_every_kind_of_import(tmp_path: Path) -> None:
    files = {
        "__init__.py": "",
        "errors.py": "",
        "model/__init__.py": "",
        "model/b.py": "from brahma.model import a\n",
        "hil/rig.py": "",
        "host/cli.py": "",
        "host/commands/__init__.py": "",
        "model/a.py": (
            "import importlib\n"
            "from typing import TYPE_CHECKING\n"
            "from brahma.errors import BrahmaError\n"
            "from . import b\n"
            "from ..hil.rig import Rig\n"
            "if TYPE_CHECKING:\n"
            "    from brahma.hil import rig\n"
            "def f(name):\n"
            "    import brahma.host.cli\n"
            "    return importlib.import_module(f'brahma.host.commands.{name}')\n"),
    }
    for name, text in files.items():
        (tmp_path / "brahma" / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / "brahma" / name).write_text(text)
    found = {(i.target, i.where.rsplit(":", 1)[1], i.deferred, i.type_only)
             for i in scan(tmp_path / "brahma") if i.source == "brahma.model.a"}
    assert found == {
        ("brahma.errors", "3", False, False),
        ("brahma.model.b", "4", False, False),
        ("brahma.hil.rig", "5", False, False),
        ("brahma.hil.rig", "7", False, True),
        ("brahma.host.cli", "9", True, False),
        ("brahma.host.commands", "10", True, False),
    }
    imports = scan(tmp_path / "brahma")
    assert len(layer_violations(imports, RANK)) == 4  # hil x2, host x2
    assert [c.split("  [")[0] for c in import_cycles(imports)] == [
        "brahma.model.a -> brahma.model.b (brahma/model/a.py:4) -> brahma.model.a "
        "(brahma/model/b.py:1)"]
