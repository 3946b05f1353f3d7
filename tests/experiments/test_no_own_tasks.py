"""The thesis reproductions run the project's rigs (issue 11, "one rig model for every run"): no
module under brahma/experiments/ defines an executive task (a class with a `step(self, tick,
t)` method) or builds its own `Executive`; a rig is a diagram of `brahma.blocks` (or the
production target). The source is parsed (`ast`), not imported."""

from __future__ import annotations

import ast
from pathlib import Path

EXPERIMENTS = Path(__file__).resolve().parents[2] / "brahma" / "experiments"
TASK_ARGS = ["self", "tick", "t"]
EXECUTIVE_MODULES = ("brahma.rt", "brahma.rt.executive")


def _executive_names(tree: ast.Module) -> set[str]:
    """Names this module binds to `brahma.rt`'s Executive (`Executive`, or an alias)."""
    names = {"Executive"}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module in EXECUTIVE_MODULES:
            names |= {a.asname or a.name for a in node.names if a.name == "Executive"}
    return names


def own_tasks(source: str, where: str) -> list[str]:
    """Each task class and each `Executive(...)` call in `source`, as "where:line: what"."""
    tree = ast.parse(source)
    executive = _executive_names(tree)
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ClassDef):
            for item in node.body:
                if isinstance(item, ast.FunctionDef | ast.AsyncFunctionDef) and \
                        item.name == "step" and [a.arg for a in item.args.args] == TASK_ARGS:
                    found.append(f"{where}:{item.lineno}: class {node.name} has a task's "
                                 "step(self, tick, t)")
        elif isinstance(node, ast.Call):
            f = node.func
            name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(
                f, ast.Attribute) else None
            if name in executive:
                found.append(f"{where}:{node.lineno}: builds its own Executive ({name}(...))")
    return sorted(found)


def test_no_experiment_defines_a_task_or_builds_an_executive() -> None:
    files = sorted(EXPERIMENTS.rglob("*.py"))
    assert len(files) > 20, "the scan found almost no experiment modules: wrong folder?"
    found = [hit for p in files
             for hit in own_tasks(p.read_text(), str(p.relative_to(EXPERIMENTS.parent)))]
    assert not found, "experiments with their own tasks or executive:\n  " + "\n  ".join(found)


def test_the_checker_finds_tasks_and_executives_and_passes_blocks() -> None:
    source = '''
from brahma.rt import Executive as Ex
import brahma.rt as rt

class PlantTask:
    def step(self, tick, t):
        pass

class SomeBlock:
    def step(self, ctx, state):
        pass

def run():
    Ex(None)
    rt.Executive(None)
    Executive = None
'''
    assert own_tasks(source, "m.py") == [
        "m.py:14: builds its own Executive (Ex(...))",
        "m.py:15: builds its own Executive (Executive(...))",
        "m.py:6: class PlantTask has a task's step(self, tick, t)",
    ]
