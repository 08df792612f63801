"""Exact Riemann solver for the 1D Euler equations of an ideal gas.

Follows Toro, *Riemann Solvers and Numerical Methods for Fluid Dynamics*
(3rd ed., 2009), ch. 4: the star pressure is the root of the pressure function
f(p) = f_L(p) + f_R(p) + (u_R - u_L) (eqs. 4.5-4.7), found by Newton iteration
from the adaptive PVRS / two-rarefaction / two-shock guess (sect. 4.3.2) and
safeguarded by bisection, so it also converges for pressure ratios of 1e5 and
more. Vacuum initial states and vacuum generation are handled as in sect. 4.6.
The solution is sampled on the similarity variable S = (x - x0)/t (sect. 4.5).
"""

import math

import numpy as np

__all__ = ["solve", "star_state"]


def _check(gamma, left, right):
    """Validate input; why: a negative rho or p makes c imaginary and the
    solver would silently return NaNs far from the cause."""
    if not (math.isfinite(gamma) and gamma > 1.0):
        raise ValueError(f"gamma must be a finite number > 1, got {gamma!r}")
    states = []
    for name, w in (("left", left), ("right", right)):
        rho, u, p = (float(v) for v in w)
        if not all(math.isfinite(v) for v in (rho, u, p)):
            raise ValueError(f"{name} state {w!r} is not finite")
        if rho < 0.0 or p < 0.0:
            raise ValueError(f"non-physical {name} state {w!r}: density and pressure must be >= 0")
        if rho == 0.0 and p != 0.0:
            raise ValueError(f"{name} state {w!r}: a vacuum (rho = 0) must have p = 0")
        c = math.sqrt(gamma * p / rho) if rho > 0.0 else 0.0
        states.append((rho, u, p, c))
    return states


def _fk(p, rho, pk, ck, g):
    """Toro eqs. 4.6/4.7: velocity jump across a shock (p > pk) or rarefaction,
    and its derivative (eq. 4.37)."""
    if p > pk:
        a = 2.0 / ((g + 1.0) * rho)
        b = (g - 1.0) / (g + 1.0) * pk
        q = math.sqrt(a / (p + b))
        return (p - pk) * q, q * (1.0 - 0.5 * (p - pk) / (b + p))
    r = p / pk
    z = (g - 1.0) / (2.0 * g)
    return 2.0 * ck / (g - 1.0) * (r**z - 1.0), r ** (-(g + 1.0) / (2.0 * g)) / (rho * ck)


def _guess(L, R, g):
    """Adaptive initial guess, Toro sect. 9.5.1 / 4.3.2 (Q_user = 2)."""
    (rl, ul, pl, cl), (rr, ur, pr, cr) = L, R
    ppv = max(0.0, 0.5 * (pl + pr) + 0.125 * (ul - ur) * (rl + rr) * (cl + cr))
    pmin, pmax = min(pl, pr), max(pl, pr)
    if pmin > 0.0 and pmax / pmin <= 2.0 and pmin <= ppv <= pmax:
        return ppv
    if pmin > 0.0 and ppv < pmin:  # two-rarefaction (exact if both waves are fans)
        z = (g - 1.0) / (2.0 * g)
        num = cl + cr - 0.5 * (g - 1.0) * (ur - ul)
        return (num / (cl / pl**z + cr / pr**z)) ** (1.0 / z)
    p0 = max(ppv, 1e-6 * pmax, 1e-300)  # two-shock
    gl = math.sqrt(2.0 / ((g + 1.0) * rl) / (p0 + (g - 1.0) / (g + 1.0) * pl))
    gr = math.sqrt(2.0 / ((g + 1.0) * rr) / (p0 + (g - 1.0) / (g + 1.0) * pr))
    return max((gl * pl + gr * pr - (ur - ul)) / (gl + gr), 1e-6 * pmax)


def _vacuum(L, R, g):
    """True if the waves leave a vacuum: a vacuum side, or the pressure
    positivity condition (Toro eq. 4.40) fails."""
    (rl, ul, _, cl), (rr, ur, _, cr) = L, R
    return rl == 0.0 or rr == 0.0 or 2.0 * (cl + cr) / (g - 1.0) <= ur - ul


def _newton(L, R, g, tol=1e-14, maxiter=200):
    (rl, ul, pl, cl), (rr, ur, pr, cr) = L, R
    du = ur - ul

    def f(p):
        fl, dl = _fk(p, rl, pl, cl, g)
        fr, dr = _fk(p, rr, pr, cr, g)
        return fl + fr + du, dl + dr, fl, fr

    lo, hi = 0.0, max(pl, pr, 1e-300)  # f is increasing; f(0+) < 0 when no vacuum
    while f(hi)[0] < 0.0:
        lo, hi = hi, 4.0 * hi
    p = min(max(_guess(L, R, g), lo), hi)
    if not p > 0.0:
        p = 0.5 * (lo + hi)
    for _ in range(maxiter):
        val, dval, fl, fr = f(p)
        if val == 0.0:
            break
        if val < 0.0:
            lo = p
        else:
            hi = p
        pn = p - val / dval
        if not lo < pn < hi:  # Newton left the bracket: bisect (geometrically if wide)
            pn = math.sqrt(lo * hi) if lo > 0.0 and hi > 100.0 * lo else 0.5 * (lo + hi)
        if abs(pn - p) <= tol * 0.5 * (pn + p):
            p = pn
            break
        p = pn
    else:
        raise RuntimeError("exact Riemann solver: Newton iteration did not converge")
    _, _, fl, fr = f(p)
    return p, 0.5 * (ul + ur) + 0.5 * (fr - fl)


