"""Errors raised at the edges (files, command lines, messages); each names what was wrong."""


class BrahmaError(Exception):
    """Base of the project's own errors."""


class ConfigError(BrahmaError, ValueError):
    """A configuration or parameter file, or a value in it, is invalid."""


class UsageError(BrahmaError):
    """Bad input on the command line."""
