"""Compile generated units with the system C compiler and load them through cffi (ABI mode).

The shared library is cached under `cache_dir` (default `$BRAHMA_CODEGEN_CACHE`, else
`~/.cache/brahma/codegen`) in a file named by the SHA-256 of the compiler's path and version,
the flags and every source, so a changed model or flag rebuilds and an unchanged one loads.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

from brahma.codegen.errors import BuildError, CompilerNotFoundError
from brahma.codegen.unit import CUnit

CANDIDATES = ("cc", "gcc", "clang")
# -ffp-contract=off: no fused multiply-add, so the C does the Python's roundings
FLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-fPIC")
WARNINGS = ("-Wall", "-Wextra", "-Werror", "-pedantic")


def find_compiler(name: str | None = None) -> str:
    """The path of the C compiler: `name`, else $CC, else the first of CANDIDATES on PATH."""
    wanted = [name] if name else [os.environ["CC"]] if os.environ.get("CC") else CANDIDATES
    for c in wanted:
        path = shutil.which(c)
        if path:
            return path
    where = os.environ.get("PATH", "")
    raise CompilerNotFoundError(
        f"no C compiler found: looked for {', '.join(repr(c) for c in wanted)} on PATH "
        f"({where or 'empty'}); install gcc or clang, or name one with CC=...")


@lru_cache(maxsize=8)
def compiler_version(path: str) -> str:
    done = subprocess.run([path, "--version"], capture_output=True, text=True, check=False)
    return done.stdout.splitlines()[0] if done.stdout else ""


def default_cache_dir() -> Path:
    env = os.environ.get("BRAHMA_CODEGEN_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "brahma" / "codegen"


def compile_check(unit: CUnit, compiler: str | None = None,
                  flags: tuple[str, ...] = FLAGS + WARNINGS) -> str:
    """Compile `unit` to an object file only; returns the compiler's diagnostics (raises
    BuildError if it fails)."""
    cc = find_compiler(compiler)
    with tempfile.TemporaryDirectory(prefix="brahma-cc-") as tmp:
        d = Path(tmp)
        for name, text in unit.files.items():
            (d / name).write_text(text)
        done = subprocess.run([cc, *flags, "-c", f"{unit.name}.c", "-o", f"{unit.name}.o"],
                              cwd=d, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise BuildError(f"{Path(cc).name} failed on {unit.name}.c:\n{done.stderr}")
    return done.stderr


def build(unit: CUnit, cache_dir: Path | None = None, compiler: str | None = None,
          flags: tuple[str, ...] = FLAGS) -> Path:
    """The shared library of `unit`, built once per (compiler, flags, sources)."""
    cc = find_compiler(compiler)
    key = hashlib.sha256()
    for part in (cc, compiler_version(cc), *flags, *sorted(unit.files.items())):
        key.update(repr(part).encode())
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    lib = cache / f"{unit.name}-{key.hexdigest()[:20]}.so"
    if lib.is_file():
        return lib
    cache.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="brahma-cc-", dir=cache) as tmp:
        d = Path(tmp)
        for name, text in unit.files.items():
            (d / name).write_text(text)
        done = subprocess.run([cc, *flags, "-shared", f"{unit.name}.c", "-o", "out.so", "-lm"],
                              cwd=d, capture_output=True, text=True, check=False)
        if done.returncode != 0:
            raise BuildError(f"{Path(cc).name} failed on {unit.name}.c:\n{done.stderr}")
        os.replace(d / "out.so", lib)  # atomic: a concurrent build finds a whole file
    return lib


@dataclass(frozen=True)
class Loaded:
    """A built unit: cffi's `ffi` and the library `lib`, and where it was built."""

    unit: CUnit
    ffi: Any
    lib: Any
    path: Path


def load(unit: CUnit, cache_dir: Path | None = None, compiler: str | None = None) -> Loaded:
    """Build (or find in the cache) and dlopen `unit`."""
    import cffi

    path = build(unit, cache_dir, compiler)
    ffi = cffi.FFI()
    ffi.cdef(unit.cdef)
    return Loaded(unit=unit, ffi=ffi, lib=ffi.dlopen(str(path)), path=path)
