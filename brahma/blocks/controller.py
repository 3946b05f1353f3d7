"""The controller part of a loop, as the target and a controller node both build it: the
reference generator and the servo (or a block with the servo's ports, e.g. the rig's remote
controller), reading the counts from any output port (python-control's
`create_statefbk_iosystem`: a servo built straight from a design).

    ctrl = add_controller(builder, counts_port, servo_block, joint_names, divisor, initial)

Taps, by the names the logs, External Mode and the dashboard use (CONTROLLER_TAPS):
reference, measured_angle, error, command, dac_code, counts.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from brahma.blocks.block import Block, PortRef
from brahma.blocks.diagram import Diagram, DiagramBuilder
from brahma.blocks.inlet import Inlet
from brahma.blocks.reference import ReferenceBlock
from brahma.blocks.servo import ServoBlock
from brahma.blocks.servo_node import ServoNode

CONTROLLER_TAPS = ("reference", "measured_angle", "error", "command", "dac_code", "counts")


def add_controller(b: DiagramBuilder, counts: PortRef, controller: Block,
                   joint_names: tuple[str, ...], divisor: int, initial: Mapping[str, Any], *,
                   task: str = "controller", reference: Block | None = None) -> Block:
    """Add `controller` (named "controller") and a reference block to `task` (default the
    tunable `ReferenceBlock`; `reference`: another whose first output is theta_ref, e.g. a
    `SourceBlock` of test signals), wire the counts and theta_ref into it and tap the
    CONTROLLER_TAPS; returns the controller block."""
    b.add(controller, task)
    ref = b.add(reference or ReferenceBlock(joint_names, divisor, initial), task)
    theta_ref = ref.output(ref.outputs[0].name)
    b.connect(counts, controller.input("counts"))
    b.connect(theta_ref, controller.input("theta_ref"))
    for name, port in zip(CONTROLLER_TAPS, (theta_ref,
                                            *(controller.output(p) for p in (
                                                "measured_angle", "error", "command",
                                                "dac_codes")), counts), strict=True):
        b.export_tap(port, name)
    return controller


def controller_diagram(servo: ServoNode, joint_names: tuple[str, ...], divisor: int,
                       base_rate_hz: float, initial: Mapping[str, Any], *,
                       tap_capacity: int = 8192) -> tuple[Diagram, Inlet, ServoBlock]:
    """The controller on its own (a controller node): the counts come in through an `Inlet`
    (`put` each frame's counts, then step the "controller" task at the frame's tick); the
    codes are the controller's dac_codes output."""
    b = DiagramBuilder(base_rate_hz)
    inlet = b.add(Inlet("counts", joint_names, "counter reading", divisor, dtype="int64",
                        doc="quadrature counter readings the controller received"),
                  "controller")
    ctrl = ServoBlock(servo, joint_names, divisor, initial["K"],
                      enable=initial["output.enable"], name="controller")
    add_controller(b, inlet.output("y"), ctrl, joint_names, divisor, initial)
    return b.build(tap_capacity=tap_capacity), inlet, ctrl
