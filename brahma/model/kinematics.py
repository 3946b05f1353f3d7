"""Forward kinematics, geometric Jacobian and the J̇·θ̇ term of one finger (thesis §2.3).

The `Finger` (brahma.model.params) is the model; the per-configuration result is a
`FingerFrames` (the data). Every function takes the finger joint angles q = (theta3, theta4,
theta5, theta6) with shape (..., 4) for any batch shape, and the wrist angles theta1, theta2
(default 0: the wrist is fixed in this work, T01 = T12 = I), scalars or arrays broadcastable to
q[..., 0]. Results are in the palm frame 0, SI units.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from brahma.model.params import Finger

FRAME_NAMES = ("1", "2", "3", "3'", "4", "5", "6")
# Joint theta_k turns about one axis of the frame right after it; that axis is fixed in both
# frames, so in frame 0 it is a column of T0k. (frame index in FRAME_NAMES, axis column)
_JOINT_AXES = ((0, 1), (1, 2), (2, 1), (4, 2), (5, 2), (6, 2))  # theta1..theta6
WRIST_JOINTS = 2  # theta1, theta2 come first in the full 6-joint chain


def _homogeneous(shape: tuple[int, ...]) -> np.ndarray:
    T = np.zeros((*shape, 4, 4))
    T[..., 3, 3] = 1.0
    return T


def _rot_z(angle: np.ndarray, x: float = 0.0) -> np.ndarray:
    """[[c,-s,0,x],[s,c,0,0],[0,0,1,0],[0,0,0,1]]: Eq. 2.2-2.4, and T12 = Rot_z(theta2)."""
    c, s = np.cos(angle), np.sin(angle)
    T = _homogeneous(np.shape(angle))
    T[..., 0, 0], T[..., 0, 1], T[..., 1, 0], T[..., 1, 1] = c, -s, s, c
    T[..., 2, 2] = 1.0
    T[..., 0, 3] = x
    return T


def _rot_y(angle: np.ndarray, x: float = 0.0, z: float = 0.0) -> np.ndarray:
    """[[c,0,s,x],[0,1,0,0],[-s,0,c,z],[0,0,0,1]]: Eq. 2.5, and T01 = Rot_y(theta1)."""
    c, s = np.cos(angle), np.sin(angle)
    T = _homogeneous(np.shape(angle))
    T[..., 0, 0], T[..., 0, 2], T[..., 2, 0], T[..., 2, 2] = c, s, -s, c
    T[..., 1, 1] = 1.0
    T[..., 0, 3], T[..., 2, 3] = x, z
    return T


def _rot_x(angle: float) -> np.ndarray:
    """[[1,0,0,0],[0,c,-s,0],[0,s,c,0],[0,0,0,1]]: Eq. 2.6 (thumb, T3'3 = Rot_x(phi_p))."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]])


@dataclass(frozen=True)
class FingerFrames:
    """Frames of one finger at one (or a batch of) configuration(s), all in frame 0."""

    T: np.ndarray  # (..., 7, 4, 4): T01, T02, T03, T03', T04, T05, T06 (partial products, Eq. 2.8)
    tip: np.ndarray  # (..., 3): r_P^0, the fingertip (Eq. 2.1, 2.8)

    def __getitem__(self, name: str) -> np.ndarray:
        """T0<name> for a frame name in FRAME_NAMES, e.g. frames["3'"]."""
        if name not in FRAME_NAMES:
            raise KeyError(f"unknown frame {name!r}; expected one of {FRAME_NAMES}")
        return self.T[..., FRAME_NAMES.index(name), :, :]

    @property
    def rotation(self) -> np.ndarray:
        """(..., 3, 3): orientation of the distal phalanx, frame 6 in frame 0."""
        return self.T[..., 6, :3, :3]

    @property
    def axes(self) -> np.ndarray:
        """(..., 6, 3): unit axes of theta1..theta6 in frame 0."""
        return np.stack([self.T[..., f, :3, c] for f, c in _JOINT_AXES], axis=-2)

    @property
    def origins(self) -> np.ndarray:
        """(..., 6, 3): a point on each joint axis (theta1..theta6) in frame 0."""
        return np.stack([self.T[..., f, :3, 3] for f, _ in _JOINT_AXES], axis=-2)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b over the last axis (np.cross has a large overhead on small arrays)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _angles(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (4,):
        raise ValueError(f"expected finger joint angles of shape (..., 4), got {q.shape}")
    return q


def frames(finger: Finger, q: np.ndarray, theta1: float | np.ndarray = 0.0,
           theta2: float | np.ndarray = 0.0) -> FingerFrames:
    """Forward kinematics: every frame and the fingertip (Eq. 2.1-2.8)."""
    q = _angles(q)
    batch = q.shape[:-1]
    aB, aC, aD = finger.lengths
    local = [
        _rot_y(np.broadcast_to(theta1, batch)),                      # T01 (wrist)
        _rot_z(np.broadcast_to(theta2, batch)),                      # T12 (wrist)
        _rot_y(q[..., 0] + finger.phi_m, finger.aA, finger.dA),      # T23, Eq. 2.5
        np.broadcast_to(_rot_x(finger.phi_p), (*batch, 4, 4)),       # T3'3, Eq. 2.6
        _rot_z(q[..., 1]),                                           # T34, Eq. 2.4
        _rot_z(q[..., 2], aB),                                       # T45, Eq. 2.3
        _rot_z(q[..., 3], aC),                                       # T56, Eq. 2.2
    ]
    chain = [local[0]]
    for T in local[1:]:
        chain.append(chain[-1] @ T)
    T0 = np.stack(chain, axis=-3)
    T06 = T0[..., 6, :, :]
    tip = T06[..., :3, :3] @ np.array([aD, 0.0, 0.0]) + T06[..., :3, 3]  # Eq. 2.1, 2.8
    return FingerFrames(T=T0, tip=tip)


def forward_kinematics(finger: Finger, q: np.ndarray, theta1: float | np.ndarray = 0.0,
                       theta2: float | np.ndarray = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Fingertip position (..., 3) and distal orientation R06 (..., 3, 3) in frame 0 (Eq. 2.8)."""
    fr = frames(finger, q, theta1, theta2)
    return fr.tip, fr.rotation


def frames_jacobian(fr: FingerFrames, *, wrist: bool = False) -> np.ndarray:
    """Geometric Jacobian at the tip from computed frames (Eq. 2.20): maps joint rates to
    [v; ω] in frame 0. Columns theta3..theta6 (..., 6, 4), or theta1..theta6 if `wrist`."""
    first = 0 if wrist else WRIST_JOINTS
    z = fr.axes[..., first:, :]
    r = fr.tip[..., None, :] - fr.origins[..., first:, :]
    return np.concatenate([_cross(z, r), z], axis=-1).swapaxes(-1, -2)


def jacobian(finger: Finger, q: np.ndarray, theta1: float | np.ndarray = 0.0,
             theta2: float | np.ndarray = 0.0, *, wrist: bool = False) -> np.ndarray:
    """Geometric Jacobian of the tip, [v; ω] in frame 0 (Eq. 2.20-2.21); 6x4, or 6x6 with the
    wrist columns theta1, theta2 first."""
    return frames_jacobian(frames(finger, q, theta1, theta2), wrist=wrist)


def frames_jacobian_dot_qdot(fr: FingerFrames, qd: np.ndarray) -> np.ndarray:
    """J̇·θ̇ of Eq. 2.23 (..., 6) from computed frames, for finger rates qd = (theta3..6 rates),
    wrist at rest. Analytic: for a revolute column [z × (p − o); z],
    d/dt column = [ż × (p − o) + z × (ṗ − ȯ); ż], with ż = ω × z (ω of the body before the
    joint), ṗ the tip velocity and ȯ the velocity of the axis point."""
    qd = _angles(qd)
    z = fr.axes[..., WRIST_JOINTS:, :]
    o = fr.origins[..., WRIST_JOINTS:, :]
    r = fr.tip[..., None, :] - o             # axis points to the tip
    w = z * qd[..., :, None]                 # z_k θ̇_k
    omega = np.cumsum(w, axis=-2) - w        # ω of the body before joint k (palm: 0)
    # ȯ_k: o_k and o_(k-1) both lie on the body between joints k-1 and k
    o_dot = np.zeros_like(o)
    o_dot[..., 1:, :] = np.cumsum(_cross(omega[..., 1:, :], o[..., 1:, :] - o[..., :-1, :]),
                                  axis=-2)
    p_dot = _cross(w, r).sum(axis=-2)
    z_dot = _cross(omega, z)
    lin = (qd[..., :, None] * (_cross(z_dot, r) + _cross(z, p_dot[..., None, :] - o_dot))
           ).sum(axis=-2)
    ang = (qd[..., :, None] * z_dot).sum(axis=-2)
    return np.concatenate([lin, ang], axis=-1)


def jacobian_dot_qdot(finger: Finger, q: np.ndarray, qd: np.ndarray,
                      theta1: float | np.ndarray = 0.0,
                      theta2: float | np.ndarray = 0.0) -> np.ndarray:
    """J̇·θ̇ (..., 6): the tip's [linear; angular] acceleration at zero joint acceleration
    (Eq. 2.23), wrist fixed."""
    return frames_jacobian_dot_qdot(frames(finger, q, theta1, theta2), qd)


def tip_acceleration(finger: Finger, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                     theta1: float | np.ndarray = 0.0,
                     theta2: float | np.ndarray = 0.0) -> np.ndarray:
    """[a; α] of the tip in frame 0: J·θ̈ + J̇·θ̇ (Eq. 2.22-2.23), wrist fixed."""
    fr = frames(finger, q, theta1, theta2)
    J = frames_jacobian(fr)
    return (J @ _angles(qdd)[..., None])[..., 0] + frames_jacobian_dot_qdot(fr, qd)
