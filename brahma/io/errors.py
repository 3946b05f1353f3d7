"""Errors of the driver layer; each names the board, the call and what was expected."""

from brahma.errors import BrahmaError, ConfigError


class IoError(BrahmaError):
    """Base of the driver layer's errors."""


class LifecycleError(IoError):
    """A call that the driver's lifecycle state does not allow (e.g. a write before activate)."""


class ChannelError(IoError, IndexError):
    """A channel number out of range, or a channel used against its direction."""


class ValueRangeError(IoError, ValueError):
    """A value that is not finite, or a raw code outside the converter's range."""


class DriverConfigError(IoError, ConfigError):
    """A bad configuration key or value passed to `configure`."""
