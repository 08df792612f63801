"""An independent reference: the N-particle Lagrangian written out in full.

For a handful of particles, every rho_i is written as an explicit sum of kernel
terms with the concrete (piecewise) kernel, L = sum_i m_i/rho_i * Lagr(...) is
built with SymPy, and the Euler-Lagrange equations

    M_k a_k = dL/dr_k - sum_j (d p_k / d r_j) . v_j,   p_k = dL/dv_k,  M_k = dp_k/dv_k

are formed by differentiating that one expression (momenta and mass matrix
symbolically, position derivatives numerically at 30 digits with mpmath): no
pair structure, no chain rule through rho, nothing shared with
lagrange2c.variation.
"""

from __future__ import annotations

import mpmath
import numpy as np
import sympy as sp

from . import symbols as S
from .symbols import Q

DIGITS = 30


def _kernel(spec):
    k = spec.kernel
    f = sp.Piecewise((k.f, Q < k.support), (0, True)) if not isinstance(k.f, sp.Piecewise) \
        else sp.Piecewise(*[(e, c) for e, c in k.f.args[:-1]],
                          (k.f.args[-1][0], Q < k.support), (0, True))
    return lambda r, h: k.sigma * f.subs(Q, r / h) / h**spec.dimension


def explicit_equations(spec, x, v, m, h, fields=None):
    """rho, drho_dt and a of every particle from the written-out Lagrangian (30 digits)."""
    d, n = spec.dimension, len(m)
    axes = S.axes(d)
    x = np.asarray(x, dtype=float).reshape(n, d)
    v = np.asarray(v, dtype=float).reshape(n, d)
    X = [[sp.Symbol(f"X{i}{a}", real=True) for a in axes] for i in range(n)]
    V = [[sp.Symbol(f"V{i}{a}", real=True) for a in axes] for i in range(n)]
    W = _kernel(spec)
    box = spec.box
    mass = [sp.Float(mi, DIGITS) for mi in m]
    hs = [sp.Float(hi, DIGITS) for hi in h]

    def separation(i, j, k):
        shift = 0
        if box is not None and box.periodic[k]:  # the minimum image, fixed at this configuration
            L = box.size[k]
            shift = L * np.floor((x[i, k] - x[j, k]) / L + 0.5)
        return X[i][k] - X[j][k] - sp.Float(shift, DIGITS)

    rho = []
    for i in range(n):
        total = mass[i] * W(sp.Integer(0), hs[i])  # self term: no position dependence
        for j in range(n):
            if j != i:
                r = sp.sqrt(sum(separation(i, j, k) ** 2 for k in range(d)))
                total += mass[j] * W(r, hs[i])
        rho.append(total)
    density = spec.expanded_density()
    L = 0
    for i in range(n):
        sub = {S.RHO: rho[i], S.V2: sum(c**2 for c in V[i])}
        for k, a in enumerate(axes):
            sub[S.coordinate(a)] = X[i][k]
            sub[S.velocity(a)] = V[i][k]
        for f, vals in (fields or {}).items():
            sub[S.particle_field(f)] = sp.Float(vals[i], DIGITS)
        L += mass[i] / rho[i] * density.xreplace(sub)

    flat_x = [s for row in X for s in row]
    flat_v = [s for row in V for s in row]
    mpmath.mp.dps = DIGITS
    args = flat_x + flat_v
    point = [mpmath.mpf(repr(float(val))) for val in list(x.ravel()) + list(v.ravel())]
    lagrangian = sp.lambdify(args, L, modules="mpmath")
    # p_k = dL/dv_k and its Jacobian M_k are cheap symbolically (v enters polynomially);
    # dL/dr_k and dp_k/dr_j are taken numerically at 30 digits (mpmath.diff).
    momenta = [[sp.diff(L, s) for s in V[k]] for k in range(n)]

    def partial(fn, index):
        def at(t):
            values = list(point)
            values[index] = t
            return fn(*values)
        return mpmath.diff(at, point[index])

    rho_fns = [sp.lambdify(args, r, modules="mpmath") for r in rho]
    a = np.zeros((n, d))
    drho = np.zeros(n)
    rho_out = np.array([float(fn(*point)) for fn in rho_fns])
    for k in range(n):
        force = mpmath.matrix([partial(lagrangian, k * d + b) for b in range(d)])
        M = mpmath.matrix(d, d)
        for b in range(d):
            p_kb = momenta[k][b]
            for c in range(d):
                M[b, c] = sp.lambdify(args, sp.diff(p_kb, V[k][c]), modules="mpmath")(*point)
            if p_kb.free_symbols & set(flat_x):  # d p_k/dt at fixed acceleration
                fn = sp.lambdify(args, p_kb, modules="mpmath")
                force[b] -= sum(partial(fn, j) * point[n * d + j] for j in range(n * d))
        acc = mpmath.lu_solve(M, force)
        a[k] = [float(acc[b]) for b in range(d)]
        drho[k] = float(sum(partial(rho_fns[k], j) * point[n * d + j] for j in range(n * d)))
    return dict(rho=rho_out, drho_dt=drho, a=a)
