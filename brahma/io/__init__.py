"""The driver interface (lifecycle) and its backends: simulated thesis boards, real devices.

Board ABCs: `DacBoard` (IP220), `AdcBoard` (IP320), `DioBoard` (MVIP341), `QuadratureBoard`
(IP-Quadrature); simulated backends in `brahma.io.sim`; conversions in `brahma.io.codes`,
`brahma.io.counter` and `brahma.io.encoder`.
"""

from brahma.io.adc import AdcBoard
from brahma.io.dac import DacBoard
from brahma.io.dio import DioBoard
from brahma.io.driver import Driver, LifecycleState
from brahma.io.errors import (
    ChannelError,
    DriverConfigError,
    IoError,
    LifecycleError,
    ValueRangeError,
)
from brahma.io.quadrature import IndexStatus, QuadratureBoard

__all__ = [
    "AdcBoard", "ChannelError", "DacBoard", "DioBoard", "Driver", "DriverConfigError",
    "IndexStatus", "IoError", "LifecycleError", "LifecycleState", "QuadratureBoard",
    "ValueRangeError",
]
