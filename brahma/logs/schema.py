"""The run-log format: MCAP topics, message layouts and their registered schemas.

File: an MCAP file (profile "", library "brahma"), chunked (zstd), one chunk per flush.

Topics:
- ``/signal/<name>``: one message per sample of a tapped signal. Encoding ``ros1`` with a
  ``ros1msg`` schema, which is a packed little-endian layout (Foxglove decodes it as is):
      int64 tick | float64 t [s] | float64 <field_1> | ... | float64 <field_n>
  (8 + 8 + 8 n bytes). Channel metadata ``fields`` holds the field names as a JSON list.
- ``/params``: one JSON message per parameter change:
  ``{"name": str, "version": int, "tick": int, "t": float | null, "value": <JSON>}``.
- ``/timing``: one JSON message per timing-statistics snapshot (a JSON object).

Metadata records: ``brahma.run`` (run metadata, written first) and ``brahma.run_end`` (written
by a clean close: sample and drop counts). Each value is JSON text.
Log times are wall-clock ns (``time.time_ns()``) at the writer call; ``t`` is the run's time.
"""

from __future__ import annotations

import json
import re
import struct

import numpy as np

from brahma.logs.errors import LogError

SIGNAL_TOPIC_PREFIX = "/signal/"
PARAMS_TOPIC = "/params"
TIMING_TOPIC = "/timing"
RUN_METADATA = "brahma.run"
RUN_END_METADATA = "brahma.run_end"
SAMPLE_HEADER = struct.Struct("<qd")  # tick, t

_SIGNAL_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_./-]*")
_FIELD_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*")

PARAMS_SCHEMA = json.dumps({
    "title": "brahma parameter change",
    "type": "object",
    "properties": {
        "name": {"type": "string"}, "version": {"type": "integer"},
        "tick": {"type": "integer"}, "t": {"type": ["number", "null"]}, "value": {},
    },
    "required": ["name", "version", "tick", "value"],
}).encode()

TIMING_SCHEMA = json.dumps({"title": "brahma timing statistics", "type": "object"}).encode()


def check_signal(name: str, fields: tuple[str, ...]) -> None:
    if not isinstance(name, str) or not _SIGNAL_NAME.fullmatch(name):
        raise LogError(f"signal name {name!r}: use letters, digits and _ . / - "
                       "(not starting with . / -)")
    if not fields:
        raise LogError(f"signal {name!r}: needs at least one field")
    for f in fields:
        if not isinstance(f, str) or not _FIELD_NAME.fullmatch(f) or f in ("tick", "t"):
            raise LogError(f"signal {name!r}: field name {f!r} must be an identifier "
                           "(letter, then letters, digits, _) other than 'tick' and 't'")
    if len(set(fields)) != len(fields):
        raise LogError(f"signal {name!r}: repeated field names in {list(fields)}")


def signal_schema(fields: tuple[str, ...]) -> bytes:
    """The ros1msg text of a signal's sample layout."""
    lines = ["# brahma signal sample, packed little-endian", "int64 tick", "float64 t"]
    lines += [f"float64 {f}" for f in fields]
    return ("\n".join(lines) + "\n").encode()


def sample_dtype(n_fields: int) -> np.dtype:
    """The numpy view of a packed sample."""
    return np.dtype([("tick", "<i8"), ("t", "<f8"), ("values", "<f8", (n_fields,))])
