"""GENERATED FILE, do not edit. Closed-form planar flexion dynamics of one finger
(thesis Appendix A, Eq. A4-A6, A9), written by `brahma.model.lagrange_derivation`.
Regenerate with: python -m brahma.model.lagrange_derivation

q = (theta4, theta5, theta6), dq their rates; p the flat parameter tuple
(m4, m5, m6, aB, aC, cx4, cy4, cx5, cy5, cx6, cy6, Izz4, Izz5, Izz6, gx, gy)
(SI units; COM and Izz in each link's frame, gravity components in frame 3).
Use the wrappers in `brahma.model.lagrange`.
"""
# ruff: noqa: E501

from math import cos, sin

import numpy as np


def mass_matrix(q, p):
    """D(q), Eq. A4."""
    m4 = p[0]
    m5 = p[1]
    m6 = p[2]
    aB = p[3]
    aC = p[4]
    cx4 = p[5]
    cy4 = p[6]
    cx5 = p[7]
    cy5 = p[8]
    cx6 = p[9]
    cy6 = p[10]
    Izz4 = p[11]
    Izz5 = p[12]
    Izz6 = p[13]
    q5 = q[1]
    q6 = q[2]
    x0 = aB**2
    x1 = aB*cy5*sin(q5)
    x2 = aB*cos(q5)
    x3 = cx5*x2
    x4 = cx5**2 + cy5**2
    x5 = q5 + q6
    x6 = aB*cy6*sin(x5)
    x7 = aC*x2
    x8 = aB*cx6*cos(x5)
    x9 = aC*cy6*sin(q6)
    x10 = aC*cx6*cos(q6)
    x11 = cx6**2 + cy6**2
    x12 = aC**2 + 2*x10 + x11 - 2*x9
    x13 = Izz5 + Izz6
    x14 = -x6 + x8
    x15 = m5*(-x1 + x3 + x4) + m6*(x12 + x14 + x7) + x13
    x16 = x10 + x11 - x9
    x17 = Izz6 + m6*(x14 + x16)
    x18 = Izz6 + m6*x16
    return np.array([
        [Izz4 + m4*(cx4**2 + cy4**2) + m5*(x0 - 2*x1 + 2*x3 + x4) + m6*(x0 + x12 - 2*x6 + 2*x7 + 2*x8) + x13, x15, x17],
        [x15, m5*x4 + m6*x12 + x13, x18],
        [x17, x18, Izz6 + m6*x11],
    ])


def coriolis_matrix(q, dq, p):
    """C(q, dq) from Christoffel symbols, Eq. A5/A8."""
    m5 = p[1]
    m6 = p[2]
    aB = p[3]
    aC = p[4]
    cx5 = p[7]
    cy5 = p[8]
    cx6 = p[9]
    cy6 = p[10]
    q5 = q[1]
    q6 = q[2]
    dq4 = dq[0]
    dq5 = dq[1]
    dq6 = dq[2]
    x0 = aB*dq5
    x1 = sin(q5)
    x2 = aC*m6
    x3 = x1*x2
    x4 = m5*x0
    x5 = cx5*x1
    x6 = cy5*cos(q5)
    x7 = cx6*sin(q6)
    x8 = dq6*x7
    x9 = x2*x8
    x10 = cy6*cos(q6)
    x11 = dq6*x10
    x12 = x11*x2
    x13 = q5 + q6
    x14 = cx6*sin(x13)
    x15 = aB*x14
    x16 = dq5*x15
    x17 = dq6*x15
    x18 = cy6*cos(x13)
    x19 = aB*x18
    x20 = dq5*x19
    x21 = dq6*x19
    x22 = m6*x16 + m6*x17 + m6*x20 + m6*x21 + x0*x3 + x12 + x4*x5 + x4*x6 + x9
    x23 = aB*dq4
    x24 = m5*x23
    x25 = x14*x23
    x26 = x18*x23
    x27 = m6*x25 + m6*x26 + x23*x3 + x24*x5 + x24*x6
    x28 = dq4*x7
    x29 = dq5*x7
    x30 = dq4*x10
    x31 = dq5*x10
    x32 = aC*x28 + aC*x29 + aC*x30 + aC*x31 + x25 + x26
    x33 = x28 + x29 + x30 + x31
    return np.array([
        [-x22, -x22 - x27, -m6*(aC*x11 + aC*x8 + x16 + x17 + x20 + x21 + x32)],
        [-x12 + x27 - x9, -dq6*x2*(x10 + x7), -x2*(x11 + x33 + x8)],
        [m6*x32, x2*x33, 0],
    ])


