"""The reference generator as a block: theta_ref(t) from the reference.* parameters (spec §4.7,
Eq. 4.17, Appendix C's pulse generator; `brahma.control.references.reference_value`).

    output  theta_ref            rad, one per joint
    params  reference.kind       step | pulse | sine | zero
            reference.amplitude  rad, per joint
            reference.t0         s, start of the step, pulse train or sine
            reference.period     s, pulse period
            reference.duty       fraction of the pulse period that is on
            reference.omega      rad/s, angular frequency of the half-wave sine
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from brahma.blocks.block import Block, Context
from brahma.control.choices import REFERENCE_KINDS
from brahma.control.references import reference_value
from brahma.rt.params import ParamSpec


def reference_param_specs(m: int) -> dict[str, ParamSpec]:
    """The reference generator's parameters for m joints."""
    return {
        "reference.kind": ParamSpec("enum", choices=REFERENCE_KINDS, doc="reference signal"),
        "reference.amplitude": ParamSpec("float", shape=(m,), range=(-math.pi, math.pi),
                                         unit="rad", doc="per joint"),
        "reference.t0": ParamSpec("float", range=(0.0, 1e9), unit="s", doc="start time"),
        "reference.period": ParamSpec("float", range=(1e-3, 1e6), unit="s",
                                      doc="pulse period"),
        "reference.duty": ParamSpec("float", range=(1e-3, 1.0), doc="pulse on fraction"),
        "reference.omega": ParamSpec("float", range=(1e-3, 1e4), unit="rad/s",
                                     doc="half-wave sine angular frequency"),
    }


def reference_of(p: Mapping[str, Any], t: float) -> np.ndarray:
    """theta_ref(t) from the reference.* parameters."""
    return reference_value(p["reference.kind"], p["reference.amplitude"], t,
                           t0=p["reference.t0"], period=p["reference.period"],
                           duty=p["reference.duty"], omega=p["reference.omega"])


class ReferenceBlock(Block):
    """theta_ref(t) (module docstring); `initial` gives every reference.* parameter's value."""

    def __init__(self, joint_names: tuple[str, ...], divisor: int, initial: Mapping[str, Any],
                 name: str = "reference") -> None:
        super().__init__(name, divisor)
        for key, spec in reference_param_specs(len(joint_names)).items():
            self.declare_param(key, spec, initial[key])
        self.declare_output("theta_ref", len(joint_names), "rad", joint_names,
                            doc="theta_ref the controller tracks")

    def step(self, ctx: Context, state: None) -> None:
        ctx.y[0][:] = reference_of(ctx.params, ctx.t)
