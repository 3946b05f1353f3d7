"""The thesis reproductions run the project's rigs (issue 11, "one rig model for every run"): no
module under brahma/experiments/ defines an executive task (a class with a `step(self, tick,
t)` method, or a subclass of `brahma.rt`'s `Task` or `FunctionTask`), makes one from a function
(`FunctionTask(...)`) or builds its own `Executive`; a rig is a diagram of `brahma.blocks` (or
the production target). The source is parsed (`ast`), not imported."""

from __future__ import annotations

import ast
from pathlib import Path

EXPERIMENTS = Path(__file__).resolve().parents[2] / "brahma" / "experiments"
TASK_ARGS = ["self", "tick", "t"]
RT_MODULES = ("brahma.rt", "brahma.rt.executive", "brahma.rt.task")
TASK_CLASSES = ("Task", "FunctionTask")


def _names(tree: ast.Module, wanted: tuple[str, ...]) -> set[str]:
    """Names this module binds to `brahma.rt`'s `wanted` (the names themselves, or aliases)."""
    names = set(wanted)
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module in RT_MODULES:
            names |= {a.asname or a.name for a in node.names if a.name in wanted}
    return names


def _called(node: ast.expr) -> str | None:
    """The name a call or a base class refers to: `f` of f(...) or of mod.f(...)."""
    return node.id if isinstance(node, ast.Name) else node.attr if isinstance(
        node, ast.Attribute) else None


def own_tasks(source: str, where: str) -> list[str]:
    """Each task class and each `Executive(...)` call in `source`, as "where:line: what"."""
    tree = ast.parse(source)
    executive, tasks = _names(tree, ("Executive",)), _names(tree, TASK_CLASSES)
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ClassDef):
            found += [f"{where}:{node.lineno}: class {node.name} is a task ({_called(b)})"
                      for b in node.bases if _called(b) in tasks]
            for item in node.body:
                if isinstance(item, ast.FunctionDef | ast.AsyncFunctionDef) and \
                        item.name == "step" and [a.arg for a in item.args.args] == TASK_ARGS:
                    found.append(f"{where}:{item.lineno}: class {node.name} has a task's "
                                 "step(self, tick, t)")
        elif isinstance(node, ast.Call):
            name = _called(node.func)
            if name in executive:
                found.append(f"{where}:{node.lineno}: builds its own Executive ({name}(...))")
            elif name in tasks:
                found.append(f"{where}:{node.lineno}: makes its own task ({name}(...))")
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
from brahma.rt.task import FunctionTask as Fn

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

class Motor(rt.Task):
    pass

class Logger(Fn):
    pass

def more():
    rt.FunctionTask("log", print)
'''
    assert own_tasks(source, "m.py") == [
        "m.py:15: builds its own Executive (Ex(...))",
        "m.py:16: builds its own Executive (Executive(...))",
        "m.py:19: class Motor is a task (Task)",
        "m.py:22: class Logger is a task (Fn)",
        "m.py:26: makes its own task (FunctionTask(...))",
        "m.py:7: class PlantTask has a task's step(self, tick, t)",
    ]
