"""Gresho-Chan vortex: a stationary, pressure-supported rotation; tests how well
the scheme keeps an equilibrium with shear (the viscosity, scaled by Balsara's shear
limiter, should stay off in the rotation). Setup as Springel (2010), sect. 8.1."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from lagrange2c.front.builder import SpecBuilder
from lagrange2c.simulate.exact import gresho as G
from lagrange2c.simulate.scenes import _util as U
from lagrange2c.simulate.scenes.base import Scene

ETA = 1.2
KERNEL = "quintic_spline"  # lattice gradient error 6e-4 (wendland_c4: 3%)
CENTER = (0.5, 0.5)

MODEL = SpecBuilder("entropy_gas_2d", 2, "rho*v2/2 - rho*u",
                    {"u": "A*rho**(gamma - 1)/(gamma - 1)"}, {"gamma": G.GAMMA}, KERNEL,
                    smoothing="adaptive", eta=ETA, fields=["A"],
                    box=([0.0, 0.0], [1.0, 1.0], True))


def _r(x):
    return np.hypot(x[:, 0] - CENTER[0], x[:, 1] - CENTER[1])


def initial(n):
    x = U.grid([n, n], [0, 0], [1, 1])
    m, h = U.mass_and_h(np.full(len(x), G.RHO), 1.0 / n, 2, KERNEL, eta=ETA)
    v = np.stack(G.velocity(x[:, 0], x[:, 1], CENTER), axis=1)
    return U.state(x, v, m, h, A=G.pressure(_r(x)) / G.RHO**G.GAMMA)


def intended(n):
    x = initial(n)["x"]
    return {"rho": np.full(len(x), G.RHO), "pressure": G.pressure(_r(x))}


def exact(snap):
    x = np.asarray(snap["x"])
    vx, vy = G.velocity(x[:, 0], x[:, 1], CENTER)
    return {"vx": vx, "vy": vy, "speed": np.abs(G.v_phi(_r(x))),
            "pressure": G.pressure(_r(x))}


def plot(snap, path, valid=True):
    x = np.asarray(snap["x"])
    r = _r(x)
    rl = np.linspace(0, 0.5, 300)
    U.plot_2d("gresho", snap, path, color="speed",
              profile=(r, U.speed(snap["v"]), rl, G.v_phi(rl) if valid else None, "v_phi"))


# The viscosity of "gresho_classic" (issue 20, first part): the Morris-Monaghan switch
# (alpha in [0.05, 1]) on velocities reconstructed to the pair midpoint (Rosswog 2020).
# "gresho" (issue 20): constant alpha 1 scaled by Balsara's (1995) shear limiter
# |div v| / (|div v| + |curl v| + eps c/h), from the reconstruction's linearly exact
# velocity gradient: ~0 in the vortex's shear (|curl v| = 10), ~1 where the lattice noise
# compresses, so the noise is still damped (with the switch as well, alpha decays to 0.05
# and the limiter then removes the rest: the noise grows, t = 1 gets worse). Speed L1,
# t = 0.25, n = 12 / 16 / 24: 0.0734 / 0.0575 / 0.0518 against 0.104 / 0.0726 / 0.0558;
# t = 1, n = 16 / 24: 0.135 / 0.093 against 0.150 / 0.101 (docs/scenes.md).
CLASSIC = {"viscosity": {"alpha": 1.0, "beta": 2.0, "reconstruction": "limited_linear"},
           "switch": {"kind": "morris_monaghan", "alpha_min": 0.05, "alpha_max": 1.0}}
SCHEME = {"viscosity": {**CLASSIC["viscosity"], "shear_limiter": "balsara"}}

_GRESHO = Scene(name="gresho", description="Gresho-Chan vortex (rho 1, gamma 5/3), stationary",
                model=MODEL, t_end=1.0, initial=initial, default_n=32, dimension=2,
                dissipation=SCHEME, exact=exact, plot=plot,
                particles="particles per side (n^2 in all)", min_particles=8)
SCENES = [_GRESHO, replace(_GRESHO, name="gresho_classic", dissipation=CLASSIC,
                           description="Gresho-Chan vortex with the viscosity before the "
                                       "Balsara limiter (issue 20): switch and reconstruction")]
