"""The `brahma` import graph from the source, parsed with `ast` (nothing is imported), and the
two checks on it that `tests/test_layers.py` runs: imports between layers point downward only,
and no import cycle.

An `Import` is one edge: the importing module, the imported `brahma` module, where, and how it
is deferred (inside a function: at call time; under `if TYPE_CHECKING:`: never at run time).
"""

from __future__ import annotations

import ast
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path

ROOT = "brahma"
TOP_LAYER = "base"  # brahma/__init__.py and TOP_MODULES: below every package
TOP_MODULES = ("errors", "files", "rates")  # brahma/errors.py, files.py, rates.py


@dataclass(frozen=True)
class Import:
    source: str  # the importing module, e.g. "brahma.hil.launcher"
    target: str  # the imported module (the most specific one that exists)
    where: str  # "path:line"
    deferred: bool = False  # inside a function
    type_only: bool = False  # under `if TYPE_CHECKING:`


# ----------------------------------------------------------------------------- scanning

def module_names(package_dir: Path) -> dict[str, Path]:
    """Every module under `package_dir` (a package named as its folder) -> its file."""
    out: dict[str, Path] = {}
    for path in sorted(package_dir.rglob("*.py")):
        parts = path.relative_to(package_dir.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _resolve(name: str, known: Iterable[str]) -> str:
    """`name` or its longest prefix that is a known module."""
    known = set(known)
    parts = name.split(".")
    while len(parts) > 1 and ".".join(parts) not in known:
        parts.pop()
    return ".".join(parts)


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _dynamic_name(call: ast.Call) -> str | None:
    """The constant module name (or f-string's constant prefix) of an `import_module` call."""
    f = call.func
    name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", None)
    if name not in ("import_module", "__import__") or not call.args:
        return None
    arg = call.args[0]
    if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
        return arg.value
    if isinstance(arg, ast.JoinedStr) and arg.values and isinstance(arg.values[0], ast.Constant):
        return str(arg.values[0].value).rstrip(".")
    return None


class _Visitor(ast.NodeVisitor):
    def __init__(self, module: str, is_package: bool, where: str, known: set[str]) -> None:
        self.module, self.where, self.known = module, where, known
        self.package = module if is_package else module.rpartition(".")[0]
        self.found: list[Import] = []
        self._depth = 0  # functions we are in
        self._typing = 0  # TYPE_CHECKING blocks we are in

    def _add(self, name: str, node: ast.AST) -> None:
        if name != ROOT and not name.startswith(ROOT + "."):
            return
        self.found.append(Import(self.module, _resolve(name, self.known),
                                 f"{self.where}:{node.lineno}", self._depth > 0,
                                 self._typing > 0))

    def _function(self, node: ast.AST) -> None:
        self._depth += 1
        self.generic_visit(node)
        self._depth -= 1

    visit_FunctionDef = visit_AsyncFunctionDef = visit_Lambda = _function

    def visit_If(self, node: ast.If) -> None:
        if not _is_type_checking(node.test):
            self.generic_visit(node)
            return
        self._typing += 1
        for child in node.body:
            self.visit(child)
        self._typing -= 1
        for child in node.orelse:
            self.visit(child)

    def visit_Import(self, node: ast.Import) -> None:
        for alias in node.names:
            self._add(alias.name, node)

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        base = node.module or ""
        if node.level:  # relative: from the package, one level up per extra dot
            pkg = self.package.split(".")
            pkg = pkg[: len(pkg) - (node.level - 1)]
            base = ".".join([*pkg, base] if base else pkg)
        for alias in node.names:  # `from pkg import module` imports pkg.module
            sub = f"{base}.{alias.name}"
            self._add(sub if sub in self.known else base, node)

    def visit_Call(self, node: ast.Call) -> None:
        name = _dynamic_name(node)
        if name:
            self._add(name, node)
        self.generic_visit(node)


def scan(package_dir: Path) -> list[Import]:
    """Every import of a `brahma` module in the package's source (module docstring)."""
    modules = module_names(package_dir)
    known = set(modules)
    out: list[Import] = []
    for module, path in modules.items():
        where = path.relative_to(package_dir.parent).as_posix()
        v = _Visitor(module, path.name == "__init__.py", where, known)
        v.visit(ast.parse(path.read_text(), filename=str(path)))
        out += v.found
    return out


# ----------------------------------------------------------------------------- checks

def layer_of(module: str) -> str:
    """The layer: the package under `brahma`, or TOP_LAYER for its top-level modules."""
    parts = module.split(".")
    if len(parts) == 1 or (len(parts) == 2 and parts[1] in TOP_MODULES):
        return TOP_LAYER
    return parts[1]


def ranks(order: Sequence[str | tuple[str, ...]]) -> dict[str, int]:
    """Layer -> rank, lowest first; a tuple is layers of one rank (they may not import each
    other)."""
    return {layer: i for i, group in enumerate(order)
            for layer in ((group,) if isinstance(group, str) else group)}


def layer_violations(imports: Iterable[Import], rank: Mapping[str, int]) -> list[str]:
    """Each import that does not point to its own layer or a lower one (TYPE_CHECKING ones
    too), and each module whose layer is not in the order."""
    out: list[str] = []
    for imp in imports:
        src, dst = layer_of(imp.source), layer_of(imp.target)
        unknown = [x for x in (src, dst) if x not in rank]
        if unknown:
            out.append(f"{imp.where}: layer {unknown[0]!r} is not in the layer order")
        elif src != dst and rank[dst] >= rank[src]:
            how = " (deferred)" if imp.deferred else " (TYPE_CHECKING)" if imp.type_only else ""
            out.append(f"{imp.where}: {imp.source} ({src}) imports {imp.target} ({dst}){how}")
    return sorted(set(out))


def _components(graph: Mapping[str, set[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp: list[str] = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def _cycle_through(start: str, graph: Mapping[str, set[str]], comp: set[str]) -> list[str]:
    """A shortest path start -> ... -> start inside one component (breadth first)."""
    prev: dict[str, str] = {}
    frontier = [start]
    while frontier:
        nxt: list[str] = []
        for v in frontier:
            for w in sorted(graph[v] & comp):
                if w == start:
                    path = [v]
                    while path[-1] != start:
                        path.append(prev[path[-1]])
                    return [*reversed(path), start]
                if w not in prev:
                    prev[w] = v
                    nxt.append(w)
        frontier = nxt
    return [start]


def import_cycles(imports: Iterable[Import], deferred: bool = True) -> list[str]:
    """Each import cycle among run-time imports (module-level ones, and with `deferred` those
    in functions too; never TYPE_CHECKING ones), as "a -> b (where) -> a  [component]"."""
    imports = [i for i in imports if not i.type_only and (deferred or not i.deferred)
               and i.source != i.target]
    graph: dict[str, set[str]] = {}
    where: dict[tuple[str, str], str] = {}
    for imp in imports:
        graph.setdefault(imp.source, set()).add(imp.target)
        graph.setdefault(imp.target, set())
        where.setdefault((imp.source, imp.target), imp.where)
    out: list[str] = []
    for comp in _components(graph):
        if len(comp) > 1:
            path = _cycle_through(comp[0], graph, set(comp))
            hops = " -> ".join(f"{b} ({where[a, b]})" for a, b in pairwise(path))
            out.append(f"{path[0]} -> {hops}  [component: {', '.join(comp)}]")
    return out
