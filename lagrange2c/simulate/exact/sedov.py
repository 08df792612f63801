"""Sedov-Taylor point-explosion similarity solution (uniform ambient density,
zero ambient pressure, ideal gas) in planar (d=1), cylindrical (d=2) and
spherical (d=3) geometry.

With R(t) = xi0 (E t^2 / rho0)^(1/(d+2)), lambda = r/R, alpha = 2/(d+2) and
the ansatz u = R' lambda V, rho = rho0 G, p = rho0 R'^2 P, the Euler equations
have two algebraic first integrals (Sedov 1959, ch. IV sect. 11; Landau &
Lifshitz, Fluid Mechanics, sect. 106):

* energy (no energy flux through lambda = const):
  P = G lambda^2 q(V),  q = (g-1) V^2 (1-V) / (2 (g V - 1));
* adiabatic: d ln(P/G^g) / d ln(lambda) = d / (V - 1).

The momentum equation then gives d ln(lambda)/dV as a function of V alone, so
the profile is a *quadrature* from the strong-shock state (lambda = 1,
V = 2/(g+1), G = (g+1)/(g-1)) to the centre (V -> 1/g), the same structure
as the closed form of Kamm & Timmes (2007, LA-UR-07-2849). Shooting the full
ODE system inward instead is unstable near r = 0 (a u ~ r^-(d-1) mode grows).
We integrate in w = ln(g V - 1), where the integrand tends to the constant
K = (g-1)/(2(g-1)+d) (so lambda ~ e^(K w)), with composite Simpson in numpy.
Energy conservation E = sigma_d rho0 R'^2 R^d I, I = int (G U^2/2 + P/(g-1))
lambda^(d-1) dlambda, fixes xi0 = (alpha^2 sigma_d I)^(-1/(d+2)), with
sigma = 2, 2 pi, 4 pi (planar: E per unit area, summed over both sides).
"""

import functools
import math

import numpy as np

__all__ = ["xi0", "shock_radius", "profile"]

_SIGMA = {1: 2.0, 2: 2.0 * math.pi, 3: 4.0 * math.pi}


def _check(gamma, d):
    if d not in _SIGMA:
        raise ValueError(f"d must be 1, 2 or 3, got {d!r}")
    # gamma < 7: the standard branch (no central vacuum) for uniform rho0
    if not 1.0 < gamma < 7.0:
        raise ValueError(f"gamma must lie in (1, 7), got {gamma!r}")


def _rates(w, g, d):
    """d ln(lambda)/dw and dH/dw, H = ln(P/G^g); scaled by e = gV-1 so no
    overflow as e -> 0 at the centre."""
    e = np.exp(w)
    V = (1.0 + e) / g
    qt = 0.5 * (g - 1.0) * V * V * (1.0 - V)            # q = qt / e
    qt_v = 0.5 * (g - 1.0) * (2.0 * V - 3.0 * V * V)
    num = (V - 1.0) * e * e + qt_v * e - g * qt - qt * e / (V - 1.0)   # e^2 * N
    den = (0.5 * d * V - V * (V - 1.0)) * e - 2.0 * qt + d * qt * V / (V - 1.0)  # e * D
    dl = num / (den * g)
    return dl, d / (V - 1.0) * dl


def _cumsimpson(w, f):
    """Cumulative Simpson integral of callable f over the nodes w (from w[0])."""
    fn, fm = f(w), f(0.5 * (w[1:] + w[:-1]))
    inc = (w[1:] - w[:-1])[:, None] / 6.0 * (fn[:-1] + 4.0 * fm + fn[1:])
    return np.vstack([np.zeros((1, inc.shape[1])), np.cumsum(inc, axis=0)])