def coriolis_torque(q, dq, p):
    """C(q, dq) dq: centripetal and Coriolis torques, Eq. A3."""
    m5 = p[1]
    m6 = p[2]
    aB = p[3]
    aC = p[4]
    cx5 = p[7]
    cy5 = p[8]
    cx6 = p[9]
    cy6 = p[10]
    q5 = q[1]
    q6 = q[2]
    dq4 = dq[0]
    dq5 = dq[1]
    dq6 = dq[2]
    x0 = dq5**2
    x1 = aC*x0
    x2 = sin(q5)
    x3 = aB*x2
    x4 = m6*x3
    x5 = m5*x0
    x6 = cx5*x3
    x7 = q5 + q6
    x8 = sin(x7)
    x9 = cx6*x8
    x10 = aB*m6
    x11 = x10*x9
    x12 = dq6**2
    x13 = cos(q5)
    x14 = aB*cy5*x13
    x15 = cos(x7)
    x16 = cy6*x15
    x17 = x10*x16
    x18 = 2*dq4
    x19 = dq5*x18
    x20 = aC*x19
    x21 = m5*x19
    x22 = dq6*x11
    x23 = 2*dq5
    x24 = dq6*x17
    x25 = cx6*sin(q6)
    x26 = aC*m6
    x27 = x12*x26
    x28 = cy6*cos(q6)
    x29 = dq6*x26
    x30 = x25*x29
    x31 = x28*x29
    x32 = x18*x30 + x18*x31 + x23*x30 + x23*x31 + x25*x27 + x27*x28
    x33 = dq4**2
    x34 = aC*x33
    x35 = aB*x33
    return np.array([-x0*x11 - x0*x17 - x1*x4 - x11*x12 - x11*x19 - x12*x17 - x14*x21 - x14*x5 - x17*x19 - x18*x22 - x18*x24 - x20*x4 - x21*x6 - x22*x23 - x23*x24 - x32 - x5*x6, aB*aC*m6*x2*x33 + aB*cx5*m5*x2*x33 + aB*cx6*m6*x33*x8 + aB*cy5*m5*x13*x33 + aB*cy6*m6*x15*x33 - x32, m6*(x1*x25 + x1*x28 + x16*x35 + x20*x25 + x20*x28 + x25*x34 + x28*x34 + x35*x9)])


def gravity(q, p):
    """G(q), Eq. A6."""
    m4 = p[0]
    m5 = p[1]
    m6 = p[2]
    aB = p[3]
    aC = p[4]
    cx4 = p[5]
    cy4 = p[6]
    cx5 = p[7]
    cy5 = p[8]
    cx6 = p[9]
    cy6 = p[10]
    gx = p[14]
    gy = p[15]
    q4 = q[0]
    q5 = q[1]
    q6 = q[2]
    x0 = sin(q4)
    x1 = gx*x0
    x2 = aB*m5
    x3 = aB*m6
    x4 = cx4*m4
    x5 = cos(q4)
    x6 = cy4*m4
    x7 = gy*x5
    x8 = q4 + q5
    x9 = sin(x8)
    x10 = gx*x9
    x11 = aC*m6
    x12 = cx5*m5
    x13 = cos(x8)
    x14 = cy5*m5
    x15 = gy*x13
    x16 = q6 + x8
    x17 = sin(x16)
    x18 = cx6*gx*x17
    x19 = cos(x16)
    x20 = cy6*gx*x19
    x21 = cy6*gy*x17
    x22 = cx6*gy*x19
    x23 = gx*x13*x14 + gy*x14*x9 + m6*x18 + m6*x20 + m6*x21 - m6*x22 + x10*x11 + x10*x12 - x11*x15 - x12*x15
    return np.array([gx*x5*x6 + gy*x0*x6 + x1*x2 + x1*x3 + x1*x4 - x2*x7 + x23 - x3*x7 - x4*x7, x23, m6*(x18 + x20 + x21 - x22)])


def mass_matrix_dot(q, dq, p):
    """dD/dt along (q, dq)."""
    m5 = p[1]
    m6 = p[2]
    aB = p[3]
    aC = p[4]
    cx5 = p[7]
    cy5 = p[8]
    cx6 = p[9]
    cy6 = p[10]
    q5 = q[1]
    q6 = q[2]
    dq5 = dq[1]
    dq6 = dq[2]
    x0 = cx6*sin(q6)
    x1 = aC*dq6
    x2 = x0*x1
    x3 = m6*x2
    x4 = cy6*cos(q6)
    x5 = x1*x4
    x6 = m6*x5
    x7 = aB*dq5
    x8 = x7*sin(q5)
    x9 = q5 + q6
    x10 = cx6*sin(x9)
    x11 = x10*x7
    x12 = aB*dq6
    x13 = x10*x12
    x14 = cy6*cos(x9)
    x15 = x14*x7
    x16 = x12*x14
    x17 = aC*m6*x8 + cx5*m5*x8 + cy5*m5*x7*cos(q5) + m6*x11 + m6*x13 + m6*x15 + m6*x16
    x18 = -x17 - 2*x3 - 2*x6
    x19 = -m6*(x11 + x13 + x15 + x16 + x2 + x5)
    x20 = m6*x1*(x0 + x4)
    x21 = -x20
    return np.array([
        [-2*x17 - 2*x3 - 2*x6, x18, x19],
        [x18, -2*x20, x21],
        [x19, x21, 0],
    ])


