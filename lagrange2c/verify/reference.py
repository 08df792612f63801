"""An independent reference: the N-particle Lagrangian written out in full.

For a handful of particles, every rho_i is an explicit sum of kernel terms with
the concrete (piecewise) kernel; with adaptive smoothing each h_i is re-solved
from h_i = eta (m_i/rho_i)^(1/d) at every configuration (30-digit root finding).
L(r, v) = sum_i m_i/rho_i Lagr(rho_i, v_i, r_i) - sum_{i<j} V(r_ij) is then one
numeric function, and the Euler-Lagrange equations

    M_k a_k = dL/dr_k - d/dt(dL/dv_k)|_(a=0),   M_k = d2L/dv_k^2

are formed from it: momenta and mass matrix symbolically in v, position and
time derivatives numerically at 30 digits (mpmath.diff), the time derivative
along the flow r + eps v.  No pair structure, no chain rule through rho, no
Omega: nothing shared with lagrange2c.derive.variation.
"""

from __future__ import annotations

import mpmath
import numpy as np
import sympy as sp

from lagrange2c.ir import symbols as S
from lagrange2c.ir.symbols import Q

DIGITS = 30


def _shape(spec):
    k = spec.kernel
    if isinstance(k.f, sp.Piecewise):
        return sp.Piecewise(*[(e, c) for e, c in k.f.args[:-1]],
                            (k.f.args[-1][0], Q < k.support), (0, True))
    return sp.Piecewise((k.f, Q < k.support), (0, True))


def _bracketed_root(f, guess):
    """Root of f (negative below it, positive above) near guess: bracket, then Illinois."""
    lo, hi = guess / mpmath.mpf("1.05"), guess * mpmath.mpf("1.05")
    for _ in range(200):
        if f(lo) < 0 < f(hi):
            return mpmath.findroot(f, (lo, hi), solver="illinois", tol=mpmath.mpf(10) ** (-2 * DIGITS))
        lo, hi = (lo / 2, hi) if f(lo) >= 0 else (lo, hi * 2)
    raise ValueError("no smoothing length satisfies the constraint (too few neighbours?)")


