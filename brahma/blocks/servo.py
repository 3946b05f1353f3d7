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

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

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


def declare_servo_ports(block: Block, joint_names: tuple[str, ...],
                        initial: Mapping[str, Any], **docs: str) -> None:
    """The servo's interface on `block`: its parameters (K, output.enable, from `initial`) and
    ports (module docstring), so a block that stands in for the servo (the rig's remote
    controller) has exactly its ports. `docs` overrides an output's doc by port name."""
    j = joint_names
    for key, spec in servo_param_specs(len(j)).items():
        block.declare_param(key, spec, initial[key])
    block.declare_input("counts", len(j), "counter reading", j, dtype="int64")
    block.declare_input("theta_ref", len(j), "rad", j)
    doc = {"dac_codes": "IP220 codes written (12-bit offset binary, 2048 = 0 V)",
           "measured_angle": "joint angles the controller computes from the counts "
                             "(theta_m / eta)",
           "error": "theta_ref - measured angle",
           "command": "controller output u after saturation (V), before the DAC"} | docs
    block.declare_output("dac_codes", len(j), "IP220 code", j, dtype="int64",
                         doc=doc["dac_codes"])
    block.declare_output("measured_angle", len(j), "rad", j, doc=doc["measured_angle"])
    block.declare_output("error", len(j), "rad", j, doc=doc["error"])
    block.declare_output("command", len(j), "V", j, doc=doc["command"])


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
        declare_servo_ports(self, joint_names, {"K": K, "output.enable": enable})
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
