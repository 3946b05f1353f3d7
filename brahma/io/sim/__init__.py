"""Simulated Industry Pack boards: the thesis boards' semantics, bit-exact, plus a plant side
(methods the simulated world calls: pin voltages, input levels, shaft angles) that the
controller side never sees."""

from brahma.io.sim.ip220 import SimIp220
from brahma.io.sim.ip320 import SimIp320
from brahma.io.sim.ip_quadrature import SimIpQuadrature
from brahma.io.sim.mvip341 import SimMvip341

__all__ = ["SimIp220", "SimIp320", "SimIpQuadrature", "SimMvip341"]
