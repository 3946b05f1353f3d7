"""The simulated plant as a block: DAC pin voltages in, the fingers' signals out (spec §3, §5).

    input   volts         the armature voltages at the DAC pins (V), held over the step
    outputs joint_angle   theta_c at the start of the step (rad)
            motor_angle   theta_m at the start of the step (rad)
            voltage       the voltage the armatures see (after the ±10 V amplifier limit)
            motor_torque  tau_m = Km Ia (Eq. 3.11)
            shaft_angle   theta_m at the end of the step (`at_end`): what the encoders see next
One step advances the plant by one base period (`PlantNode`: a fixed-step integrator with
`substeps` inner steps, zero-order hold on the input).
"""

from __future__ import annotations

from brahma.blocks.block import Block, Context
from brahma.blocks.plant_node import PlantNode, PlantNodeState


class PlantBlock(Block):
    """`PlantNode` behind ports (module docstring)."""

    def __init__(self, node: PlantNode, joint_names: tuple[str, ...], name: str = "plant") -> None:
        super().__init__(name, 1)
        self.node = node
        j = joint_names
        self.declare_input("volts", len(j), "V", j, doc="DAC pin voltages")
        self.declare_output("joint_angle", len(j), "rad", j,
                            doc="true joint angles theta_c of the plant")
        self.declare_output("motor_angle", len(j), "rad", j,
                            doc="motor-shaft angles theta_m of the plant")
        self.declare_output("voltage", len(j), "V", j,
                            doc="armature voltages applied (DAC pins, after the ±10 V limit)")
        self.declare_output("motor_torque", len(j), "N*m", j,
                            doc="motor torques tau_m = Km Ia (Eq. 3.11)")
        self.declare_output("shaft_angle", len(j), "rad", j, at_end=True,
                            doc="motor-shaft angles at the end of the step (to the encoders)")

    def create_state(self) -> PlantNodeState:
        return self.node.create_state()

    def step(self, ctx: Context, state: PlantNodeState) -> None:
        node, (volts,), y = self.node, ctx.u, ctx.y
        state.volts[:] = volts  # the input held over this step; the outputs show the state at t
        y[0][:] = node.joint_angles(state)
        y[1][:] = node.motor_angles(state)
        y[2][:] = node.applied_volts(state)
        y[3][:] = node.motor_torques(state)
        node.step(state, ctx.t, volts)
        y[4][:] = node.motor_angles(state)
