"""Hydrostatic polytropic column under uniform gravity on fixed wall particles:
tests that the derived pressure force balances an external potential (- rho g y
in the Lagrangian) and that wall particles need no special code. Exact: it
stays at rest. No dissipation, so any motion is the conservative scheme's own
equilibrium error (and is not damped away)."""

from __future__ import annotations

import numpy as np

from lagrange2c.front.builder import SpecBuilder
from lagrange2c.simulate.scenes import _util as U
from lagrange2c.simulate.scenes.base import Scene

K, GAMMA, G = 1.0, 1.4, 1.0  # P = K rho^gamma; scale height c^2/g = 1.4
RHO_BOTTOM, HEIGHT, LAYERS = 1.0, 1.0, 4  # see dam_break.LAYERS
KERNEL, H_OVER_DX = "quintic_spline", 1.0  # lattice gradient error 7e-4

MODEL = SpecBuilder("hydrostatic_2d", 2, "rho*v2/2 - rho*u - rho*g*y",
                    {"u": "K*rho**(gamma - 1)/(gamma - 1)"}, {"K": K, "gamma": GAMMA, "g": G},
                    KERNEL, smoothing="fixed", box=([0.0, -0.5], [1.0, 2.0], [True, False]))


def density(y):
    """dP/dy = -rho g with P = K rho^gamma: rho^(gamma-1) linear in y."""
    base = RHO_BOTTOM ** (GAMMA - 1) - (GAMMA - 1) * G * np.asarray(y) / (K * GAMMA)
    return base ** (1 / (GAMMA - 1))


def initial(n, lid=True):
    """Uniform n x n lattice in [0,1)^2, masses m = rho(y) dx^2 (lattice-corrected),
    plus LAYERS rows of fixed particles below (and, with lid, above) carrying the
    continued profile, so the first fluid rows see a full kernel of it."""
    dx = 1.0 / n
    rows_lo, rows_hi = LAYERS, LAYERS if lid else 0
    x = U.grid([n, n + rows_lo + rows_hi], [0, -rows_lo * dx], [1, HEIGHT + rows_hi * dx])
    m, h = U.mass_and_h(density(x[:, 1]), dx, 2, KERNEL, q=H_OVER_DX)
    fixed = (x[:, 1] < 0) | (x[:, 1] > HEIGHT)
    return U.state(x, np.zeros_like(x), m, h, fixed=fixed)


def intended(n):
    y = initial(n)["x"][:, 1]
    return {"rho": density(y), "pressure": K * density(y) ** GAMMA}


def exact(snap):
    y = np.asarray(snap["x"])[:, 1]
    return {"rho": density(y), "speed": np.zeros(len(y)), "pressure": K * density(y) ** GAMMA}


def plot(snap, path, valid=True):
    yl = np.linspace(-0.1, HEIGHT + 0.1, 200)
    U.plot_2d("hydrostatic", snap, path, color="rho", xlabel="y",
              profile=(np.asarray(snap["x"])[:, 1], snap["rho"], yl, density(yl) if valid else None, "rho"))


SCENES = [Scene(name="hydrostatic", description="polytropic column (gamma 1.4) at rest under "
                "gravity, fixed wall particles below and above, periodic in x",
                model=MODEL, t_end=2.0, initial=initial, default_n=16, dimension=2,
                exact=exact, plot=plot, min_particles=6,
                particles="particles per side of the unit column (n^2 fluid particles, "
                          "8 n in the walls)")]
