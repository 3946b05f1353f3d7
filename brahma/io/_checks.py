"""Argument checks shared by the board ABCs: channel selections and value arrays."""

from __future__ import annotations

from typing import Any

import numpy as np

from brahma.io.errors import ChannelError, ValueRangeError


def select_channels(who: str, channels: Any, n_channels: int) -> np.ndarray:
    """Channel numbers as an int array: None means all (0..n-1); an int or a sequence of
    distinct ints in 0..n-1."""
    if channels is None:
        return np.arange(n_channels)
    if isinstance(channels, int | np.integer) and not isinstance(channels, bool | np.bool_):
        if not 0 <= channels < n_channels:
            raise ChannelError(f"{who}: channel {int(channels)} out of range; "
                               f"this board has channels 0..{n_channels - 1}")
        return np.array([channels], dtype=np.int64)
    arr = np.atleast_1d(np.asarray(channels))
    if arr.ndim != 1 or (arr.size and arr.dtype.kind not in "iu"):
        raise ChannelError(f"{who}: channels must be ints in 0..{n_channels - 1}, "
                           f"got {channels!r}")
    arr = arr.astype(np.int64)
    bad = arr[(arr < 0) | (arr >= n_channels)]
    if bad.size:
        raise ChannelError(f"{who}: channel {int(bad[0])} out of range; "
                           f"this board has channels 0..{n_channels - 1}")
    if len(set(arr.tolist())) != arr.size:
        raise ChannelError(f"{who}: channel selection {arr.tolist()} repeats a channel")
    return arr


def finite_values(who: str, values: Any, n: int, unit: str) -> np.ndarray:
    """`n` finite floats (a scalar is accepted when n == 1)."""
    try:
        arr = np.atleast_1d(np.asarray(values, dtype=np.float64))
    except (TypeError, ValueError) as exc:
        raise ValueRangeError(f"{who}: values must be numbers in {unit}, got {values!r}") from exc
    _check_count(who, arr, n)
    if not np.all(np.isfinite(arr)):
        i = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise ValueRangeError(f"{who}: value {float(arr[i])!r} at position {i} is not finite")
    return arr


def integer_codes(who: str, codes: Any, n: int, max_code: int) -> np.ndarray:
    """`n` integer codes in 0..max_code."""
    arr = np.atleast_1d(np.asarray(codes))
    if arr.dtype.kind not in "iu":
        raise ValueRangeError(f"{who}: codes must be integers in 0..{max_code}, got {codes!r}")
    _check_count(who, arr, n)
    arr = arr.astype(np.int64)
    bad = np.flatnonzero((arr < 0) | (arr > max_code))
    if bad.size:
        raise ValueRangeError(f"{who}: code {int(arr[bad[0]])} at position {int(bad[0])} is "
                              f"outside 0..{max_code}")
    return arr


def levels(who: str, values: Any, n: int) -> np.ndarray:
    """`n` logic levels: bools or the ints 0/1."""
    arr = np.atleast_1d(np.asarray(values))
    if arr.dtype.kind not in "biu" or not np.all((arr == 0) | (arr == 1)):
        raise ValueRangeError(f"{who}: levels must be bools or 0/1, got {values!r}")
    _check_count(who, arr, n)
    return arr.astype(bool)


def _check_count(who: str, arr: np.ndarray, n: int) -> None:
    if arr.ndim != 1 or arr.size != n:
        raise ValueRangeError(f"{who}: expected {n} value(s), one per selected channel, "
                              f"got shape {arr.shape}")
