"""A small linear test system with the integrators' protocol and a known exact solution."""

import numpy as np

from brahma.sim.integrators import zoh_matrices


class Toy:
    """x = [p, w, z]: p' = w, w' = -k p - c w + b z, z' = -a z + g u (z is the 'drive' state).

    With `all_linear`, every state is declared affine (linear_index = all), so the exact-hold
    integrator must reproduce the matrix-exponential solution to round-off.
    """

    def __init__(self, k=4.0, c=0.5, b=2.0, a=3.0, g=1.5, all_linear=False):
        self.A = np.array([[0, 1, 0], [-k, -c, b], [0, 0, -a]], dtype=float)
        self.B = np.array([[0.0], [0.0], [g]])
        self.n_states, self.n_inputs, self.n_positions = 3, 1, 1
        self.linear_index = np.arange(3) if all_linear else np.array([2])
        self.F = self.A.copy() if all_linear else np.vstack([[0, 1, 0], [0, 0, 0], self.A[2]])
        self.G = self.B.copy()

    def derivatives(self, t, x, u, out=None):
        out = np.empty(3) if out is None else out
        out[:] = self.A @ x + self.B @ u
        return out

    def jacobians(self, t, x, u):
        return self.A, self.B

    def applied_input(self, u, out=None):
        if out is None:
            return np.array(u, dtype=float)
        out[:] = u
        return out

    def exact(self, x0, u, t):
        """x(t) from x0 with u constant."""
        phi, gam = zoh_matrices(self.A, self.B, t)
        return phi @ x0 + gam @ np.atleast_1d(u)
