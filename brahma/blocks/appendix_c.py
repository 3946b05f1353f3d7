"""The Appendix C servo "controle_moderno" as a block (Ts = 4 ms; spec §6, thesis Appendix C):
counter readings and references in, DAC codes out, one servo state per channel
(`brahma.control.appendix_c.AppendixCServo` does the arithmetic).

    inputs  counts     the quadrature counters' signed readings (motor shaft)
            theta_ref  references (rad, motor shaft)
    outputs dac_codes  IP220 codes of the clamped voltages
            theta      the position the servo used (rad): the unwrapped count since the first
                       step (the C code's encoder reset), times the encoder's rad per count
            command    u after the ±10 V clamp (V)
"""

from __future__ import annotations

from dataclasses import dataclass

from brahma.blocks.block import Block, Context
from brahma.control.appendix_c import AppendixCServo, AppendixCState
from brahma.io.codes import IP_BIPOLAR_10V_12BIT
from brahma.io.counter import CountsUnwrapper
from brahma.io.encoder import EncoderModel


@dataclass
class AppendixCBlockState:
    servos: list[AppendixCState]  # one per channel
    unwrap: CountsUnwrapper
    first: bool = True  # the first step takes the readings as the counters' origin


class AppendixCBlock(Block):
    """`AppendixCServo` behind ports, per channel (module docstring)."""

    def __init__(self, servo: AppendixCServo, encoder: EncoderModel, signals: tuple[str, ...],
                 divisor: int, name: str = "servo") -> None:
        super().__init__(name, divisor)
        self.servo = servo
        self.rad_per_count = encoder.rad_per_count  # motor shaft
        s = signals
        self.declare_input("counts", len(s), "counter reading", s, dtype="int64")
        self.declare_input("theta_ref", len(s), "rad", s)
        self.declare_output("dac_codes", len(s), "IP220 code", s, dtype="int64",
                            doc="IP220 codes written (12-bit offset binary, 2048 = 0 V)")
        self.declare_output("theta", len(s), "rad", s,
                            doc="motor-shaft position the servo used (encoder)")
        self.declare_output("command", len(s), "V", s, doc="u after the ±10 V clamp")

    def create_state(self) -> AppendixCBlockState:
        n = self.inputs[0].size
        return AppendixCBlockState([self.servo.create_state() for _ in range(n)],
                                   CountsUnwrapper(n))

    def step(self, ctx: Context, state: AppendixCBlockState) -> None:
        counts, ref = ctx.u
        codes, theta, command = ctx.y
        if state.first:
            state.unwrap.reset(counts)
            state.first = False
        position = state.unwrap.update(counts) * self.rad_per_count
        for i, s in enumerate(state.servos):
            out = self.servo.step(s, float(position[i]), float(ref[i]))
            codes[i] = int(IP_BIPOLAR_10V_12BIT.volts_to_code(out.u))
            theta[i], command[i] = out.theta, out.u
