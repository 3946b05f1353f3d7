"""The linear plant model x' = A x + B u, y = C x + D u (Eq. 4.1-4.2) and its `.npz` file.

File format (written by `brahma linearize`, read by `brahma design`): a NumPy `.npz` with
  A (n x n), B (n x m), C (p x n), D (p x m): float arrays;
  state_names (n), input_names (m), output_names (p): string arrays;
  E (m x n), optional: the tracked outputs w = E x (Eq. 4.4).
Rule for the tracked outputs when `E` is absent: E = C[:m], i.e. the first m outputs are the
tracked joint angles (the thesis's output order: 12 angles, then 12 rates). This needs p >= m.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from brahma.errors import ConfigError
from brahma.files import read_npz

_MATRICES = ("A", "B", "C", "D")
_NAMES = ("state_names", "input_names", "output_names")


@dataclass(frozen=True)
class LinearModel:
    """An immutable LTI plant with named signals and its tracked-output matrix E."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    E: np.ndarray
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]

    @property
    def n(self) -> int:
        return self.A.shape[0]

    @property
    def m(self) -> int:
        return self.B.shape[1]

    @property
    def p(self) -> int:
        return self.C.shape[0]


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def make_linear_model(A, B, C=None, D=None, E=None, state_names=None, input_names=None,
                      output_names=None, *, source: str = "model") -> LinearModel:
    """Validate shapes and finiteness and build a `LinearModel`.

    C defaults to the identity, D to zeros, E to C[:m] (see the module docstring), the names to
    x0.., u0.., y0... `source` names the origin in error messages.
    """
    arrays: dict[str, np.ndarray] = {}
    for key, value in (("A", A), ("B", B)):
        arrays[key] = _as_matrix(value, key, source)
    n = arrays["A"].shape[0]
    if arrays["A"].shape != (n, n):
        raise ConfigError(f"{source}: A must be square, got shape {arrays['A'].shape}")
    if arrays["B"].shape[0] != n:
        raise ConfigError(f"{source}: B must have n={n} rows, got shape {arrays['B'].shape}")
    m = arrays["B"].shape[1]
    arrays["C"] = np.eye(n) if C is None else _as_matrix(C, "C", source)
    p = arrays["C"].shape[0]
    arrays["D"] = np.zeros((p, m)) if D is None else _as_matrix(D, "D", source)
    expected = {"C": (p, n), "D": (p, m)}
    for key, shape in expected.items():
        if arrays[key].shape != shape:
            raise ConfigError(f"{source}: {key} must have shape {shape}, got {arrays[key].shape}")
    if E is None:
        if p < m:
            raise ConfigError(f"{source}: no E given and C has only p={p} outputs for m={m} "
                              "inputs; the default E = C[:m] needs p >= m")
        arrays["E"] = arrays["C"][:m]
    else:
        arrays["E"] = _as_matrix(E, "E", source)
        if arrays["E"].shape != (m, n):
            raise ConfigError(f"{source}: E must have shape (m, n) = {(m, n)}, "
                              f"got {arrays['E'].shape}")
    names = {
        "state_names": _as_names(state_names, n, "state_names", "x", source),
        "input_names": _as_names(input_names, m, "input_names", "u", source),
        "output_names": _as_names(output_names, p, "output_names", "y", source),
    }
    return LinearModel(**{k: _frozen(v) for k, v in arrays.items()}, **names)


def _as_matrix(value, key: str, source: str) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{source}: array {key!r} is not numeric ({exc})") from None
    if a.ndim != 2:
        raise ConfigError(f"{source}: array {key!r} must be 2-D, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{source}: array {key!r} has non-finite entries")
    return a


def _as_names(value, count: int, key: str, prefix: str, source: str) -> tuple[str, ...]:
    if value is None:
        return tuple(f"{prefix}{i}" for i in range(count))
    names = tuple(str(s) for s in np.asarray(value).ravel())
    if len(names) != count:
        raise ConfigError(f"{source}: {key} has {len(names)} entries, expected {count}")
    return names


def load_linear_model(path: str | Path) -> LinearModel:
    """Read a model `.npz` (format in the module docstring); errors name the missing array."""
    path = Path(path)
    contents = read_npz(path, "model file")
    for key in (*_MATRICES, *_NAMES):
        if key not in contents:
            raise ConfigError(f"model file {path}: missing array {key!r} "
                              f"(expected {', '.join((*_MATRICES, *_NAMES))}; E optional)")
    known = {k: v for k, v in contents.items() if k in (*_MATRICES, *_NAMES, "E")}
    return make_linear_model(**known, source=f"model file {path}")


def save_linear_model(path: str | Path, model: LinearModel) -> None:
    """Write `model` in the `.npz` format above, E included."""
    np.savez(Path(path), A=model.A, B=model.B, C=model.C, D=model.D, E=model.E,
             state_names=np.array(model.state_names), input_names=np.array(model.input_names),
             output_names=np.array(model.output_names))
