"""The hand as a Pinocchio multibody model, built from the exported URDF."""

from __future__ import annotations

from collections.abc import Sequence

import pinocchio as pin

from brahma.model.params import HandModel
from brahma.model.urdf import hand_urdf, select_fingers


def _reordered(model: pin.Model, joint_names: Sequence[str]) -> pin.Model:
    """Copy of `model` with its joints in the given order (parents before children).

    Pinocchio's URDF parser orders sibling subtrees by name (III before IV before I); the
    project orders joints finger-major I..V, theta3..theta6, as `HandModel.joint_names`.
    """
    new = pin.Model()
    new.name = model.name
    new_id = {0: 0}
    for name in joint_names:
        old = model.getJointId(name)
        idx_v = model.idx_vs[old]
        sl = slice(idx_v, idx_v + model.nvs[old])
        sq = slice(model.idx_qs[old], model.idx_qs[old] + model.nqs[old])
        jid = new.addJoint(new_id[model.parents[old]], model.joints[old],
                           model.jointPlacements[old], name,
                           -model.effortLimit[sl], model.effortLimit[sl],
                           -model.velocityLimit[sl], model.velocityLimit[sl],
                           model.lowerPositionLimit[sq], model.upperPositionLimit[sq],
                           -model.friction[sl], model.friction[sl], model.damping[sl])
        new.appendBodyToJoint(jid, model.inertias[old], pin.SE3.Identity())
        new_id[old] = jid
    # frames in the new joint order (a frame after its parent joint's and parent frame's, as
    # buildReducedModel expects), stably: the parser's order within one joint
    frame_id = {0: 0}
    order = sorted(range(1, len(model.frames)),
                   key=lambda f: (new_id[model.frames[f].parentJoint], f))
    for fid in order:
        f = model.frames[fid]
        frame = pin.Frame(f.name, new_id[f.parentJoint], frame_id[f.parentFrame], f.placement,
                          f.type, f.inertia)
        frame_id[fid] = new.addFrame(frame, False)
    new.gravity = model.gravity
    return new


def build_model(hand: HandModel, fingers: Sequence[str] | None = None,
                posture: str | None = None) -> pin.Model:
    """Pinocchio model of the selected fingers, joints in the hand's order (finger I..V, then
    theta3..theta6), with the gravity of `posture`."""
    selected = select_fingers(fingers)
    parsed = pin.buildModelFromXML(hand_urdf(hand, selected))
    names = [j.name for f in selected for j in hand.fingers[f].joints]
    model = _reordered(parsed, names)
    model.gravity.linear = hand.gravity_vector(posture)
    return model
