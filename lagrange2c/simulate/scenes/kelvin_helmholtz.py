"""Kelvin-Helmholtz instability, McNally, Lyra & Passy (2012, ApJS 201, 18):
rho 1 | 2 and shear +-0.5, both with exponentially smoothed interfaces (L = 0.025),
vy = 0.01 sin(4 pi x), P = 2.5. Tests mixing across a contact; the reference is
the linear growth of the seeded mode (diagnostics), not a field."""

from __future__ import annotations

import functools
import math

import numpy as np

from lagrange2c.simulate.exact import kelvin_helmholtz as linear
from lagrange2c.simulate.scenes import _util as U
from lagrange2c.simulate.scenes.base import Scene
from lagrange2c.simulate.scenes.gresho import ETA, KERNEL, MODEL  # the same 2D entropy-gas model

GAMMA = U.GAMMA_53
RHO1, RHO2, V1, V2, L, P, AMP = 1.0, 2.0, 0.5, -0.5, 0.025, 2.5, 0.01
K_MODE = 4 * math.pi
# alpha_min 0.01, not 0.05: the switch's floor is a shear viscosity that widens the
# layer (L_eff 0.025 -> 0.033 by t = 0.9 at n = 64 with 0.05) and the linear rate
# falls steeply with L (2.83 at 0.025, 2.49 at 0.03, 2.20 at 0.035)
ALPHA_MIN, ALPHA_MAX = 0.01, 1.0
# growth rates are least-squares fits of ln(amplitude) over this window, after the
# seed's transient and before saturation; the reference is the same fit of the
# linear initial-value solution (exact.kelvin_helmholtz.evolve_vy)
FIT_WINDOW = (0.6, 1.2)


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


@functools.lru_cache(maxsize=1)
def _summation():
    from lagrange2c.api import Model  # (scenes import the package lazily: no import cycle)

    return Model(MODEL.spec(source="<kelvin_helmholtz initial density>")).compiled


def initial(n):
    """One square lattice of spacing 1/n (n even) with masses following the smoothed
    density (McNally et al. eqs. 1-4, divided by the kernel's lattice sum), vx the
    smoothed shear, vy the seed; A = P/rho^gamma from the model's own summed density
    (and converged h) on this lattice, so P = 2.5 to 1e-11 at every particle at t = 0.
    Why not two lattices of equal masses with the density step in the spacing (as
    before): the step stays a step at every n (not McNally's smooth layer), and its
    pressure blip (P = 1.91-3.66 at the contact) gave |a| up to 17 / 34 at n = 32 / 64
    at t = 0 (growing with n) and a burst of vy noise 4 / 2.6 times the seed's rms."""
    n += n % 2
    x = U.grid([n, n], [0, 0], [1, 1])
    rho, vx = profile(x[:, 1])
    m, h = U.mass_and_h(rho, 1.0 / n, 2, KERNEL, eta=ETA)
    v = np.stack([vx, AMP * np.sin(K_MODE * x[:, 0])], axis=1)
    out = _summation().evaluate(x, v, m, h, {"A": np.ones(len(x))})
    # the switch starts at alpha_min: there is no shock to catch, and starting at
    # alpha_max (the runner's default) damps the seeded mode from 0.01 to 0.0035
    # by t = 0.4 at n = 32 before it grows
    return U.state(x, v, m, out["h"], A=P / out["rho"] ** GAMMA,
                   alpha=np.full(len(x), ALPHA_MIN))


def intended(n):
    """McNally's profile at the particles (the summed density is it smoothed by the
    kernel: within 2e-3 away from the layers, a few per cent in them at n = 32)."""
    x = U.grid([n + n % 2] * 2, [0, 0], [1, 1])
    return {"rho": profile(x[:, 1])[0], "pressure": np.full(len(x), P)}


def _weights(y):
    """McNally et al. eqs. (10)-(13): exp(-4 pi |distance to the nearer interface|)."""
    dist = np.where(y < 0.5, np.abs(y - 0.25), np.abs((1 - y) - 0.25))
    return np.exp(-K_MODE * dist)


def mode_amplitude(snap):
    """McNally et al. (2012) eqs. (10)-(13), with particle areas m/rho as weights."""
    x, vy = np.asarray(snap["x"]), np.asarray(snap["v"])[:, 1]
    w = np.asarray(snap["m"]) / np.asarray(snap["rho"])
    e = w * _weights(np.mod(x[:, 1], 1.0))
    s = np.sum(vy * e * np.sin(K_MODE * x[:, 0]))
    c = np.sum(vy * e * np.cos(K_MODE * x[:, 0]))
    return float(2 * math.hypot(s / e.sum(), c / e.sum()))


