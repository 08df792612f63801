"""2D dam break (Martin & Moyce 1952; Monaghan 1994 WCSPH): a water column of
width 1, height H = 2 collapses in a 4 x 3 tank. Weakly compressible Tait
liquid written as an internal energy, gravity as - rho g y, walls as four
layers of fixed particles that obey the same derived equations.

Tait EOS from the Lagrangian: P = rho^2 du/drho = B((rho/rho0)^gam - 1) for
    u = B ((rho/rho0)^gam/(gam - 1) + 1)/rho - B gam/((gam - 1) rho0)
(the constant makes u(rho0) = 0 and does not change the motion).  By default
u = 0 below rho0 (P clamped at 0, still C1): summation density drops to ~0.5
rho0 at the free surface and in wall particles without fluid on top, where the
unclamped Tait law gives P ~ -B ~ -57 against rho g H = 2 (tension that glues
the surface and the walls).
"""

from __future__ import annotations

import math

import numpy as np

from lagrange2c.front.builder import SpecBuilder
from lagrange2c.simulate.scenes import _util as U
from lagrange2c.simulate.scenes.base import Scene

G, H, WIDTH, TANK_W, TANK_H, RHO0, GAM = 1.0, 2.0, 1.0, 4.0, 3.0, 1.0, 7.0
# the fluid sees 2 wall rows (support 3 dx); 4 give those a full kernel of
# neighbours (with 3, the low pressure of the second row pulls the first fluid
# column onto the side wall at 0.9 g)
LAYERS = 4
C0 = 10 * math.sqrt(2 * G * H)  # >= 10 v_max (v_max ~ sqrt(2 g H))
B = RHO0 * C0**2 / GAM
KERNEL, H_OVER_DX = "quintic_spline", 1.0  # lattice gradient error 7e-4
T_UNIT = math.sqrt(H / G)

U_TAIT = "B*((rho/rho0)**gam/(gam - 1) + 1)/rho - B*gam/((gam - 1)*rho0)"


def model(clamp=True):
    u = f"Piecewise(({U_TAIT}, rho > rho0), (0, True))" if clamp else U_TAIT
    return SpecBuilder("dam_break_2d", 2, "rho*v2/2 - rho*u - rho*g*y", {"u": u},
                       {"B": B, "rho0": RHO0, "gam": GAM, "g": G}, KERNEL, smoothing="fixed")


def density(y):
    """Hydrostatic Tait column: dP/dy = -rho g, rho = rho0 (1 + P/B)^(1/gam), so
    (1 + P/B)^((gam-1)/gam) = 1 + (gam-1)/gam rho0 g (H - y)/B; continued below 0."""
    s = 1 + (GAM - 1) / GAM * RHO0 * G * (H - np.asarray(y, dtype=float)) / B
    return RHO0 * np.maximum(s, 1.0) ** (1 / (GAM - 1))


def pressure(rho):
    return B * ((np.asarray(rho) / RHO0) ** GAM - 1)


def initial(n):
    """n = particles across the column; dx = 1/n; walls: LAYERS rows below
    x in [-L, 4 + L] and LAYERS columns each side up to y = 3. Masses carry
    the hydrostatic density (walls below/beside the column too, rho0 elsewhere)."""
    dx = 1.0 / n
    L = LAYERS * dx
    fluid = U.grid([n, int(round(H * n))], [0, 0], [WIDTH, H])
    nt = int(round(TANK_W * n))
    bottom = U.grid([nt + 2 * LAYERS, LAYERS], [-L, -L], [TANK_W + L, 0])
    sides = [U.grid([LAYERS, int(round(TANK_H * n))], [x0, 0], [x0 + L, TANK_H])
             for x0 in (-L, TANK_W)]
    walls = np.concatenate([bottom] + sides)
    x = np.concatenate([fluid, walls])
    fixed = np.arange(len(x)) >= len(fluid)
    wet = (x[:, 0] < WIDTH) & (x[:, 1] < H)
    rho = np.where(wet, density(x[:, 1]), RHO0)
    m, h = U.mass_and_h(rho, dx, 2, KERNEL, q=H_OVER_DX)
    return U.state(x, np.zeros_like(x), m, h, fixed=fixed)


def intended(n):
    s = initial(n)
    x = s["x"]
    rho = np.where((x[:, 0] < WIDTH) & (x[:, 1] < H), density(x[:, 1]), RHO0)
    return {"rho": rho, "pressure": pressure(rho)}


def front(snap):
    """Largest x of the fluid (non-fixed) particles."""
    x = np.asarray(snap["x"])
    fixed = np.asarray(snap.get("fixed", np.zeros(len(x), bool)), dtype=bool)
    return float(x[~fixed, 0].max())


def diagnostics(snaps):
    """Front x(t) against Ritter's dry-bed shallow-water front x0 + 2 sqrt(g H) t
    (an upper bound: Martin & Moyce's measured fronts are slower)."""
    t = [float(s["t"]) for s in snaps]
    return {"t": t, "t_star": [ti / T_UNIT for ti in t], "front": [front(s) for s in snaps],
            "front_ritter": [min(WIDTH + 2 * math.sqrt(G * H) * ti, TANK_W) for ti in t]}


def plot(snap, path, valid=True):
    U.plot_2d("dam_break", snap, path, color="speed",
              lims=((-0.2, TANK_W + 0.2), (-0.2, TANK_H + 0.2)))


SCENES = [Scene(name="dam_break", description="2D dam break, Tait liquid (gam 7, c0 = 20), "
                "column 1 x 2 in a 4 x 3 tank, fixed wall particles",
                model=model(), t_end=2.0 * T_UNIT, initial=initial, default_n=20,
                dimension=2, dissipation={"viscosity": {"alpha": 0.1, "beta": 0.0}},
                plot=plot, diagnostics=diagnostics, reference_in_diagnostics=True,
                particles="particles across the water column (1 wide, 2 tall: 2 n^2 fluid "
                          "particles, and the tank's walls)")]