@functools.lru_cache(maxsize=32)
def _table(gamma, d, ln_lam_min=-40.0):
    """Nodes (ln lambda, w, H) ascending in lambda, and xi0."""
    _check(gamma, d)
    g = gamma
    K = (g - 1.0) / (2.0 * (g - 1.0) + d)
    ws = math.log((g - 1.0) / (g + 1.0))
    # geometric steps at the shock (the integrand steepens there as gamma -> 7),
    # uniform ones where it tends to its constant limit K; all segment lengths
    # even, for the Richardson-Simpson energy sum below
    w = ws - np.concatenate([[0.0], np.geomspace(1e-9, 1.0, 2000),
                             np.linspace(1.0, 20.0, 3801)[1:],
                             np.linspace(20.0, 20.0 - ln_lam_min / K, 2001)[1:]])

    def f(w):
        dl, dh = _rates(w, g, d)
        return np.stack([dl, dh], axis=1)

    ln_lam, H = _cumsimpson(w, f).T
    H += math.log(2.0 / (g + 1.0)) + g * math.log((g - 1.0) / (g + 1.0))
    if not (np.all(np.isfinite(ln_lam)) and np.all(np.diff(ln_lam) < 0)):
        raise RuntimeError(f"Sedov quadrature failed for gamma={gamma}, d={d}")
    G, V, P = _state(ln_lam, w, H, g)
    lam = np.exp(ln_lam)
    # energy integral in w: (G U^2/2 + P/(g-1)) lambda^d dln(lambda)/dw
    fe = (0.5 * G * (lam * V) ** 2 + P / (g - 1.0)) * lam**d * _rates(w, g, d)[0]
    trap = lambda y, x: -np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(x))  # noqa: E731
    energy = (4.0 * trap(fe, w) - trap(fe[::2], w[::2])) / 3.0  # Simpson (Richardson)
    alpha = 2.0 / (d + 2.0)
    x0 = (alpha**2 * _SIGMA[d] * energy) ** (-1.0 / (d + 2.0))
    return ln_lam[::-1].copy(), w[::-1].copy(), H[::-1].copy(), x0


def _state(ln_lam, w, H, g):
    """(G, V, P) from the two first integrals, in logs to survive r -> 0."""
    V = (1.0 + np.exp(w)) / g
    ln_q = np.log(0.5 * (g - 1.0) * V * V * (1.0 - V)) - w
    ln_g = (H - 2.0 * ln_lam - ln_q) / (1.0 - g)
    return np.exp(ln_g), V, np.exp(ln_g + 2.0 * ln_lam + ln_q)


def _lookup(ln_lam, tab, g, d):
    """Cubic Hermite interpolation of w and H in ln(lambda), using the exact
    slopes 1/(dln(lambda)/dw) and d/(V-1); linear (power-law) extrapolation
    towards the centre."""
    x, w, H = tab[:3]
    ln_lam = np.maximum(ln_lam, -700.0)  # r = 0: evaluate at lambda ~ 1e-304
    i = np.clip(np.searchsorted(x, ln_lam) - 1, 0, len(x) - 2)
    h = x[i + 1] - x[i]
    t = (ln_lam - x[i]) / h
    dl, dh = _rates(w, g, d)
    out = []
    for y, dy in ((w, 1.0 / dl), (H, dh / dl)):
        lo = ln_lam < x[0]
        herm = ((1 + 2 * t) * (1 - t) ** 2 * y[i] + t * (1 - t) ** 2 * h * dy[i]
                + t * t * (3 - 2 * t) * y[i + 1] + t * t * (t - 1) * h * dy[i + 1])
        out.append(np.where(lo, y[0] + dy[0] * (ln_lam - x[0]), herm))
    return _state(ln_lam, out[0], out[1], g)


def xi0(gamma, d):
    """Dimensionless shock-radius coefficient from the energy integral."""
    return _table(float(gamma), int(d))[3]


def shock_radius(E, rho0, t, gamma, d):
    """Shock radius R = xi0 (E t^2 / rho0)^(1/(d+2))."""
    return xi0(gamma, d) * (E * t * t / rho0) ** (1.0 / (d + 2.0))


def time_at_radius(R, E, rho0, gamma, d):
    """The time the shock reaches radius R (the inverse of :func:`shock_radius`)."""
    return math.sqrt(rho0 / E * (R / xi0(gamma, d)) ** (d + 2.0))


def profile(r, t, E, rho0, gamma, d):
    """rho, radial velocity v and p at radii r and time t > 0; ambient
    (rho0, 0, 0) outside the shock radius."""
    if not (t > 0 and E > 0 and rho0 > 0):
        raise ValueError("t, E and rho0 must be positive")
    g, d = float(gamma), int(d)
    tab = _table(g, d)
    R = shock_radius(E, rho0, t, g, d)
    Rdot = 2.0 / (d + 2.0) * R / t
    r = np.asarray(r, dtype=float)
    lam = np.abs(r) / R
    inside = lam <= 1.0
    with np.errstate(divide="ignore"):
        ln_lam = np.log(np.minimum(lam, 1.0))
    G, V, P = _lookup(ln_lam, tab, g, d)
    return {"rho": np.where(inside, rho0 * G, rho0),
            "v": np.where(inside, Rdot * lam * V, 0.0),
            "p": np.where(inside, rho0 * Rdot**2 * P, 0.0)}
