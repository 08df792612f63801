"""Linear sound waves in 1D/2D/3D periodic boxes: dispersion and damping of the
conservative scheme (no dissipation), against linear acoustics."""

from __future__ import annotations

import math

import numpy as np

from lagrange2c.front.builder import SpecBuilder
from lagrange2c.simulate.exact import sound_wave as sw
from lagrange2c.simulate.scenes import _util as U
from lagrange2c.simulate.scenes.base import Scene

GAMMA = U.GAMMA_53
RHO0, P0 = 1.0, 1.0 / GAMMA  # P = rho^gamma / gamma: c_s = 1 at rho0 = 1
AMPLITUDE, WAVELENGTH = 1e-4, 1.0
KERNEL = {1: "cubic_spline", 2: "wendland_c4", 3: "wendland_c4"}
# 1D: the M4 cubic with h = dx is the cardinal cubic B-spline of the lattice, an exact
# partition of unity (so is the M6 quintic at h = dx); at h = 1.2 dx the lattice-sum
# error sets a floor (~1e-2 relative phase error per period) that no resolution removes.
# With fixed h the error of this scene at t = 1 is mostly the density sum's error at
# t = 0 (smoothing by the kernel and its lattice sums, a function of h/dx that does not
# fall with n) plus the phase error of the sound speed's lattice sums: among the
# kernels and h/dx measured (docs/report, "before issue 20" rows) the cubic at h = dx
# has the lowest in 1D (3-4x below the quintic at h = dx, n = 32-128).  In 2D it was
# 0.6-0.8x of Wendland C4 at h = 1.3 dx at n = 12-48, but the square lattice is unstable
# with it: a 1e-13 nudge of x grows e^8 per unit time at n = 24 (e^4.75 with Wendland C4)
# and the rate grows with n, so at n = 96 the cubic's wave is destroyed within its one
# period (vx L1 1.2e-3, ten times the amplitude) while Wendland C4's is not (1.2e-6).
# Wendland C4 at more neighbours (h = 1.8-2 dx) converges further but is worse below n ~ 40.
H_OVER_DX = {1: 1.0, 2: 1.3, 3: 1.3}
DEFAULT_N = {1: 128, 2: 32, 3: 16}


def model(d):
    return SpecBuilder(
        f"sound_wave_{d}d", d, "rho*v2/2 - rho*u",
        {"u": "K*rho**(gamma - 1)/(gamma - 1)"}, {"K": 1.0 / GAMMA, "gamma": GAMMA},
        KERNEL[d], smoothing="fixed", box=([0.0] * d, [1.0] * d, True))


def initial(n, d):
    """Lattice n^d displaced by the eigenmode xi = A cos(k x0)/k along x, so
    rho = rho0 (1 - dxi/dx0) = rho0 (1 + A sin(k x0)) to first order."""
    dx = 1.0 / n
    x0 = U.grid([n] * d, [0.0] * d, [1.0] * d)
    k = 2 * math.pi / WAVELENGTH
    x = x0.copy()
    x[:, 0] = np.mod(x0[:, 0] + AMPLITUDE * np.cos(k * x0[:, 0]) / k, 1.0)
    m, h = U.mass_and_h(np.full(len(x), RHO0), dx, d, KERNEL[d], q=H_OVER_DX[d])
    v = np.zeros_like(x)
    v[:, 0] = sw.solution(x[:, 0], 0.0, RHO0, P0, GAMMA, AMPLITUDE, WAVELENGTH)["v"]
    return U.state(x, v, m, h)


def exact(snap):
    s = sw.solution(np.asarray(snap["x"])[:, 0], float(snap["t"]), RHO0, P0, GAMMA,
                    AMPLITUDE, WAVELENGTH)
    return {"rho": s["rho"], "vx": s["v"], "pressure": s["p"]}


def plot(snap, path, d, valid=True):
    name = f"sound_wave_{d}d"
    e = exact(snap) if valid else None
    if d == 1:
        return U.plot_1d(name, snap, path, e)
    # many particles share each x: plot the perturbation vs x like 1D
    U.plot_1d(name, snap, path, e, keys=("rho", "vx"))


# the least n whose kernel (2 h for the cubic at h = dx in 1D, 2.6 dx for Wendland C4
# at h = 1.3 dx in 2D and 3D) fits twice in the periodic box of side 1
MIN_PARTICLES = {1: 4, 2: 6, 3: 6}


def make(d):
    return Scene(
        name=f"sound_wave_{d}d",
        description=f"{d}D linear sound wave (A = 1e-4, lambda = 1, c_s = 1), one period",
        model=model(d), t_end=1.0, initial=lambda n: initial(n, d),
        default_n=DEFAULT_N[d], dimension=d, dissipation={}, exact=exact,
        plot=lambda snap, path, valid=True: plot(snap, path, d, valid),
        particles="particles in the box" if d == 1 else f"particles per side (n^{d} in all)",
        min_particles=MIN_PARTICLES[d])


SCENES = [make(1), make(2), make(3)]
