"""The servo controller as a block: counter readings and references in, DAC codes out (spec §4,
Appendix C; `ServoNode` does the arithmetic, Eq. 4.4-4.7).

    inputs  counts          the quadrature counters' signed readings
            theta_ref       the joint references (rad)
    outputs dac_codes       IP220 codes of the commanded voltages
            measured_angle  joint angles from the counts (theta_m / eta)
            error           theta_ref - measured angle
            command         u after saturation (V), before the DAC
    params  K               servo gain, u = K [x; z] (swapped at a tick boundary)
            output.enable   False: 0 V and the servo held in reset
`hold` (set between steps, e.g. by an E-stop latch) does what output.enable False does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from brahma.blocks.block import Block, Context
from brahma.blocks.servo_node import ServoNode, ServoNodeState
from brahma.rt.params import ParamSpec


def servo_param_specs(m: int) -> dict[str, ParamSpec]:
    """The servo's parameters for m joints."""
    # |K| <= 1e6: 10 V per 10 urad of error, far past one encoder count (165 urad at the
    # joint); the thesis's designs need < 1e4 (nominal set: 733)
    return {"K": ParamSpec("float", shape=(m, 3 * m), range=(-1e6, 1e6),
                           unit="V/rad, V*s/rad, V/(rad*s)",
                           doc="servo gain, u = K [x; z] (Eq. 4.7)"),
            "output.enable": ParamSpec("bool", doc="False: DAC 0 V, servo held in reset")}


@dataclass
class ServoBlockState:
    node: ServoNodeState
    k_version: int  # the version of K the servo runs


class ServoBlock(Block):
    """`ServoNode` behind ports, with its gain as a parameter (module docstring)."""

    def __init__(self, node: ServoNode, joint_names: tuple[str, ...], divisor: int,
                 K: np.ndarray, *, enable: bool = True, name: str = "servo") -> None:
        super().__init__(name, divisor)
        self.node = node
        j = joint_names
        specs = servo_param_specs(len(j))
        self.declare_param("K", specs["K"], K)
        self.declare_param("output.enable", specs["output.enable"], enable)
        self.declare_input("counts", len(j), "counter reading", j, dtype="int64")
        self.declare_input("theta_ref", len(j), "rad", j)
        self.declare_output("dac_codes", len(j), "IP220 code", j, dtype="int64",
                            doc="IP220 codes written (12-bit offset binary, 2048 = 0 V)")
        self.declare_output("measured_angle", len(j), "rad", j,
                            doc="joint angles the controller computes from the counts "
                                "(theta_m / eta)")
        self.declare_output("error", len(j), "rad", j, doc="theta_ref - measured angle")
        self.declare_output("command", len(j), "V", j,
                            doc="controller output u after saturation (V), before the DAC")
        self.hold = False

    def create_state(self) -> ServoBlockState:
        return ServoBlockState(self.node.create_state(), k_version=-1)  # K at the first step

    def step(self, ctx: Context, state: ServoBlockState) -> None:
        p = ctx.params
        version = p.versions["K"]
        if version != state.k_version:
            self.node.set_gains(p["K"])
            state.k_version = version
        counts, ref = ctx.u
        enabled = bool(p["output.enable"]) and not self.hold
        s = state.node
        codes = self.node.step(s, counts, ref, enabled)
        y = ctx.y
        y[0][:] = codes
        y[1][:] = s.theta
        y[2][:] = s.error
        y[3][:] = s.u
