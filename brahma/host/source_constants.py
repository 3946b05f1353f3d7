"""Module-level constants read from a module's source, without importing the module.

The `brahma` subcommands build their parsers from a few constants of heavy modules (choices and
help texts: `brahma.model.plant.COUPLINGS` sits in a module that imports Pinocchio,
`brahma.host.client.TOKEN_ENV` in one that imports Zenoh and SciPy). `constant(module, name)`
parses the module's file (`ast`; nothing of it runs) and evaluates the one module-level binding
of `name`: a literal (`ast.literal_eval`), another name of that module, a name it imports with
`from M import NAME` (followed into M), or `MappingProxyType(...)` of one of these. Anything
else, or a name bound more than once, is a `LookupError` naming the module and the constant, so
the constant stays defined in one place and a change of its form fails loudly.
"""

from __future__ import annotations

import ast
import importlib.util
from collections.abc import Iterator
from functools import cache
from types import MappingProxyType
from typing import Any


@cache
def _parsed(module: str) -> tuple[str, tuple[ast.stmt, ...]]:
    """(the module's package, its top-level statements)."""
    spec = importlib.util.find_spec(module)  # imports the parent packages only
    source = spec.loader.get_source(module) if spec and spec.loader else None
    if spec is None or source is None:
        raise LookupError(f"{module}: no Python source to read constants from")
    return spec.parent, tuple(ast.parse(source, filename=spec.origin or module).body)


def _module_level(body: tuple[ast.stmt, ...] | list[ast.stmt]) -> Iterator[ast.stmt]:
    """The statements that run at import, into if/try/with blocks (not into defs)."""
    for stmt in body:
        yield stmt
        if isinstance(stmt, ast.If | ast.Try | ast.With):
            for block in (stmt.body, getattr(stmt, "orelse", []), getattr(stmt, "finalbody", []),
                          *(h.body for h in getattr(stmt, "handlers", []))):
                yield from _module_level(block)


def _binds(stmt: ast.stmt, name: str) -> bool:
    if isinstance(stmt, ast.Assign):
        return any(isinstance(t, ast.Name) and t.id == name for t in stmt.targets)
    if isinstance(stmt, ast.AnnAssign | ast.AugAssign):
        return isinstance(stmt.target, ast.Name) and stmt.target.id == name
    if isinstance(stmt, ast.ImportFrom | ast.Import):
        return any((a.asname or a.name) == name for a in stmt.names)
    if isinstance(stmt, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
        return stmt.name == name
    return False


def _evaluate(module: str, name: str, node: ast.AST, seen: frozenset[tuple[str, str]]) -> Any:
    if isinstance(node, ast.Assign | ast.AnnAssign) and node.value is not None:
        return _evaluate(module, name, node.value, seen)
    if isinstance(node, ast.Name):
        return _constant(module, node.id, seen)
    if isinstance(node, ast.ImportFrom):
        source = importlib.util.resolve_name("." * node.level + (node.module or ""),
                                             _parsed(module)[0])
        alias = next(a for a in node.names if (a.asname or a.name) == name)
        return _constant(source, alias.name, seen)
    if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
            and node.func.id == "MappingProxyType" and len(node.args) == 1 and not node.keywords):
        return MappingProxyType(_evaluate(module, name, node.args[0], seen))
    if isinstance(node, ast.expr):
        try:
            return ast.literal_eval(node)
        except ValueError:
            pass
    raise LookupError(f"{module}.{name}: not a literal constant (line "
                      f"{getattr(node, 'lineno', '?')}: {type(node).__name__}); it cannot be "
                      f"read without importing {module}")


def _constant(module: str, name: str, seen: frozenset[tuple[str, str]]) -> Any:
    where = f"{module}.{name}"
    if (module, name) in seen:
        raise LookupError(f"{where}: defined in terms of itself")
    found = [s for s in _module_level(_parsed(module)[1]) if _binds(s, name)]
    if not found:
        raise LookupError(f"{where}: {module} has no module-level binding of {name!r}")
    if len(found) > 1:
        lines = ", ".join(str(s.lineno) for s in found)
        raise LookupError(f"{where}: bound more than once (lines {lines}); not a constant")
    return _evaluate(module, name, found[0], seen | {(module, name)})


def constant(module: str, name: str) -> Any:
    """The value of the module-level constant `name` of `module` (a dotted module name), read
    from its source (see the module docstring); `LookupError` if it is not such a constant."""
    return _constant(module, name, frozenset())
