"""The controller a controller node runs is the target's own controller blocks: fed the counts
the target's controller read, it writes the same codes at every tick."""

from __future__ import annotations

import numpy as np

from brahma.blocks.controller import CONTROLLER_TAPS, controller_diagram
from brahma.blocks.servo_node import ServoNode
from brahma.hil.scenario import Scenario
from brahma.hil.target import Target, TargetOptions
from brahma.rt import RtSettings


def test_the_node_diagram_replays_the_targets_controller_exactly():
    target = Target(Scenario(fingers="IV"), TargetOptions(realtime=False, rt=RtSettings.none(),
                                                         status_every_s=0))
    target.run(duration_s=1.0)
    counts = target.taps["counts"].read_since(0)
    codes = target.taps["dac_code"].read_since(0)
    d = target.design
    servo = ServoNode(d.K, d.E, target.plant.encoder, target.scenario.controller_period_s)
    diagram, inlet, ctrl = controller_diagram(servo, target.joint_names, 4, 1000.0,
                                              target.initial)
    assert set(CONTROLLER_TAPS) <= set(diagram.taps.names())
    assert diagram.params.names() == target.params.names()
    task = diagram.task("controller")
    out = []
    for k, c in zip(counts.ticks.tolist(), counts.values, strict=True):
        inlet.put(c.astype(np.int64))
        task.step(k, k * 1e-3)
        out.append(diagram.value(ctrl.output("dac_codes")).copy())
    # the target's tap ends with one more sample: the safe state's 0 V at the end of the run
    assert codes.ticks.size == counts.ticks.size + 1 and np.all(codes.values[-1] == 2048)
    assert np.array_equal(np.array(out), codes.values[:-1].astype(np.int64))
    assert len(np.unique(np.array(out))) > 10  # the servo drove the joints
