"""Gresho-Chan vortex: a stationary, pressure-supported rotation; tests how well
the scheme keeps an equilibrium with shear (viscosity + Morris-Monaghan switch
should keep the shear viscosity small). Setup as Springel (2010), sect. 8.1."""

from __future__ import annotations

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


SCENES = [Scene(name="gresho", description="Gresho-Chan vortex (rho 1, gamma 5/3), stationary",
                model=MODEL, t_end=1.0, initial=initial, default_n=32, dimension=2,
                # reconstructed viscosity (Rosswog 2020): speed L1 at n = 32, t = 1 9.27e-2
                # against 1.21e-1 without (issue 20)
                dissipation={"viscosity": {"alpha": 1.0, "beta": 2.0,
                                           "reconstruction": "limited_linear"},
                             "switch": {"kind": "morris_monaghan", "alpha_min": 0.05,
                                        "alpha_max": 1.0}},
                exact=exact, plot=plot, particles="particles per side (n^2 in all)",
                min_particles=8)]
