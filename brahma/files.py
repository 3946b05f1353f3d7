"""Reading the project's input files (TOML, .npz) at the edge: every failure is a `ConfigError`
that names the file and what was wrong."""

from __future__ import annotations

import tomllib
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from brahma.errors import ConfigError


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """Parse a TOML file; `what` names it in errors ("parameter file", "rig file")."""
    p = Path(path)
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError as exc:
        raise ConfigError(f"{what} not found: {p}") from exc
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from exc
    except OSError as exc:
        raise ConfigError(f"{what} {p}: {exc.strerror or exc}") from exc


def read_npz(path: str | Path, what: str) -> dict[str, np.ndarray]:
    """All arrays of an .npz archive (no pickles); `what` names it in errors."""
    p = Path(path)
    try:
        data = np.load(p, allow_pickle=False)
    except FileNotFoundError:
        raise ConfigError(f"{what} {p} does not exist") from None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise ConfigError(f"{what} {p} is not a readable .npz archive ({exc})") from None
    if not isinstance(data, np.lib.npyio.NpzFile):
        raise ConfigError(f"{what} {p} is not a readable .npz archive (a single array)")
    try:
        with data:
            return {k: data[k] for k in data.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise ConfigError(f"{what} {p} is not a readable .npz archive ({exc})") from None
