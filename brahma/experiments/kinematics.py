"""§2.3.4: forward (K1, Fig. 2.10-2.11) and inverse (K2, Fig. 2.12) kinematics of the index finger.

K1: θ1, θ2, θ3 held at 0; θ4, θ5, θ6 each move by 1 rad in 1 s from the straight finger; the
tip displacement follows from Eq. 2.8 and its velocity and acceleration from Eq. 2.20 and 2.23.
K2: the tip moves along a straight line by −60 mm in X and 60 mm in Y (see `K2_DISPLACEMENT`
for the sign of Y) while its orientation turns by 0.785 rad, in 1 s; the damped least-squares IK
(`brahma.model.ik`) is solved at every sample, warm-started from the previous one.
The time profile (not stated in the thesis) is the ADAMS STEP sigmoid 3τ² − 2τ³ for both.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from brahma.control.references import sigmoid
from brahma.experiments.output import ExperimentOutput
from brahma.model import ik
from brahma.model import kinematics as kin
from brahma.model.params import Finger, load_hand

FINGER = "IV"
DURATION_S = 1.0
DT = 1e-3  # s: IK at 1 kHz
K1_AMPLITUDE = 1.0  # rad, each of θ4, θ5, θ6 (§2.3.4)
THESIS_K2 = (-0.060, -0.060, -0.785)  # m, m, rad: ΔX, ΔY, Δorientation as the thesis states
# This project's frame 0 (Eq. 2.2-2.6): flexion turns x towards +y, so the thesis's triple is out
# of the index finger's reach (shown at run time); we run its mirror image in y (y pointing to
# the other side of the palm flips ΔY and the sense of rotation about z).
K2_DISPLACEMENT = (-0.060, 0.060)  # m, ΔX, ΔY in frame 0
K2_ROTATION = 0.785  # rad, about the flexion axis z3
K2_WEIGHTS = (1.0, 1.0, 0.0, 0.0, 0.0, 0.05)  # Z fixed by the flexion plane; 1 rad ~ 5 cm
PLANAR = (False, True, True, True)  # θ3 locked at 0
GRID = 30  # start postures per joint searched for K2
MM = 1e3


def _time() -> np.ndarray:
    return np.arange(round(DURATION_S / DT) + 1) * DT


# --------------------------------------------------------------------------------------- K1
def run_k1(finger: Finger) -> dict[str, np.ndarray]:
    """Joint motion, tip position, velocity (J·θ̇) and acceleration (J·θ̈ + J̇·θ̇)."""
    t = _time()
    m = sigmoid(t, np.zeros(3), np.full(3, K1_AMPLITUDE), DURATION_S)
    z = np.zeros((len(t), 1))
    q, qd, qdd = (np.hstack([z, x]) for x in m)
    fr = kin.frames(finger, q)
    J = kin.frames_jacobian(fr)
    return {"t": t, "q": q, "tip": fr.tip, "twist": (J @ qd[..., None])[..., 0],
            "acc": kin.tip_acceleration(finger, q, qd, qdd)}


# --------------------------------------------------------------------------------------- K2
def _plane(finger: Finger) -> tuple[np.ndarray, np.ndarray]:
    """Origin and rotation of frame 3 at θ3 = 0: the flexion plane is its x-y plane."""
    T03 = kin.frames(finger, np.zeros(4))["3"]
    return T03[:3, 3], T03[:3, :3]


def in_plane_displacement(finger: Finger, dx: float, dy: float) -> np.ndarray:
    """The 3-D displacement (frame 0) in the flexion plane with the given X and Y parts."""
    _, R = _plane(finger)
    a, b = np.linalg.solve(R[:2, :2], [dx, dy])
    return a * R[:, 0] + b * R[:, 1]


def planar_ik(finger: Finger, u: np.ndarray, v: np.ndarray,
              phi: np.ndarray) -> np.ndarray:
    """Closed-form θ4..θ6 (..., 3) for a tip at (u, v) in frame 3 with flexion angle
    θ4 + θ5 + θ6 = phi, branch θ5 >= 0 (the index's θ5 lower limit is 0); nan if out of reach.
    Used only to check reachability and to cross-check the numerical IK."""
    aB, aC, aD = finger.lengths
    wu, wv = u - aD * np.cos(phi), v - aD * np.sin(phi)
    c5 = (wu**2 + wv**2 - aB**2 - aC**2) / (2 * aB * aC)
    t5 = np.where(np.abs(c5) <= 1, np.arccos(np.clip(c5, -1, 1)), np.nan)
    t4 = np.arctan2(wv, wu) - np.arctan2(aC * np.sin(t5), aB + aC * np.cos(t5))
    return np.stack([t4, t5, phi - t4 - t5], axis=-1)


def path_margin(finger: Finger, q_start: np.ndarray, d: np.ndarray, dphi: float,
                samples: int = 41) -> np.ndarray:
    """Smallest distance (rad) to a joint limit along the straight tip path from each start
    posture (..., 4) (θ3 = 0) by the in-plane displacement d and rotation dphi; negative if
    some point of the path is out of reach or outside the limits."""
    o3, R = _plane(finger)
    lo, hi = ik.limits(finger)
    uv = (kin.frames(finger, q_start).tip - o3) @ R[:, :2]
    duv = R[:, :2].T @ d
    phi = q_start[..., 1:].sum(axis=-1)
    margin = np.full(q_start.shape[:-1], np.inf)
    for s in np.linspace(0.0, 1.0, samples):
        q = planar_ik(finger, uv[..., 0] + s * duv[0], uv[..., 1] + s * duv[1], phi + s * dphi)
        m = np.min(np.concatenate([q - lo[1:], hi[1:] - q], axis=-1), axis=-1)
        margin = np.minimum(margin, np.where(np.isnan(m), -np.inf, m))
    return margin


def start_grid(finger: Finger) -> np.ndarray:
    lo, hi = ik.limits(finger)
    axes = [np.linspace(lo[k], hi[k], GRID) for k in (1, 2, 3)]
    g = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return np.hstack([np.zeros((len(g), 1)), g])


def k2_start(finger: Finger) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Start-posture grid, each one's path margin, and the chosen start (largest margin)."""
    grid = start_grid(finger)
    margins = path_margin(finger, grid, in_plane_displacement(finger, *K2_DISPLACEMENT),
                          K2_ROTATION)
    return grid, margins, grid[np.argmax(margins)]


def k2_targets(finger: Finger, q0: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                          list[ik.Target]]:
    """Path parameter s(t), commanded tip rotations and the IK targets at every sample."""
    s = sigmoid(_time(), 0.0, 1.0, DURATION_S).position
    fr0 = kin.frames(finger, q0)
    p_cmd = fr0.tip + np.outer(s, in_plane_displacement(finger, *K2_DISPLACEMENT))
    z3 = fr0["3"][:3, 2]
    R_cmd = Rotation.from_rotvec(np.outer(s * K2_ROTATION, z3)).as_matrix() @ fr0.rotation
    return s, R_cmd, [ik.Target(position=p, rotation=R, weights=K2_WEIGHTS)
                      for p, R in zip(p_cmd, R_cmd, strict=True)]


def run_k2(finger: Finger) -> dict:
    """Choose the start posture, command the straight tip path, and solve the IK at 1 kHz."""
    grid, margins, q0 = k2_start(finger)
    d_thesis = in_plane_displacement(finger, *THESIS_K2[:2])
    thesis_margins = path_margin(finger, grid, d_thesis, THESIS_K2[2])

    t = _time()
    s, R_cmd, targets = k2_targets(finger, q0)
    p_cmd = np.array([tg.position for tg in targets])
    traj = ik.solve_trajectory(finger, targets, q0, active=PLANAR)

    fr = kin.frames(finger, traj.q)
    rot_err = Rotation.from_matrix(R_cmd @ fr.rotation.swapaxes(-1, -2)).magnitude()
    o3, R3 = _plane(finger)
    uv = (p_cmd - o3) @ R3[:, :2]
    q_closed = planar_ik(finger, uv[:, 0], uv[:, 1], q0[1:].sum() + s * K2_ROTATION)
    # the thesis-signed end pose with all four joints free, from the start closest to reach
    q_t = grid[np.argmax(thesis_margins)]
    fr_t = kin.frames(finger, q_t)
    end_thesis = ik.Target(
        position=fr_t.tip + d_thesis,
        rotation=Rotation.from_rotvec(THESIS_K2[2] * fr_t["3"][:3, 2]).as_matrix()
        @ fr_t.rotation, weights=K2_WEIGHTS)
    thesis_try = ik.solve(finger, end_thesis, q_t)
    return {"t": t, "s": s, "q0": q0, "p_cmd": p_cmd, "traj": traj, "tip": fr.tip,
            "tip_err": np.linalg.norm(fr.tip - p_cmd, axis=1), "rot_err": rot_err,
            "phi": traj.q[:, 1:].sum(axis=1), "q_closed": q_closed,
            "margin": float(margins.max()), "n_grid": len(grid),
            "n_reach": int((margins >= 0).sum()),
            "n_reach_thesis": int((thesis_margins >= 0).sum()),
            "thesis_margin": float(thesis_margins.max()), "thesis_try": thesis_try}


# ---------------------------------------------------------------------------------- figures
def _fig_k1(k1: dict):
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.8))
    for k, (name, style) in enumerate(zip(("θ4", "θ5", "θ6"), ("-", "--", ":"), strict=True)):
        a.plot(k1["t"], k1["q"][:, k + 1], style, lw=2, label=name)
    a.set(xlabel="time (s)", ylabel="joint angle (rad)", title="imposed joint motion")
    a.legend(title="θ4, θ5, θ6 coincide")
    disp = (k1["tip"] - k1["tip"][0]) * MM
    for k, name in enumerate("XYZ"):
        b.plot(k1["t"], disp[:, k], label=name)
    b.set(xlabel="time (s)", ylabel="tip displacement (mm)", title="fingertip (frame 0)")
    b.legend()
    for ax in (a, b):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def _fig_k2(k2: dict):
    import matplotlib.pyplot as plt

    t = k2["t"]
    fig, axes = plt.subplots(3, 1, figsize=(7, 9), sharex=True)
    cmd = (k2["p_cmd"] - k2["p_cmd"][0]) * MM
    got = (k2["tip"] - k2["p_cmd"][0]) * MM
    for k, name in enumerate("XYZ"):
        line, = axes[0].plot(t, cmd[:, k], label=f"{name} commanded")
        axes[0].plot(t[::50], got[::50, k], "o", ms=4, color=line.get_color(),
                     label=f"{name} from IK (FK)")
    axes[0].set(ylabel="tip displacement (mm)", title="commanded linear tip motion")
    axes[0].legend(ncol=3, fontsize=8)
    axes[1].plot(t, k2["s"] * K2_ROTATION, label="commanded")
    axes[1].plot(t[::50], k2["phi"][::50] - k2["phi"][0], "o", ms=4, label="IK: Δ(θ4+θ5+θ6)")
    axes[1].set(ylabel="orientation change (rad)", title="tip orientation about z3")
    axes[1].legend()
    for k, style in zip((1, 2, 3), ("-", "--", ":"), strict=True):
        axes[2].plot(t, k2["traj"].q[:, k], style, lw=2, label=f"θ{k + 3}")
    axes[2].set(xlabel="time (s)", ylabel="joint angle (rad)", title="IK joint angles")
    axes[2].legend()
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def _fig_postures(finger: Finger, k1: dict, k2: dict):
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.5))
    for ax, q, tip, title in ((axes[0], k1["q"], k1["tip"], "K1 (forward)"),
                              (axes[1], k2["traj"].q, k2["tip"], "K2 (inverse)")):
        for i in np.linspace(0, len(q) - 1, 6).astype(int):
            fr = kin.frames(finger, q[i])
            pts = np.array([[0, 0, 0], fr["3"][:3, 3], fr["5"][:3, 3], fr["6"][:3, 3],
                            fr.tip]) * MM
            ax.plot(pts[:, 0], pts[:, 1], "o-", color=plt.cm.viridis(i / len(q)),
                    label=f"t = {i * DT:.1f} s")
        ax.plot(tip[:, 0] * MM, tip[:, 1] * MM, "k:", lw=1, label="tip path")
        ax.set(xlabel="X0 (mm)", ylabel="Y0 (mm)", title=title, aspect="equal")
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    return fig


