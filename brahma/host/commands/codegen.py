"""`brahma codegen --rig R --out DIR`: C99 of the rig's plant, servo and boards (issue 13)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from brahma.errors import UsageError
from brahma.hil.scenario_choices import INTEGRATORS

_DESCRIPTION = """\
Write C99 sources and headers for the blocks of a rig's loop, in the shape of Real-Time
Workshop's code (a model struct of parameters, states and signals; an init, one step per rate,
a terminate; no allocation; the parameter block double-buffered, swapped at a tick boundary):

  brahma_plant.{h,c}   the rig's plant, every joint (the closed form of Appendix A over each
                       finger's chain theta3..theta6) with its drives and the loop's fixed-step
                       integrator, one step per base tick: the plant the target runs
  brahma_servo.{h,c}   the servo node (Eq. 4.4-4.7) of all the rig's joints with the gain the
                       target designs (eigenstructure assignment), one step per controller period
  brahma_boards.{h,c}  the IP220 DAC, IP320 ADC and IP-Quadrature counters of the rig's joints
  brahma_reference.{h,c}  the reference generator (step of Eq. 4.17, pulse, half-wave sine)
                       with the target's default reference
  brahma_appendix_c.{h,c}  with --appendix-c: the thesis's single-motor servo (Appendix C),
                       one per joint, at the controller period

Each unit's default parameters (from the hand parameter file and the design) are in
<unit>_default_params. See docs/codegen.md."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("codegen", help="C99 of the rig's plant, servo and boards",
                       description=_DESCRIPTION,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rig", required=True,
                   help="a bundled rig (sil, classical, hybrid, prototyping) or a rig TOML file")
    p.add_argument("--out", required=True, type=Path, help="output folder (created)")
    p.add_argument("--params", type=Path, default=None,
                   help="hand parameter file (TOML; default: the bundled BRAHMA hand)")
    p.add_argument("--integrator", default=None,
                   help=f"the plant's fixed-step method ({' | '.join(INTEGRATORS)}; default: "
                   "the target's, imex_midpoint; zoh and zoh_implicit are not generated yet)")
    p.add_argument("--substeps", type=int, default=None,
                   help="plant substeps per base tick (default: as the target chooses)")
    p.add_argument("--eigenvalues", default="nominal",
                   help="closed-loop eigenvalue set of the servo design (default nominal)")
    p.add_argument("--appendix-c", action="store_true",
                   help="also write the Appendix C servo for the rig's joints")
    p.add_argument("--check", action="store_true",
                   help="also compile each unit with -std=c99 -Wall -Wextra -Werror -pedantic")
    p.set_defaults(func=run)


def _out_dir(path: Path) -> Path:
    if path.exists() and not path.is_dir():
        raise UsageError(f"--out {path}: exists and is not a folder")
    return path


def run(args: argparse.Namespace) -> int:
    from brahma.blocks.appendix_c import AppendixCBlock
    from brahma.blocks.plant_node import PlantNode
    from brahma.blocks.servo_node import ServoNode
    from brahma.codegen.appendix_c_c import appendix_c_params, appendix_c_spec, appendix_c_unit
    from brahma.codegen.boards_c import boards_spec, boards_unit
    from brahma.codegen.build import compile_check
    from brahma.codegen.plant_c import plant_unit
    from brahma.codegen.plant_spec import plant_spec
    from brahma.codegen.reference_c import reference_params, reference_unit
    from brahma.codegen.servo_c import servo_params, servo_spec, servo_unit
    from brahma.codegen.unit import write_units
    from brahma.control.appendix_c import AppendixCParameters, AppendixCServo
    from brahma.control.design import design_gain
    from brahma.hil.rig import load_rig
    from brahma.hil.scenario import scenario_for
    from brahma.hil.target_params import default_values
    from brahma.model.params import load_hand
    from brahma.model.plant import build_plant

    out = _out_dir(args.out)
    if args.substeps is not None and args.substeps < 1:
        raise UsageError(f"--substeps: expected a positive integer, got {args.substeps}")
    choices = {k: v for k, v in (("integrator", args.integrator), ("substeps", args.substeps),
                                 ("eigenvalues", args.eigenvalues)) if v is not None}
    rig = load_rig(args.rig)
    sc = scenario_for(rig, **choices)
    hand = load_hand(args.params)
    model = build_plant(hand, sc.fingers, coupling=sc.coupling, armature=sc.armature,
                        posture=sc.posture)
    node = PlantNode(model, sc.base_period_s, sc.integrator, sc.substeps)
    plant = plant_unit(*plant_spec(model, node.h, node.method, node.substeps))
    design = design_gain(hand, sc.fingers, sc.eigenvalues, sc.posture)
    servo = ServoNode(design.K, design.E, node.encoder, sc.controller_period_s)
    units = [plant, servo_unit(servo_spec(servo), servo_params(servo)),
             boards_unit(boards_spec(servo.m, node.encoder, servo.counter_bits,
                                     servo.converter)),
             reference_unit(reference_params(default_values(sc, design.plant.joint_names,
                                                            design.K)))]
    if args.appendix_c:
        servo_c = AppendixCServo(AppendixCParameters(Ts=sc.controller_period_s))
        block = AppendixCBlock(servo_c, node.encoder, design.plant.joint_names,
                               sc.controller_divisor)
        units.append(appendix_c_unit(appendix_c_spec(block), appendix_c_params(block)))
    if args.check:
        for unit in units:
            compile_check(unit)
    try:
        write_units(units, out)
    except OSError as exc:
        raise UsageError(f"--out {out}: cannot write: {exc.strerror or exc}") from exc
    what = {
        "brahma_plant": f"plant of {model.n_inputs} joints ({', '.join(model.joint_names)}"
                        f"), {model.coupling} coupling, {model.armature} "
                        f"armature, {node.method} x{node.substeps} per {node.h * 1e3:g} ms",
        "brahma_servo": f"servo of {servo.m} joints at {servo.Ts * 1e3:g} ms, eigenvalues "
                        f"{sc.eigenvalues}",
        "brahma_boards": f"boards of {servo.m} joints (IP220, IP320, IP-Quadrature)",
        "brahma_reference": f"reference generator of {servo.m} joints ({sc.reference})",
        "brahma_appendix_c": f"Appendix C servo of {servo.m} joints at {servo.Ts * 1e3:g} ms",
    }
    for unit in units:
        print(f"wrote {out / unit.name}.{{h,c}}: {what[unit.name]}", file=sys.stderr)
    if args.check:
        print("all units compile warning-free (-std=c99 -Wall -Wextra -Werror -pedantic)",
              file=sys.stderr)
    return 0

