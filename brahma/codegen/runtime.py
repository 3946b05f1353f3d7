"""Python handles on loaded units: the model struct allocated once, its arrays as NumPy views
(no copies), parameter blocks written into the back buffer and committed."""

from __future__ import annotations

from dataclasses import fields
from typing import Any

import numpy as np

from brahma.codegen.build import Loaded

_CTYPES = {"double": np.float64, "int64_t": np.int64, "int": np.intc, "uint64_t": np.uint64}


def view(ffi: Any, field: Any) -> np.ndarray:
    """A NumPy view of a C array field (any rank)."""
    t = ffi.typeof(field)
    shape = []
    while t.kind == "array":
        shape.append(t.length)
        t = t.item
    return np.frombuffer(ffi.buffer(field), dtype=_CTYPES[t.cname]).reshape(shape)


def write_struct(ffi: Any, target: Any, values: Any) -> None:
    """Copy a dataclass of numbers and arrays into the C struct `target` (same field names)."""
    for f in fields(values):
        v = getattr(values, f.name)
        if isinstance(v, np.ndarray):
            view(ffi, getattr(target, f.name))[...] = v
        else:
            setattr(target, f.name, v)


class Model:
    """A unit's model struct `<P>_M`: init, step, the back parameter buffer, terminate."""

    def __init__(self, loaded: Loaded, params: Any) -> None:
        self.loaded = loaded
        self.ffi, self.lib = loaded.ffi, loaded.lib
        self.prefix = loaded.unit.name
        self.m = self.ffi.new(f"{self.prefix}_M *")
        p = self.ffi.new(f"{self.prefix}_P *")
        write_struct(self.ffi, p, params)
        self._call("init", self.m, p)

    def _call(self, name: str, *args: Any) -> Any:
        return getattr(self.lib, f"{self.prefix}_{name}")(*args)

    def __getitem__(self, name: str) -> np.ndarray:
        """A signal or state array of the model struct, as a writable view."""
        return view(self.ffi, getattr(self.m, name))

    def step(self) -> None:
        self._call("step", self.m)

    def write_params(self, params: Any, commit: bool = True) -> None:
        """Write a whole block into the back buffer; commit: switch at the next step."""
        write_struct(self.ffi, self._call("params_back", self.m), params)
        if commit:
            self._call("params_commit", self.m)

    @property
    def active_params(self) -> Any:
        return self.m.params[self.m.active]

    def terminate(self) -> None:
        self._call("terminate", self.m)