# ---------------------------------------------------------------------------------- report
def _k1_output(out: ExperimentOutput, k1: dict) -> None:
    disp = (k1["tip"] - k1["tip"][0]) * MM
    final = disp[-1]
    speed = np.linalg.norm(k1["twist"][:, :3], axis=1)
    acc = np.linalg.norm(k1["acc"][:, :3], axis=1)
    out.metrics["K1"] = {
        "final_tip_displacement_mm": {"x": final[0], "y": final[1], "z": final[2],
                                      "norm": np.linalg.norm(final)},
        "peak_tip_speed_m_per_s": speed.max(), "peak_tip_acceleration_m_per_s2": acc.max(),
        "start_posture_rad": k1["q"][0], "end_posture_rad": k1["q"][-1]}
    out.csv("k1_forward", {
        "t_s": k1["t"], **{f"theta{k + 3}_rad": k1["q"][:, k] for k in range(4)},
        "tip_dx_mm": disp[:, 0], "tip_dy_mm": disp[:, 1], "tip_dz_mm": disp[:, 2],
        **{f"tip_v{a}_m_per_s": k1["twist"][:, i] for i, a in enumerate("xyz")},
        **{f"tip_a{a}_m_per_s2": k1["acc"][:, i] for i, a in enumerate("xyz")}})
    out.text("## K1: forward kinematics (Fig. 2.10-2.11)")
    out.text("Index finger (IV), θ1 = θ2 = θ3 = 0 (wrist and abduction fixed). θ4, θ5 and θ6 "
             "start from the straight finger and each move by 1 rad in 1 s. The thesis does not "
             "give the profile; we use the ADAMS STEP sigmoid 3τ² − 2τ³ (τ = t/1 s), the "
             "profile of the project's Appendix A runs, so the three angles coincide. The tip "
             "follows from Eq. 2.8, its velocity from J·θ̇ (Eq. 2.20) and its acceleration from "
             "J·θ̈ + J̇·θ̇ (Eq. 2.23), all in the palm frame 0 (x along the straight fingers, "
             "flexion towards +y).")
    out.table(["axis", "final tip displacement (mm)"],
              [[a, v] for a, v in zip(("X", "Y", "Z", "norm"),
                                      [*final, np.linalg.norm(final)], strict=True)])
    out.figure(_fig_k1(k1), "k1_joints_tip",
               "K1: imposed joint angles (left) and tip displacement in frame 0 (right)")