class _System:
    """Numeric L, rho and momenta of one small particle set."""

    def __init__(self, spec, m, fields, box_shift):
        self.spec, self.d, self.n = spec, spec.dimension, len(m)
        mpmath.mp.dps = DIGITS
        self.m = [mpmath.mpf(repr(float(v))) for v in m]
        self.box_shift = box_shift
        f = sp.lambdify(Q, _shape(spec), "mpmath")
        sigma = mpmath.mpf(str(sp.N(spec.kernel.sigma, DIGITS + 5)))
        self.W = lambda r, h: sigma * f(r / h) / h ** self.d
        # Lambda(rho, v, r) per particle, and its momentum / mass matrix in v
        rho, axes = sp.Symbol("R", positive=True), S.axes(self.d)
        V = [sp.Symbol(f"V{a}", real=True) for a in axes]
        X = [sp.Symbol(f"X{a}", real=True) for a in axes]
        M = sp.Symbol("M", positive=True)
        F = [sp.Symbol(f"F_{f}", real=True) for f in spec.fields]
        sub = {S.RHO: rho, S.V2: sum(c**2 for c in V)}
        for k, a in enumerate(axes):
            sub[S.coordinate(a)], sub[S.velocity(a)] = X[k], V[k]
        sub.update({S.particle_field(f): s for f, s in zip(spec.fields, F)})
        lam = M / rho * spec.expanded_density().xreplace(sub)
        args = [rho, M] + V + X + F
        self.lam = sp.lambdify(args, lam, "mpmath")
        p = [sp.diff(lam, v) for v in V]
        self.p = [sp.lambdify(args, e, "mpmath") for e in p]
        self.mass = [[sp.lambdify(args, sp.diff(e, v), "mpmath") for v in V] for e in p]
        # interpolant weights w_i (1 unless [lagrangian] weight): rho_i = sum_j m_j w_j W_ij
        wexpr = spec.expanded_weight().xreplace(
            {S.particle_field(f): s for f, s in zip(spec.fields, F)})
        self.weight = sp.lambdify(F, wexpr, "mpmath")
        self.set_fields([[mpmath.mpf(repr(float(fields[f][i]))) for f in spec.fields]
                         for i in range(self.n)])
        r = sp.Symbol("r", positive=True)
        mi, mj, hi, hj = sp.symbols("m_i m_j h_i h_j", positive=True)
        self.potentials = []
        from lagrange2c.ir.pairs import R, particle
        for pot in spec.pair_potentials:
            e = pot.potential.subs(spec.parameter_values()).xreplace(
                {R: r, particle("m", "i"): mi, particle("m", "j"): mj,
                 particle("h", "i"): hi, particle("h", "j"): hj})
            fn = sp.lambdify((r, mi, mj, hi, hj), e, "mpmath")
            cut = None if pot.cutoff is None else mpmath.mpf(str(sp.N(pot.cutoff, DIGITS)))
            self.potentials.append((fn, cut))

    def set_fields(self, fields):
        """Per-particle field values (a list of lists of mpf); the weights follow them."""
        self.fields = fields
        self.w = [mpmath.mpf(self.weight(*fields[i])) for i in range(self.n)]

    def distance(self, x, i, j):
        return mpmath.sqrt(sum((x[i][k] - x[j][k] - self.box_shift[i][j][k]) ** 2
                               for k in range(self.d)))

    def density(self, x, h_guess):
        """rho_i and h_i at positions x (h solved if the spec is adaptive)."""
        rho, hs = [], []
        for i in range(self.n):
            dist = [self.distance(x, i, j) for j in range(self.n)]

            def rho_at(h):
                return sum(self.m[j] * self.w[j] * self.W(dist[j], h) for j in range(self.n))

            if self.spec.smoothing.mode == "adaptive":
                eta = mpmath.mpf(str(sp.N(self.spec.smoothing.eta, DIGITS)))
                wanted = lambda h: self.m[i] * self.w[i] * (eta / h) ** self.d  # noqa: E731
                h = _bracketed_root(lambda h: rho_at(h) - wanted(h), h_guess[i])
            else:
                h = h_guess[i]
            hs.append(h)
            rho.append(rho_at(h))
        return rho, hs

    def lagrangian(self, x, v, h_guess):
        rho, hs = self.density(x, h_guess)
        total = sum(self.lam(rho[i], self.m[i], *v[i], *x[i], *self.fields[i])
                    for i in range(self.n))
        for fn, cut in self.potentials:
            for i in range(self.n):
                for j in range(i + 1, self.n):
                    r = self.distance(x, i, j)
                    if cut is None or r < cut:
                        total -= (fn(r, self.m[i], self.m[j], hs[i], hs[j])
                                  + fn(r, self.m[j], self.m[i], hs[j], hs[i])) / 2
        return total

    def energy(self, x, v, h_guess):
        """E = sum_i p_i.v_i - L: the Hamiltonian, as a number."""
        rho, _ = self.density(x, h_guess)
        pv = sum(p(rho[i], self.m[i], *v[i], *x[i], *self.fields[i]) * v[i][b]
                 for i in range(self.n) for b, p in enumerate(self.p))
        return pv - self.lagrangian(x, v, h_guess)

    def momentum(self, x, v, h_guess, k):
        rho, _ = self.density(x, h_guess)
        return [p(rho[k], self.m[k], *v[k], *x[k], *self.fields[k]) for p in self.p]


