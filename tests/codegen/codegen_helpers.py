"""Helpers of the generated-C tests (a module name of its own: the test folders are not
packages)."""

from __future__ import annotations

import numpy as np


def scaled_error(c: np.ndarray, py: np.ndarray) -> float:
    """max |c - py| over a run, per signal relative to that signal's largest |py| (a signal
    that stays 0 must be exactly 0): the worst over the signals. Arrays (steps, signals)."""
    c, py = np.asarray(c, dtype=float), np.asarray(py, dtype=float)
    scale = np.max(np.abs(py), axis=0)
    diff = np.max(np.abs(c - py), axis=0)
    zero = scale == 0
    if np.any(diff[zero] != 0):
        return float("inf")
    return float(np.max(diff[~zero] / scale[~zero])) if np.any(~zero) else 0.0