def kinetic_energy(q, dq, p):
    """K = dq' D dq / 2."""
    m4 = p[0]
    m5 = p[1]
    m6 = p[2]
    aB = p[3]
    aC = p[4]
    cx4 = p[5]
    cy4 = p[6]
    cx5 = p[7]
    cy5 = p[8]
    cx6 = p[9]
    cy6 = p[10]
    Izz4 = p[11]
    Izz5 = p[12]
    Izz6 = p[13]
    q5 = q[1]
    q6 = q[2]
    dq4 = dq[0]
    dq5 = dq[1]
    dq6 = dq[2]
    x0 = dq4*dq5
    x1 = Izz6*dq6
    x2 = dq4**2
    x3 = (1/2)*x2
    x4 = dq5**2
    x5 = (1/2)*x4
    x6 = (1/2)*dq6**2
    x7 = aC**2
    x8 = m6*x0
    x9 = cx5**2
    x10 = m5*x0
    x11 = cx6**2
    x12 = dq6*m6
    x13 = dq4*x12
    x14 = dq5*x12
    x15 = cy5**2
    x16 = cy6**2
    x17 = cos(q5)
    x18 = aB*x17
    x19 = aC*x8
    x20 = cx6*cos(q6)
    x21 = aC*x20
    x22 = aB**2
    x23 = m5*x3
    x24 = m6*x3
    x25 = m6*x5
    x26 = m4*x3
    x27 = m5*x5
    x28 = m6*x6
    x29 = aC*m6
    x30 = aB*x2
    x31 = x17*x30
    x32 = x2*x29
    x33 = x29*x4
    x34 = cy5*sin(q5)
    x35 = 2*x19
    x36 = cy6*sin(q6)
    x37 = aC*x36
    x38 = q5 + q6
    x39 = cx6*cos(x38)
    x40 = aB*x39
    x41 = m6*x30
    x42 = cy6*sin(x38)
    x43 = aB*x42
    return Izz4*x3 + Izz5*x0 + Izz5*x3 + Izz5*x5 + Izz6*x0 + Izz6*x3 + Izz6*x5 + Izz6*x6 - aB*x10*x34 + cx4**2*x26 + cx5*m5*x31 + cx5*x10*x18 + cy4**2*x26 + dq4*x1 + dq5*x1 - m5*x30*x34 + x10*x15 + x10*x9 + x11*x13 + x11*x14 + x11*x24 + x11*x25 + x11*x28 + x11*x8 + x13*x16 + x13*x21 - x13*x37 + x13*x40 - x13*x43 + x14*x16 + x14*x21 - x14*x37 + x15*x23 + x15*x27 + x16*x24 + x16*x25 + x16*x28 + x16*x8 + x18*x19 + x20*x32 + x20*x33 + x20*x35 + x22*x23 + x22*x24 + x23*x9 + x24*x7 + x25*x7 + x27*x9 + x29*x31 - x32*x36 - x33*x36 - x35*x36 + x39*x41 + x40*x8 - x41*x42 - x43*x8 + x7*x8


def potential_energy(q, p):
    """P = -sum m_i g . r_i (zero at the MCP joint level)."""
    m4 = p[0]
    m5 = p[1]
    m6 = p[2]
    aB = p[3]
    aC = p[4]
    cx4 = p[5]
    cy4 = p[6]
    cx5 = p[7]
    cy5 = p[8]
    cx6 = p[9]
    cy6 = p[10]
    gx = p[14]
    gy = p[15]
    q4 = q[0]
    q5 = q[1]
    q6 = q[2]
    x0 = gx*m5
    x1 = cos(q4)
    x2 = aB*x1
    x3 = gx*m6
    x4 = sin(q4)
    x5 = gy*x4
    x6 = aB*x5
    x7 = q4 + q5
    x8 = cos(x7)
    x9 = sin(x7)
    x10 = gy*x9
    x11 = q6 + x7
    x12 = cos(x11)
    x13 = sin(x11)
    x14 = gy*m6
    return -aC*m6*x10 - aC*x3*x8 - cx4*gx*m4*x1 - cx4*m4*x5 - cx5*m5*x10 - cx5*x0*x8 - cx6*x12*x3 - cx6*x13*x14 + cy4*gx*m4*x4 - cy4*gy*m4*x1 + cy5*gx*m5*x9 - cy5*gy*m5*x8 + cy6*gx*m6*x13 - cy6*x12*x14 - m5*x6 - m6*x6 - x0*x2 - x2*x3
