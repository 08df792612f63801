"""Kelvin-Helmholtz instability, McNally, Lyra & Passy (2012, ApJS 201, 18):
rho 1 | 2, shear +-0.5 with an exponentially smoothed interface (L = 0.025),
vy = 0.01 sin(4 pi x), P = 2.5. Tests mixing across a contact; the reference is
the linear growth of the seeded mode (diagnostics), not a field."""

from __future__ import annotations

import functools
import math

import numpy as np

from ..exact import kelvin_helmholtz as linear
from . import _util as U
from .base import Scene
from .gresho import ETA, KERNEL, MODEL  # the same 2D entropy-gas model

GAMMA = U.GAMMA_53
RHO1, RHO2, V1, V2, L, P, AMP = 1.0, 2.0, 0.5, -0.5, 0.025, 2.5, 0.01
ALPHA_MIN, ALPHA_MAX = 0.05, 1.0


def profile(y):
    """McNally et al. eq. (1)-(4): smoothed density and vx."""
    y = np.asarray(y, dtype=float)
    rm, vm = (RHO1 - RHO2) / 2, (V1 - V2) / 2
    e1, e2 = np.exp((y - 0.25) / L), np.exp((0.25 - y) / L)
    e3, e4 = np.exp(-(0.75 - y) / L), np.exp(-(y - 0.75) / L)
    rho = np.select([y < 0.25, y < 0.5, y < 0.75], [RHO1 - rm * e1, RHO2 + rm * e2, RHO2 + rm * e3],
                    RHO1 - rm * e4)
    vx = np.select([y < 0.25, y < 0.5, y < 0.75], [V1 - vm * e1, V2 + vm * e2, V2 + vm * e3],
                   V1 - vm * e4)
    return rho, vx


def initial(n):
    """Square lattices of (nearly) equal masses: spacing 1/n outside, 1/ni with
    ni = sqrt(2) n rounded to even inside the dense band 0.25 < y < 0.75 (the
    density step is in the spacing; masses differ by the rounding, 3% at n = 32,
    so that the densities are exact); vx follows the smoothed profile, A gives
    P = 2.5 at the particle's lattice density."""
    n += n % 2
    ni = 2 * int(round(math.sqrt(2) * n / 2))
    x = np.concatenate([U.grid([n, n // 4], [0, 0], [1, 0.25]),
                        U.grid([ni, ni // 2], [0, 0.25], [1, 0.75]),
                        U.grid([n, n // 4], [0, 0.75], [1, 1])])
    band = (x[:, 1] > 0.25) & (x[:, 1] < 0.75)
    m_o, h_o = U.mass_and_h(RHO1, 1.0 / n, 2, KERNEL, eta=ETA)
    m_i, h_i = U.mass_and_h(RHO2, 1.0 / ni, 2, KERNEL, eta=ETA)  # m_i/m_o = 2 n^2/ni^2 ~ 1
    m = np.where(band, m_i, m_o)
    h = np.where(band, h_i[()], h_o[()])
    _, vx = profile(x[:, 1])
    v = np.stack([vx, AMP * np.sin(4 * math.pi * x[:, 0])], axis=1)
    # the switch starts at alpha_min: there is no shock to catch, and starting at
    # alpha_max (the runner's default) damps the seeded mode from 0.01 to 0.0035
    # by t = 0.4 at n = 32 (0.006 from alpha_min) before it grows
    return U.state(x, v, m, h, A=P / np.where(band, RHO2, RHO1) ** GAMMA,
                   alpha=np.full(len(x), ALPHA_MIN))


def intended(n):
    x = initial(n)["x"]
    band = (x[:, 1] > 0.25) & (x[:, 1] < 0.75)
    return {"rho": np.where(band, RHO2, RHO1), "pressure": np.full(len(x), P)}


def mode_amplitude(snap):
    """McNally et al. (2012) eqs. (10)-(13), with particle areas m/rho as weights."""
    x, vy = np.asarray(snap["x"]), np.asarray(snap["v"])[:, 1]
    w = np.asarray(snap["m"]) / np.asarray(snap["rho"])
    y = x[:, 1]
    dist = np.where(y < 0.5, np.abs(y - 0.25), np.abs((1 - y) - 0.25))
    e = w * np.exp(-4 * math.pi * dist)
    s = np.sum(vy * e * np.sin(4 * math.pi * x[:, 0]))
    c = np.sum(vy * e * np.cos(4 * math.pi * x[:, 0]))
    return float(2 * math.hypot(s / e.sum(), c / e.sum()))


@functools.lru_cache(maxsize=1)
def linear_growth_rate():
    """Re s of the fastest linear mode of this profile at k = 4 pi (`exact.kelvin_helmholtz`,
    N = 128: 2.828; N = 192: 2.831); the sharp vortex sheet would give 5.92."""
    return linear.growth_rate(profile, 4 * math.pi, P, GAMMA, N=128)[0].real


def growth_rate(t, amp, window=0.3):
    """Largest least-squares slope of ln(amplitude) over runs of consecutive snapshots
    spanning at least `window` in t (the linear phase, between the seed's transient
    and saturation); NaN if the snapshots span less."""
    t, la = np.asarray(t, float), np.log(np.asarray(amp, float))
    best = float("nan")
    for i in range(len(t)):
        j = int(np.searchsorted(t, t[i] + window - 1e-9))
        if j >= len(t):
            break
        slope = float(np.polyfit(t[i:j + 1], la[i:j + 1], 1)[0])
        best = slope if not np.isfinite(best) else max(best, slope)
    return best


def diagnostics(snaps):
    t = [float(s["t"]) for s in snaps]
    amp = [mode_amplitude(s) for s in snaps]
    return {"t": t, "mode_amplitude": amp, "growth_rate": growth_rate(t, amp),
            "growth_rate_linear": linear_growth_rate(), "amplitude_max": float(max(amp))}


def plot(snap, path):
    U.plot_2d("kelvin_helmholtz", snap, path, color="rho")


SCENES = [Scene(name="kelvin_helmholtz", description="KH instability (McNally et al. 2012)",
                model_toml=MODEL, t_end=2.0, initial=initial, default_n=32, dimension=2,
                n_outputs=20,  # every 0.1, to fit the growth rate
                dissipation={"viscosity": {"alpha": 1.0, "beta": 2.0},
                             "switch": {"kind": "morris_monaghan", "alpha_min": ALPHA_MIN,
                                        "alpha_max": ALPHA_MAX},
                             "conductivity": {"alpha": 1.0}},
                plot=plot, diagnostics=diagnostics)]
