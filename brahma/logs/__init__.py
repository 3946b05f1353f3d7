"""Run logs in MCAP, their readers and exporters (format: `brahma.logs.schema`)."""

from brahma.logs.errors import LogError
from brahma.logs.export import export_csv
from brahma.logs.reader import (
    ParamChange,
    RunLog,
    Signal,
    read_log,
    read_params,
    read_signals,
    read_timing,
)
from brahma.logs.writer import RunLogWriter, SignalHandle

__all__ = [
    "LogError", "ParamChange", "RunLog", "RunLogWriter", "Signal", "SignalHandle",
    "export_csv", "read_log", "read_params", "read_signals", "read_timing",
]