def _k2_output(out: ExperimentOutput, k2: dict) -> None:
    traj = k2["traj"]
    cmd = (k2["p_cmd"] - k2["p_cmd"][0]) * MM
    got = (k2["tip"] - k2["p_cmd"][0]) * MM
    q_diff = np.abs(traj.q[:, 1:] - k2["q_closed"]).max()
    tt = k2["thesis_try"]
    out.metrics["K2"] = {
        "commanded_displacement_mm": {"x": cmd[-1, 0], "y": cmd[-1, 1], "z": cmd[-1, 2]},
        "commanded_rotation_rad": K2_ROTATION,
        "start_posture_rad": k2["q0"], "end_posture_rad": traj.q[-1],
        "samples": len(k2["t"]), "converged_all": bool(traj.converged.all()),
        "iterations_max": int(traj.iterations.max()),
        "iterations_mean": float(traj.iterations.mean()),
        "iterations_total": int(traj.iterations.sum()),
        "max_tip_path_error_mm": k2["tip_err"].max() * MM,
        "max_orientation_error_rad": k2["rot_err"].max(),
        "max_joint_difference_to_closed_form_rad": q_diff,
        "min_joint_limit_margin_rad": k2["margin"],
        "reachability": {"grid_start_postures": k2["n_grid"],
                         "reachable_as_run": k2["n_reach"],
                         "reachable_with_thesis_signs": k2["n_reach_thesis"],
                         "thesis_signs_best_margin_rad": k2["thesis_margin"],
                         "thesis_signs_ik_converged": tt.converged,
                         "thesis_signs_ik_position_error_mm": tt.position_error * MM}}
    out.csv("k2_inverse", {
        "t_s": k2["t"], "cmd_dx_mm": cmd[:, 0], "cmd_dy_mm": cmd[:, 1], "cmd_dz_mm": cmd[:, 2],
        "cmd_rotation_rad": k2["s"] * K2_ROTATION,
        **{f"theta{k + 3}_rad": traj.q[:, k] for k in range(4)},
        "tip_dx_mm": got[:, 0], "tip_dy_mm": got[:, 1], "tip_dz_mm": got[:, 2],
        "tip_error_mm": k2["tip_err"] * MM, "orientation_error_rad": k2["rot_err"],
        "iterations": traj.iterations, "converged": traj.converged})
    q0 = ", ".join(f"{v:.3f}" for v in k2["q0"])
    out.text("## K2: inverse kinematics (Fig. 2.12)")
    out.text(
        "**Sign of the task.** The thesis commands −60 mm in X, −60 mm in Y and −0.785 rad of "
        "orientation. In this project's frame 0 (Eq. 2.2-2.6 exactly: positive flexion turns x "
        f"towards +y) the index finger cannot follow that motion: of {k2['n_grid']} start "
        f"postures (θ3 = 0) on a {GRID}³ grid over the joint limits, {k2['n_reach_thesis']} "
        "can follow it (on the best one's path a joint leaves its limits by "
        f"{-k2['thesis_margin']:.2f} rad), and the damped least-squares IK with all four "
        "joints free, started from that posture, ends "
        f"{tt.position_error * MM:.1f} mm from it (converged: {tt.converged}). The thesis's "
        "palm frame (ADAMS) presumably had y pointing to the other side of the palm; mirroring "
        "y flips ΔY and the sense of a rotation about z, so we run "
        f"ΔX = {K2_DISPLACEMENT[0] * MM:.0f} mm, ΔY = +{K2_DISPLACEMENT[1] * MM:.0f} mm, "
        f"Δorientation = +{K2_ROTATION} rad (a flexion), which {k2['n_reach']} of the grid "
        "postures can follow.")
    out.text(
        "**Task.** θ3 stays at 0, so the tip moves in the flexion plane (the x3-y3 plane, "
        "tilted by ϕm = −0.07 rad about y0); the straight commanded line lies in that plane, "
        f"which fixes its Z change at {cmd[-1, 2]:.2f} mm. The IK weights X and Y (1 per m), "
        "not Z, and the rotation about z0 (0.05 m per rad): with θ3 locked the orientation "
        "error lies along the flexion axis z3, so it vanishes exactly when θ4 + θ5 + θ6 has "
        "the commanded value. The path follows the same 3τ² − 2τ³ profile over 1 s, sampled "
        f"at 1 kHz ({len(k2['t'])} samples); each IK solve starts from the previous solution "
        "(tolerance 1e-10 on the weighted error).")
    out.text(
        f"**Start posture** θ3..θ6 = ({q0}) rad: the posture on the grid whose whole path "
        f"keeps the largest distance to the joint limits ({k2['margin']:.3f} rad), computed "
        "with the closed-form planar solution (θ5 ≥ 0 branch, the index's θ5 lower limit is 0)."
        " The same closed form cross-checks the numerical IK: the joint angles agree within "
        f"{q_diff:.1e} rad.")
    out.table(["metric", "value"], [
        ["converged at every sample", bool(traj.converged.all())],
        ["max tip-path error (mm)", k2["tip_err"].max() * MM],
        ["max orientation error (rad)", k2["rot_err"].max()],
        ["IK iterations per sample (max / mean)",
         f"{traj.iterations.max()} / {traj.iterations.mean():.2f}"],
        ["end posture θ3..θ6 (rad)", ", ".join(f"{v:.3f}" for v in traj.q[-1])]])
    out.figure(_fig_k2(k2), "k2_inverse",
               "K2: commanded tip path (lines) and the FK of the IK solution (markers), "
               "orientation change, and the IK joint angles")


def run(out: ExperimentOutput) -> None:
    finger = load_hand().fingers[FINGER]
    k1, k2 = run_k1(finger), run_k2(finger)
    _k1_output(out, k1)
    _k2_output(out, k2)
    out.figure(_fig_postures(finger, k1, k2), "k_postures",
               "The index finger in the X0-Y0 plane at 0, 0.2, ..., 1 s, with the tip path")