def star_state(left, right, gamma):
    """Star-region pressure and velocity (p*, u*), Toro sect. 4.3.

    Returns (0.0, nan) when a vacuum separates the waves, since p* = 0 and the
    contact velocity is then undefined."""
    L, R = _check(gamma, left, right)
    if _vacuum(L, R, gamma):
        return 0.0, math.nan
    return _newton(L, R, gamma)


def wave_speeds(left, right, gamma):
    """(slowest, fastest) signal speed of the solution: the left and right shocks'
    speeds or rarefaction heads' (Toro eqs. 4.52, 4.55, 4.59, 4.62); outside
    x0 + t [slowest, fastest] the initial states are undisturbed."""
    L, R = _check(gamma, left, right)
    if _vacuum(L, R, gamma):
        return (L[1] - L[3] if L[0] > 0 else R[1] - 2 * R[3] / (gamma - 1),
                R[1] + R[3] if R[0] > 0 else L[1] + 2 * L[3] / (gamma - 1))
    ps, _ = _newton(L, R, gamma)
    gm = (gamma - 1.0) / (gamma + 1.0)
    out = []
    for (rho, u, p, c), sign in ((L, -1.0), (R, 1.0)):
        if ps > p:  # a shock, at the mass flux's speed
            out.append(u + sign * math.sqrt((ps + gm * p) * (gamma + 1.0) * rho / 2.0) / rho)
        else:  # a rarefaction: its head moves at the sound speed into the gas
            out.append(u + sign * c)
    return out[0], out[1]


def _fan(S, W, g, sign):
    """State inside a rarefaction fan, Toro eqs. 4.56 (sign=+1: left) and 4.63."""
    rho, u, p, c = W
    base = 2.0 / (g + 1.0) + sign * (g - 1.0) / ((g + 1.0) * c) * (u - S)
    base = np.maximum(base, 0.0)
    return (rho * base ** (2.0 / (g - 1.0)),
            2.0 / (g + 1.0) * (sign * c + 0.5 * (g - 1.0) * u + S),
            p * base ** (2.0 * g / (g - 1.0)))


def _side(S, W, ps, us, g, sign):
    """Sample one side (sign=+1: left, -1: right; S mirrored) of a non-vacuum
    solution; returns arrays (rho, u, p) for every S."""
    rho, u, p, c = W
    out = [np.full_like(S, rho), np.full_like(S, u), np.full_like(S, p)]
    gm = (g - 1.0) / (g + 1.0)
    if ps > p:  # shock: speed from the mass flux Q_K (Toro eqs. 4.52, 4.59)
        q = math.sqrt((ps + gm * p) * (g + 1.0) * rho / 2.0)
        speed = u - sign * q / rho
        rs = rho * (ps + gm * p) / (gm * ps + p)
        star = sign * (S - speed) >= 0.0
    else:  # rarefaction
        cs = c * (ps / p) ** ((g - 1.0) / (2.0 * g))
        rs = rho * (ps / p) ** (1.0 / g)
        head, tail = u - sign * c, us - sign * cs
        star = sign * (S - tail) >= 0.0
        fan = (sign * (S - head) > 0.0) & ~star
        for o, v in zip(out, _fan(S[fan], W, g, sign)):
            o[fan] = v
    out[0][star], out[1][star], out[2][star] = rs, us, ps
    return out


def _sample_vacuum(S, L, R, g):
    """Vacuum side(s) or generated vacuum, Toro sect. 4.6."""
    rho, u, p = np.zeros_like(S), np.zeros_like(S), np.zeros_like(S)
    for W, sign in ((L, 1.0), (R, -1.0)):
        if W[0] == 0.0:
            continue
        r0, u0, p0, c0 = W
        head, tail = u0 - sign * c0, u0 + sign * 2.0 * c0 / (g - 1.0)
        undisturbed = sign * (head - S) >= 0.0
        fan = ~undisturbed & (sign * (tail - S) > 0.0)
        rho[undisturbed], u[undisturbed], p[undisturbed] = r0, u0, p0
        rho[fan], u[fan], p[fan] = _fan(S[fan], W, g, sign)
        # u in the vacuum itself stays 0 (undefined there)
    return rho, u, p


def solve(left, right, gamma, x, t, x0=0.0):
    """Exact solution of the Riemann problem with discontinuity at x0, sampled
    at positions x (array) and time t >= 0.

    left, right: (rho, u, p). Returns dict of arrays rho, u, p and specific
    internal energy e = p / ((gamma - 1) rho) (0 in vacuum)."""
    L, R = _check(gamma, left, right)
    x = np.asarray(x, dtype=float)
    if not (t >= 0.0):
        raise ValueError(f"time must be >= 0, got {t!r}")
    if t == 0.0:
        isl = x < x0
        rho, u, p = (np.where(isl, a, b) for a, b in zip(L[:3], R[:3]))
    else:
        S = np.atleast_1d((x - x0) / t).ravel()
        if _vacuum(L, R, gamma):
            rho, u, p = _sample_vacuum(S, L, R, gamma)
        else:
            ps, us = _newton(L, R, gamma)
            isl = S <= us
            sl, sr = _side(S, L, ps, us, gamma, 1.0), _side(S, R, ps, us, gamma, -1.0)
            rho, u, p = (np.where(isl, a, b) for a, b in zip(sl, sr))
        rho, u, p = (np.reshape(a, x.shape) for a in (rho, u, p))
    with np.errstate(divide="ignore", invalid="ignore"):
        e = np.where(rho > 0.0, p / ((gamma - 1.0) * rho), 0.0)
    return {"rho": rho, "u": u, "p": p, "e": e}
