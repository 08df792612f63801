"""Sod (1978) shock tube: shock, contact and rarefaction with viscosity and
conductivity, against the exact Riemann solution.

Periodic box [-1, 1) with a mirrored second interface at +-1, rather than open
ends with buffer particles: the periodic box needs no boundary treatment at
all, and up to t = 0.2 the waves of the second interface stay outside
|x| < 0.6 (rarefaction head from -1 reaches -0.76, shock from +1 reaches
0.65), so the measured window |x| <= 0.4 sees only the first problem.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from lagrange2c.front.builder import SpecBuilder
from lagrange2c.simulate.exact import riemann
from lagrange2c.simulate.scenes import _util as U
from lagrange2c.simulate.scenes.base import Scene

GAMMA = 1.4
LEFT, RIGHT = (1.0, 0.0, 1.0), (0.125, 0.0, 0.1)  # (rho, v, P)
WINDOW = 0.4
# The scheme (issue 20): Wendland C4 with eta 1.1 (~4.4 neighbours, against ~7.2 of the
# quintic with eta 1.2, whose smoothing cost most of the error), the Morris & Monaghan
# switch (alpha 0.1 away from shocks) and the viscosity on velocities reconstructed to
# the pair midpoint (Rosswog 2020). n = 400: L1 rho/v/P 2.65e-3/3.91e-3/2.40e-3 against
# sod_classic's 4.83e-3/1.09e-2/5.05e-3 (benchmarks/results/sod_accuracy.md).
# (kernel, eta, dissipation) of "sod" and of "sod_classic", the scheme before issue 20
SCHEME = ("wendland_c4", 1.1, {"viscosity": {"alpha": 1.0, "beta": 2.0,
                                             "reconstruction": "limited_linear"},
                               "conductivity": {"alpha": 1.0},
                               "switch": {"kind": "morris_monaghan", "alpha_min": 0.1}})
CLASSIC = ("quintic_spline", 1.2, {"viscosity": {"alpha": 1.0, "beta": 2.0},
                                   "conductivity": {"alpha": 1.0}})


def _model(kernel, eta):
    return SpecBuilder("sod", 1, "rho*v2/2 - rho*u", {"u": "A*rho**(gamma - 1)/(gamma - 1)"},
                       {"gamma": GAMMA}, kernel, smoothing="adaptive", eta=eta, fields=["A"],
                       box=([-1.0], [2.0], True))


MODEL = _model(*SCHEME[:2])


def initial(n, kernel=SCHEME[0], eta=SCHEME[1]):
    """n = particles in [-0.5, 0) (dense side); equal masses, spacing ratio 8.
    n is rounded up to a multiple of 4 so both sides fill the box exactly."""
    n = 4 * max(1, -(-n // 4))
    dx_l = 0.5 / n
    x = np.concatenate([-1.0 + (np.arange(2 * n) + 0.5) * dx_l,
                        (np.arange(n // 4) + 0.5) * 8 * dx_l])[:, None]
    dense = x[:, 0] < 0
    rho = np.where(dense, LEFT[0], RIGHT[0])
    p = np.where(dense, LEFT[2], RIGHT[2])
    m, h = U.mass_and_h(np.full(len(x), LEFT[0]), dx_l, 1, kernel, eta=eta)
    h = np.where(dense, h, 8 * h)
    return U.state(x, np.zeros_like(x), m, h, A=p / rho**GAMMA)


def initial_classic(n):
    return initial(n, *CLASSIC[:2])


def intended(n):
    x = initial(n)["x"][:, 0]
    return {"rho": np.where(x < 0, LEFT[0], RIGHT[0]), "pressure": np.where(x < 0, LEFT[2], RIGHT[2])}


def solution(x, t):
    """Exact solution of the whole periodic problem: the two Riemann problems do
    not interact before t ~ 0.3, so each half is its own one."""
    x = np.asarray(x, dtype=float)
    if t <= 0:
        d = x < 0
        return {k: np.where(d, a, b) for k, a, b in zip(("rho", "u", "p"), LEFT, RIGHT)}
    inner = riemann.solve(LEFT, RIGHT, GAMMA, x, t, x0=0.0)
    outer = riemann.solve(RIGHT, LEFT, GAMMA, np.where(x < 0, x + 2.0, x), t, x0=1.0)
    mid = np.abs(x) <= 0.5
    return {k: np.where(mid, inner[k], outer[k]) for k in ("rho", "u", "p")}


def exact(snap):
    s = solution(np.asarray(snap["x"])[:, 0], float(snap["t"]))
    return {"rho": s["rho"], "vx": s["u"], "pressure": s["p"]}


def diagnostics(snaps):
    """L1 errors at the last snapshot restricted to |x| <= 0.4."""
    snap = snaps[-1]
    x = np.asarray(snap["x"])[:, 0]
    w = np.abs(x) <= WINDOW
    e = exact(snap)
    got = {"rho": snap["rho"], "vx": np.asarray(snap["v"])[:, 0], "pressure": snap["pressure"]}
    return {f"{k}_l1_window": float(np.mean(np.abs(got[k][w] - e[k][w]))) for k in got}


def plot(snap, path, valid=True):
    U.plot_1d("sod", snap, path, exact(snap) if valid else None)


def exact_until():
    """The last time the two Riemann problems' waves stay apart: each fan must stay in
    its half of the box (|x| <= 0.5 around 0, the rest around +-1); 0.285 for Sod."""
    slowest, fastest = riemann.wave_speeds(LEFT, RIGHT, GAMMA)
    return 0.5 / max(-slowest, fastest)


_SOD = Scene(name="sod", description="Sod shock tube, gamma 1.4, periodic [-1, 1) with "
             "a mirrored interface; errors in |x| <= 0.4", model=MODEL, t_end=0.2,
             initial=initial, default_n=400, dimension=1, dissipation=SCHEME[2],
             exact=exact, plot=plot, diagnostics=diagnostics,
             particles="particles in [-0.5, 0) on the dense side, rounded up to a multiple "
                       "of 4 (2.25 n in all)", min_particles=9,
             exact_until=exact_until(), reference_in_diagnostics=True,
             exact_until_why="the waves of the interfaces at x = 0 and x = +-1 meet at "
                             "|x| = 0.5")
SCENES = [_SOD, replace(_SOD, name="sod_classic", model=_model(*CLASSIC[:2]), dissipation=CLASSIC[2],
                        initial=initial_classic, min_particles=13,
                        description="Sod with the scheme before issue 20: quintic, eta 1.2, "
                                    "constant alpha 1")]