@functools.lru_cache(maxsize=1)
def linear_growth_rate():
    """Re s of the fastest linear mode of this profile at k = 4 pi (`exact.kelvin_helmholtz`,
    N = 128: 2.828; N = 192: 2.831); the sharp vortex sheet would give 5.92."""
    return linear.growth_rate(profile, K_MODE, P, GAMMA, N=128)[0].real


@functools.lru_cache(maxsize=8)
def _linear_amplitude(times):
    y, vy = linear.evolve_vy(profile, K_MODE, P, GAMMA, -1j * AMP, times, N=128)
    w = _weights(y)
    return np.abs(vy @ w) / w.sum()


def linear_amplitude(t):
    """The same mode amplitude of the linearised initial-value problem with the scene's
    seed (vy = 0.01 sin 4 pi x at t = 0, u = p = 0): what the simulation should follow
    while it is linear, its transient dip included (0.0082 at t = 0.2-0.4, 0.0486 at
    t = 1)."""
    return _linear_amplitude(tuple(float(x) for x in np.atleast_1d(t)))


def fitted_rate(t, amp, window=FIT_WINDOW):
    """Least-squares slope of ln(amplitude) over the snapshots with t in `window`
    (NaN with fewer than three)."""
    t, amp = np.asarray(t, float), np.asarray(amp, float)
    sel = (t >= window[0] - 1e-9) & (t <= window[1] + 1e-9)
    if sel.sum() < 3:
        return float("nan")
    return float(np.polyfit(t[sel], np.log(amp[sel]), 1)[0])


def growth_rate(t, amp, window=0.3):
    """Largest least-squares slope of ln(amplitude) over runs of consecutive snapshots
    spanning at least `window` in t; NaN if the snapshots span less. (The scene's
    former measure: on the linear solution itself it gives 3.15, not 2.83, as it
    picks the seed's transient; kept as `growth_rate_max_window`.)"""
    t, la = np.asarray(t, float), np.log(np.asarray(amp, float))
    best = float("nan")
    for i in range(len(t)):
        j = int(np.searchsorted(t, t[i] + window - 1e-9))
        if j >= len(t):
            break
        slope = float(np.polyfit(t[i:j + 1], la[i:j + 1], 1)[0])
        best = slope if not np.isfinite(best) else max(best, slope)
    return best


def amplitude_ratio(t, amp, lin, at=1.0):
    """amplitude / linear amplitude at t = `at` (ln-interpolated; NaN outside the run)."""
    t = np.asarray(t, float)
    if not t[0] <= at <= t[-1]:
        return float("nan")
    return float(np.exp(np.interp(at, t, np.log(np.asarray(amp) / np.asarray(lin)))))


def diagnostics(snaps):
    t = [float(s["t"]) for s in snaps]
    amp = [mode_amplitude(s) for s in snaps]
    lin = linear_amplitude(t)
    return {"t": t, "mode_amplitude": amp, "mode_amplitude_linear": [float(a) for a in lin],
            "growth_rate": fitted_rate(t, amp), "growth_rate_reference": fitted_rate(t, lin),
            "growth_rate_linear": linear_growth_rate(),
            "growth_rate_max_window": growth_rate(t, amp),
            "amplitude_ratio": amplitude_ratio(t, amp, lin),
            "amplitude_max": float(max(amp))}


def plot(snap, path, valid=True):
    U.plot_2d("kelvin_helmholtz", snap, path, color="rho")


SCENES = [Scene(name="kelvin_helmholtz", description="KH instability (McNally et al. 2012)",
                model=MODEL, t_end=2.0, initial=initial, default_n=32, dimension=2,
                n_outputs=40,  # every 0.05, to fit the growth rate
                dissipation={"viscosity": {"alpha": 1.0, "beta": 2.0},
                             "switch": {"kind": "morris_monaghan", "alpha_min": ALPHA_MIN,
                                        "alpha_max": ALPHA_MAX},
                             "conductivity": {"alpha": 1.0}},
                plot=plot, diagnostics=diagnostics, min_particles=7,
                particles="particles per side, rounded up to even (n^2 in all)",
                # the linear growth rate is of this profile, gamma and pressure
                reference_in_diagnostics=True)]
