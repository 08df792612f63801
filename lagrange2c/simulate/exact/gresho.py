"""Gresho-Chan vortex: a stationary, rotating, pressure-supported flow.

Gresho & Chan (1990), Int. J. Numer. Meth. Fluids 11, 621; the form used in
SPH tests (e.g. Springel 2010, MNRAS 401, 791, sect. 8.1): rho = 1, gamma = 5/3,
piecewise-linear v_phi balanced by dP/dr = rho v_phi^2 / r, so any evolution of
an SPH realisation is numerical error.
"""

import numpy as np

__all__ = ["RHO", "GAMMA", "v_phi", "pressure", "velocity"]

RHO = 1.0
GAMMA = 5.0 / 3.0


def v_phi(r):
    """Azimuthal velocity: 5r (r < 0.2), 2 - 5r (0.2 <= r < 0.4), 0 beyond."""
    r = np.asarray(r, dtype=float)
    return np.where(r < 0.2, 5.0 * r, np.where(r < 0.4, 2.0 - 5.0 * r, 0.0))


def pressure(r):
    """Pressure in radial equilibrium, continuous at r = 0.2 and 0.4."""
    r = np.asarray(r, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        mid = 9.0 + 12.5 * r**2 - 20.0 * r + 4.0 * np.log(5.0 * r)
    return np.where(r < 0.2, 5.0 + 12.5 * r**2,
                    np.where(r < 0.4, mid, 3.0 + 4.0 * np.log(2.0)))


def velocity(x, y, center=(0.5, 0.5)):
    """Cartesian (vx, vy) = v_phi(r) (-dy/r, dx/r) about center (0 at the centre)."""
    dx = np.asarray(x, dtype=float) - center[0]
    dy = np.asarray(y, dtype=float) - center[1]
    r = np.hypot(dx, dy)
    # v_phi/r is 5 for r < 0.2, so the ratio is finite at the centre
    with np.errstate(divide="ignore", invalid="ignore"):
        w = np.where(r > 0.0, v_phi(r) / r, 5.0)
    return -w * dy, w * dx
