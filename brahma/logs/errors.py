"""Errors of the run-log layer."""

from brahma.errors import BrahmaError


class LogError(BrahmaError):
    """A bad argument to the log writer, a failed writer thread, or an unreadable log."""
