"""H2's explanation: the device's closed loop replayed in this process (the motor block the
node runs, `brahma.blocks.bench_motor`), and device models that differ from the nominal one in
one respect only, to say how much of the simulated-vs-physical difference each one makes.

In lockstep the node is deterministic, so the replica of the full unit must reproduce the node's
counts exactly: that checks that the H2 run had no timing effect at all.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from brahma.blocks.bench_motor import BenchMotorBlock
from brahma.control.appendix_c import AppendixCServo
from brahma.io.codes import IP_BIPOLAR_10V_12BIT
from brahma.io.sim import bench_motor as dm


def replica(model: dm.DeviceModel, reference: Callable[[float], float], n_samples: int,
            Ts: float, frame_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The Appendix C servo on the device model, as the lockstep node runs it (its motor block):
    one DAC code per controller sample Ts, sent as a frame every `frame_s` (each frame
    advances the model by frame_s with the code held); returns the position the servo used
    (rad, motor shaft) and its voltage, per sample."""
    frames = round(Ts / frame_s)
    servo = AppendixCServo()
    st = servo.create_state()
    motor = BenchMotorBlock([model], ("device",))
    states, ctx = motor.create_state(), motor.context(frame_s)
    motor.read(ctx, states)
    counts = ctx.y[0]
    zero = int(counts[0])  # activation zeroes the counter
    rad = model.encoder.rad_per_count
    theta, u = np.zeros(n_samples), np.zeros(n_samples)
    for k in range(n_samples):
        out = servo.step(st, (int(counts[0]) - zero) * rad, reference(k * Ts))
        theta[k], u[k] = out.theta, out.u
        ctx.u[0][0] = int(IP_BIPOLAR_10V_12BIT.volts_to_code(out.u))
        for _ in range(frames):  # each frame latches the code and advances
            motor.step(ctx, states)
    return theta, u


def one_difference_models(actual: dm.DeviceModel, nominal: dm.DeviceModel
                          ) -> dict[str, dm.DeviceModel]:
    """`nominal` with one group of `actual`'s values each (keys say which), plus both ends."""
    d0, d1 = nominal.drive, actual.drive

    def drive(**names: None) -> dm.DeviceModel:
        return dataclasses.replace(nominal, drive=dataclasses.replace(
            d0, **{k: getattr(d1, k) for k in names}))

    return {
        "nominal (datasheet values)": nominal,
        "winding resistance Ra": drive(resistance=None),
        "torque constant Km = Kb": drive(torque_constant=None, back_emf_constant=None),
        "inertia": drive(inertia=None),
        "viscous friction": drive(viscous_friction=None),
        "inductance": drive(inductance=None),
        "dry friction (Coulomb + static)": dataclasses.replace(nominal,
                                                               friction=actual.friction),
        "gearhead backlash": dataclasses.replace(nominal, backlash=actual.backlash),
        "amplifier gain and offset": dataclasses.replace(
            nominal, amp_gain=actual.amp_gain, amp_offset_v=actual.amp_offset_v),
        f"all (unit {actual.unit})": actual,
    }
