"""`reproduce kinematics` (K1, K2): the files exist and the numbers agree with an independent
forward kinematics (Pinocchio on the exported URDF)."""

from __future__ import annotations

import csv

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from brahma.experiments import kinematics as exp
from brahma.model import kinematics as kin
from brahma.model.ik import limits
from brahma.model.multibody import build_model
from brahma.model.params import load_hand

HAND = load_hand()
FINGER = HAND.fingers["IV"]


@pytest.fixture(scope="module")
def result(reproduce):
    return reproduce("kinematics", exp.run)


def _csv(path) -> dict[str, np.ndarray]:
    with path.open() as fh:
        rows = list(csv.reader(fh))
    return {k: np.array([float(r[i]) for r in rows[1:]]) for i, k in enumerate(rows[0])}


def _pin_tip(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tip positions, tip rotations and abduction-frame z axes from Pinocchio, per row of q."""
    model = build_model(HAND, ("IV",))
    data = model.createData()
    tip, abd = model.getFrameId("IV_tip"), model.getFrameId("IV_abduction")
    p, R, z3 = [], [], []
    for qi in q:
        pin.framesForwardKinematics(model, data, qi)
        p.append(data.oMf[tip].translation.copy())
        R.append(data.oMf[tip].rotation.copy())
        z3.append(data.oMf[abd].rotation[:, 2].copy())
    return np.array(p), np.array(R), np.array(z3)


def test_files(result):
    d, _ = result
    for name in ("k1_forward.csv", "k2_inverse.csv", "k1_joints_tip.png", "k2_inverse.png",
                 "k_postures.png", "report.md", "metrics.json"):
        assert (d / name).stat().st_size > 0, name
    report = (d / "report.md").read_text()
    assert "## K1" in report and "## K2" in report and "k2_inverse.png" in report


def test_k1_matches_independent_fk(result):
    d, metrics = result
    k1 = _csv(d / "k1_forward.csv")
    q = np.stack([k1[f"theta{k}_rad"] for k in range(3, 7)], axis=1)
    assert np.all(q[:, 0] == 0.0)
    assert np.allclose(q[0], 0.0) and np.allclose(q[-1], [0, 1, 1, 1], atol=1e-12)
    assert k1["t_s"][-1] == pytest.approx(1.0)
    p, _, _ = _pin_tip(q)
    disp_mm = (p - p[0]) * 1e3
    got = np.stack([k1["tip_dx_mm"], k1["tip_dy_mm"], k1["tip_dz_mm"]], axis=1)
    assert np.abs(got - disp_mm).max() < 1e-6
    final = metrics["K1"]["final_tip_displacement_mm"]
    assert [final["x"], final["y"], final["z"]] == pytest.approx(disp_mm[-1].tolist(), abs=1e-9)
    assert final["norm"] == pytest.approx(np.linalg.norm(disp_mm[-1]), abs=1e-9)
    # tip velocity column = numerical derivative of the independent FK
    v = np.gradient(p[:, 0], k1["t_s"])
    assert np.abs(v[1:-1] - k1["tip_vx_m_per_s"][1:-1]).max() < 1e-4


def test_k2_matches_independent_fk(result):
    d, metrics = result
    m = metrics["K2"]
    k2 = _csv(d / "k2_inverse.csv")
    q = np.stack([k2[f"theta{k}_rad"] for k in range(3, 7)], axis=1)
    lo, hi = limits(FINGER)
    assert np.all(q >= lo) and np.all(q <= hi) and np.all(q[:, 0] == 0.0)
    assert np.allclose(q[0], m["start_posture_rad"], atol=1e-9)
    # the commanded path: a straight line, -60 mm in X and +60 mm in Y
    cmd = np.stack([k2["cmd_dx_mm"], k2["cmd_dy_mm"], k2["cmd_dz_mm"]], axis=1)
    assert cmd[-1, :2] == pytest.approx([-60.0, 60.0], abs=1e-9)
    assert np.abs(np.cross(cmd, cmd[-1])).max() < 1e-6
    assert k2["cmd_rotation_rad"][-1] == pytest.approx(0.785, abs=1e-12)
    # IK solution evaluated by Pinocchio against the commanded path and orientation
    p, R, z3 = _pin_tip(q)
    err_mm = np.linalg.norm((p - p[0]) * 1e3 - cmd, axis=1)
    assert err_mm.max() < 1e-5
    assert m["max_tip_path_error_mm"] == pytest.approx(err_mm.max(), abs=1e-6)
    R_cmd = Rotation.from_rotvec(np.outer(k2["cmd_rotation_rad"], z3[0])).as_matrix() @ R[0]
    rot_err = Rotation.from_matrix(R_cmd @ R.swapaxes(1, 2)).magnitude()
    assert rot_err.max() < 1e-7
    assert m["max_orientation_error_rad"] == pytest.approx(rot_err.max(), abs=1e-7)
    assert m["converged_all"] == bool(np.all(k2["converged"] == 1))
    assert m["iterations_total"] == int(k2["iterations"].sum())
    assert m["samples"] == len(q)


def test_k2_reachability_helpers_agree_with_fk():
    """The closed-form planar inverse used to pick the start posture inverts the FK."""
    rng = np.random.default_rng(3)
    lo, hi = limits(FINGER)
    q = rng.uniform(lo, hi, size=(200, 4))
    q[:, 0] = 0.0
    q[:, 2] = np.maximum(q[:, 2], 1e-3)  # θ5 > 0: the branch the helper returns
    o3 = np.array([FINGER.aA, 0.0, FINGER.dA])
    R03 = kin.frames(FINGER, np.zeros(4))["3"][:3, :3]
    uv = (kin.frames(FINGER, q).tip - o3) @ R03[:, :2]
    back = exp.planar_ik(FINGER, uv[:, 0], uv[:, 1], q[:, 1:].sum(axis=1))
    assert np.abs(back - q[:, 1:]).max() < 1e-9
    # a path margin is negative when the displacement leaves the workspace
    start = np.array([[0.0, 0.3, 0.6, 0.4]])
    d_far = exp.in_plane_displacement(FINGER, 0.5, 0.0)
    assert exp.path_margin(FINGER, start, d_far, 0.0)[0] == -np.inf
    # no motion: the margin is the start posture's own distance to its nearest limit
    own = min((start[0] - lo)[1:].min(), (hi - start[0])[1:].min())
    assert exp.path_margin(FINGER, start, np.zeros(3), 0.0)[0] == pytest.approx(own, abs=1e-9)