def explicit_equations(spec, x, v, m, h, fields=None):
    """rho, h, drho_dt and a of every particle from the written-out Lagrangian."""
    d, n = spec.dimension, len(m)
    sys, X, Vv = _setup(spec, x, v, m, fields)
    h0 = [mpmath.mpf(repr(float(c))) for c in h]
    rho, hs = sys.density(X, h0)
    h_solved = hs  # start each perturbed solve from the converged h

    def moved(k, b, t):
        Y = [list(row) for row in X]
        Y[k][b] = t
        return Y

    def along_flow(eps):
        return [[X[i][b] + eps * Vv[i][b] for b in range(d)] for i in range(n)]

    a = np.zeros((n, d))
    drho = np.zeros(n)
    for k in range(n):
        force = mpmath.matrix([mpmath.diff(lambda t: sys.lagrangian(moved(k, b, t), Vv, h_solved),
                                           X[k][b]) for b in range(d)])
        dpdt = [mpmath.diff(lambda e: sys.momentum(along_flow(e), Vv, h_solved, k)[b], 0)
                for b in range(d)]
        M = mpmath.matrix(d, d)
        for b in range(d):
            for c in range(d):
                M[b, c] = sys.mass[b][c](rho[k], sys.m[k], *Vv[k], *X[k], *sys.fields[k])
        acc = mpmath.lu_solve(M, force - mpmath.matrix(dpdt))
        a[k] = [float(acc[b]) for b in range(d)]
        drho[k] = float(mpmath.diff(lambda e: sys.density(along_flow(e), h_solved)[0][k], 0))
    return dict(rho=np.array([float(r) for r in rho]), h=np.array([float(c) for c in hs]),
                drho_dt=drho, a=a)


def _setup(spec, x, v, m, fields):
    """The numeric system and mpf copies of x and v (minimum image fixed at x)."""
    d, n = spec.dimension, len(m)
    x = np.asarray(x, dtype=float).reshape(n, d)
    v = np.asarray(v, dtype=float).reshape(n, d)
    shift = [[[0.0] * d for _ in range(n)] for _ in range(n)]
    if spec.box is not None:  # minimum image, fixed at this configuration
        for i in range(n):
            for j in range(n):
                for k in range(d):
                    if spec.box.periodic[k]:
                        L = spec.box.size[k]
                        shift[i][j][k] = mpmath.mpf(repr(float(L * np.floor((x[i, k] - x[j, k]) / L + 0.5))))
    sys = _System(spec, m, fields or {}, shift)
    mp = lambda a: [[mpmath.mpf(repr(float(c))) for c in row] for row in a]  # noqa: E731
    return sys, mp(x), mp(v)


def explicit_energy_rates(spec, x, v, m, h, fields, a, field_rates):
    """The written-out total energy E(r, v, fields) = sum_i p_i.v_i - L and its rates.

    Returns (E, mechanical, fields_part): the derivatives of E along the motion at
    fixed fields, d/de E(x + e v, v + e a) (the work of the non-conservative forces,
    as the conservative ones keep E), and along the field rates at fixed x and v,
    d/de E(fields + e field_rates) (what changing e.g. the entropy adds; with a
    weighted interpolant this includes the neighbours' densities).  Each is one
    30-digit numerical derivative of the one number E; nothing is shared with the
    derived equations but the spec.
    """
    sys, X, V = _setup(spec, x, v, m, fields)
    n, d = len(m), spec.dimension
    A = np.asarray(a, dtype=float).reshape(n, d)
    h0 = [mpmath.mpf(repr(float(c))) for c in h]
    _, hs = sys.density(X, h0)
    base = [list(row) for row in sys.fields]
    rates = [[mpmath.mpf(repr(float(field_rates.get(f, np.zeros(n))[i]))) for f in spec.fields]
             for i in range(n)]

    def mechanical(e):
        return sys.energy([[X[i][b] + e * V[i][b] for b in range(d)] for i in range(n)],
                          [[V[i][b] + e * A[i, b] for b in range(d)] for i in range(n)], hs)

    def heated(e):
        sys.set_fields([[base[i][k] + e * rates[i][k] for k in range(len(spec.fields))]
                        for i in range(n)])
        try:
            return sys.energy(X, V, hs)
        finally:
            sys.set_fields(base)

    energy = sys.energy(X, V, hs)
    return float(energy), float(mpmath.diff(mechanical, 0)), float(mpmath.diff(heated, 0))
