"""Field and particle variations of a continuum spec (seed section 5), with SymPy.

The density of a :class:`~lagrange2c.continuum.spec.ContinuumSpec` is realised in
three ways, because each variation needs a different view of the particles:

* continuum form: rho(x, t) stays a function and each sum_particles(...) becomes
  a0 rho + h a1 rho_x - h b1 rho_t (eqs. 16, 17, 19) -- for the field variations;
* particle form: n explicit particles, rho = sum_j nu_j W((x - r_j(t))/h) and each
  sum written out -- to check that the continuum form is the same Lagrangian;
* around particle i: rho = nu_i K(x - r_i) + R(x, t) with R the other particles
  (independent of r_i), written with the particle at the origin -- to vary r_i.

Field variations are ``euler_equations`` in (x, ..., t).  The particle variation is
the Euler-Lagrange equation of r_i in L = int L dx, taken pointwise under the
integral (r_i enters only through K, eq. 15: d/dr_i K = -grad K), then integrated
by parts (``weak_form``) so that no derivative acts on the kernel:
int K(x - r_i) G dx = 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp
from sympy.calculus.euler import euler_equations

from lagrange2c.continuum.spec import (
    AXES,
    NU_I,
    R_I,
    RDOT_I,
    SUM,
    WPRIME,
    ContinuumSpec,
    H,
    T,
    W,
    sum_coefficients,
)
from lagrange2c.errors import NotSupportedError

K = sp.Function("K")  # kernel of the varied particle, K(s) = W(s/h)
NU = sp.Symbol("nu_i", positive=True)


def el_expressions(L, funcs, xs):
    """Euler-Lagrange expressions, one per function (lhs - rhs of euler_equations).

    euler_equations leaves out an equation that is identically 0 = 0; that is a 0 here.
    """
    out = []
    for f in funcs:
        eqs = euler_equations(L, [f], list(xs))
        out.append(sp.S.Zero if not eqs else eqs[0].lhs - eqs[0].rhs)
    return out


def _sum_as_density(f, density):
    """sum_j f_j through eqs. 16/17/19 for the particles whose density is ``density``."""
    a0, a1, b1 = sum_coefficients(f, AXES[0])
    return a0 * density + H * a1 * sp.diff(density, AXES[0]) - H * b1 * sp.diff(density, T)


def _replace_sums(expr, realise):
    return expr.xreplace({s: realise(s.args[0]) for s in expr.atoms(SUM)})


def continuum_form(spec: ContinuumSpec) -> sp.Expr:
    """The density with every particle sum written through rho (a function of x, t)."""
    return _replace_sums(spec.density, lambda f: _sum_as_density(f, spec.rho)).doit()


def particles(n):
    """(r_j(t), nu_j) for n explicit particles."""
    return [sp.Function(f"r_{j}")(T) for j in range(n)], sp.symbols(f"nu_0:{n}", positive=True)


def w_prime(arg):
    """W'(arg) as SymPy writes it (a Subs of the derivative)."""
    u = sp.Dummy("u")
    return sp.Subs(sp.diff(W(u), u), u, arg)


def interpolant(n):
    """rho(x, t) = sum_j nu_j W((x - r_j(t))/h) (eq. 16), 1D."""
    r, nu = particles(n)
    return sum(nu[j] * W((AXES[0] - r[j]) / H) for j in range(n))


def particle_form(spec: ContinuumSpec, n) -> sp.Expr:
    """The density with n explicit particles (1D)."""
    r, nu = particles(n)

    def one(f, j):
        f = f.replace(lambda e: isinstance(e, WPRIME), lambda e: w_prime(e.args[0]))
        return f.xreplace({R_I: r[j], RDOT_I: sp.diff(r[j], T), NU_I: nu[j]})

    L = _replace_sums(spec.density, lambda f: sum(one(f, j) for j in range(n)))
    return L.subs(spec.rho, interpolant(n)).doit()


def _interpolant_substituted(expr, spec, n):
    return expr.subs(spec.rho, interpolant(n)).doit()


def is_zero(expr):
    return sp.simplify(sp.expand(expr.doit())) == 0


def simplest(expr):
    """The shorter of the expanded and the factored form."""
    e = sp.expand(expr)
    return min((e, sp.factor(e)), key=sp.count_ops)


@dataclass(frozen=True)
class FieldEquation:
    """delta F for one declared field F: the Euler-Lagrange expression (= 0)."""

    field: str
    function: sp.Expr  # F(x, ..., t)
    continuum: sp.Expr  # EL expression, continuum form (rho a function)
    simplified: sp.Expr
    particle: sp.Expr | None  # EL expression, particle form (1D), None in 2D/3D
    forms_agree: bool | None  # particle form == continuum form with rho = eq. 16


@dataclass(frozen=True)
class FieldVariations:
    spec: ContinuumSpec
    continuum_density: sp.Expr
    particle_density: sp.Expr | None  # with n_particles explicit particles (1D)
    lagrangians_agree: bool | None  # the two forms of the density, rho = eq. 16
    equations: tuple[FieldEquation, ...]
    n_particles: int

    def __getitem__(self, field) -> FieldEquation:
        return next(e for e in self.equations if e.field == field)


def field_equations(spec: ContinuumSpec, n=2) -> FieldVariations:
    """delta F for every declared field; in 1D also in the particle form (n particles)."""
    xs = spec.variables
    funcs = spec.field_functions
    Lc = continuum_form(spec)
    continuum = el_expressions(Lc, funcs, xs)
    particle, agree, same_L, Lp = [None] * len(funcs), [None] * len(funcs), None, None
    if spec.dimension == 1:
        Lp = particle_form(spec, n)
        particle = el_expressions(Lp, funcs, xs)
        agree = [is_zero(p - _interpolant_substituted(c, spec, n))
                 for p, c in zip(particle, continuum)]
        same_L = is_zero(Lp - _interpolant_substituted(Lc, spec, n))
    eqs = tuple(FieldEquation(field=name, function=f, continuum=c, simplified=simplest(c),
                              particle=p, forms_agree=a)
                for name, f, c, p, a in zip(spec.fields, funcs, continuum, particle, agree))
    return FieldVariations(spec=spec, continuum_density=Lc, particle_density=Lp,
                           lagrangians_agree=same_L, equations=eqs, n_particles=n)


# ---------------------------------------------------------------------------------------
# delta r_i
def weak_form(expr, K, xs):
    """int expr dx = int K(x) G dx for expr linear in K(x) and its derivatives.

    expr = sum_alpha c_alpha d^alpha K  ->  G = sum_alpha (-1)^|alpha| d^alpha c_alpha
    (integration by parts; K has compact support, so no boundary terms).
    """
    Kx = K(*xs)
    derivs = sorted((d for d in expr.atoms(sp.Derivative) if d.expr == Kx),
                    key=sp.default_sort_key)
    dummies = {d: sp.Dummy() for d in derivs}
    dummies[Kx] = sp.Dummy()
    e = expr.xreplace({d: s for d, s in dummies.items() if d != Kx})
    e = e.xreplace({Kx: dummies[Kx]})
    if any(s in sp.diff(e, s2).free_symbols for s in dummies.values() for s2 in dummies.values()):
        raise ValueError("expression is not linear in the kernel")
    G = sp.S.Zero
    for obj, s in dummies.items():
        term = sp.diff(e, s)
        for var in ([] if obj == Kx else list(obj.variables)):
            term = -sp.diff(term, var)
        G += term
    rest = e.subs({s: 0 for s in dummies.values()})
    if sp.simplify(rest) != 0:
        raise ValueError("expression has a part without the kernel")
    return G


@dataclass(frozen=True)
class ParticleEquation:
    """delta r_i in dim dimensions: int K(x - r_i) G_a dx = 0, a = 1..dim."""

    dim: int
    pointwise: tuple[sp.Expr, ...]  # integrand of d/dt dL/d rdot_a - dL/dr_a, around r_i = 0
    smoothed: tuple[sp.Expr, ...]  # G_a after integration by parts, simplified
    momentum: tuple[sp.Expr, ...]  # p_a = int K(x - r_i) (...) dx: the bracket
    rdot_free: bool  # no particle velocity left in G
    rddot_free: bool  # no particle acceleration in G: a constraint, not an equation of motion
    rdot: tuple[sp.Symbol, ...]
    rddot: tuple[sp.Symbol, ...]


def _kernel_atoms(expr, Kx):
    return [Kx] + [d for d in expr.atoms(sp.Derivative) if d.expr == Kx]


def shift_derivative(expr, Kx, xs, axis):
    """d/dr_i,a of an expression in which r_i enters only through K(x - r_i).

    Written around the particle (K = K(x), r_i = 0): every kernel factor
    d^alpha K(x - r_i) contributes -d_a d^alpha K (seed eq. 15).
    """
    atoms = _kernel_atoms(expr, Kx)
    dummies = {k: sp.Dummy() for k in atoms}
    e = expr.xreplace({k: d for k, d in dummies.items() if k != Kx}).xreplace({Kx: dummies[Kx]})
    back = {d: k for k, d in dummies.items()}
    return -sum(sp.diff(e, d).xreplace(back) * sp.diff(k, xs[axis]) for k, d in dummies.items())


def _density_around(spec, Kx, R, rdot):
    """rho -> nu_i K + R, with each time derivative of rho through the moving kernel:
    d^alpha d_t rho = -nu_i rdot . grad d^alpha K + d^alpha d_t R."""
    xs, t = spec.variables[:-1], spec.variables[-1]

    def derivative(d):
        wrt = [v for v, n in d.variable_count for _ in range(n)]
        if wrt.count(t) > 1:
            raise NotSupportedError("a second time derivative of rho would bring in the "
                                    "particle acceleration; not supported", file=spec.source,
                                    key="[continuum] lagrangian_density")
        space = [v for v in wrt if v != t]
        if t not in wrt:
            return sp.diff(NU * Kx + R, *space)
        return -NU * sum(s * sp.diff(Kx, x, *space) for s, x in zip(rdot, xs)) + sp.diff(R, *wrt)

    return derivative, NU * Kx + R


def around_particle(spec: ContinuumSpec, rdot):
    """The density around particle i at the origin: rho = nu_i K(x) + R(x, t), R the
    other particles (independent of r_i), rdot_i the particle's velocity; returns (L, K, R)."""
    xs = spec.variables[:-1]
    R = sp.Function("R")(*spec.variables)
    Kx = K(*xs)

    def own_and_others(f):
        own = f.replace(lambda e: isinstance(e, W), lambda e: Kx).replace(
            lambda e: isinstance(e, WPRIME), lambda e: H * sp.diff(Kx, xs[0]))
        return own.xreplace({RDOT_I: rdot[0], NU_I: NU}) + _sum_as_density(f, R)

    derivative, rho_i = _density_around(spec, Kx, R, rdot)
    L = _replace_sums(spec.density, own_and_others)
    L = L.xreplace({d: derivative(d) for d in L.atoms(sp.Derivative) if d.expr == spec.rho})
    return L.xreplace({spec.rho: rho_i}), Kx, R


def particle_equation(spec: ContinuumSpec) -> ParticleEquation:
    """Vary r_i in int L dx (see the module docstring); result in the total density rho.

    d/dt at the moving particle = explicit d/dt + rdot . d/dr_i + rddot . d/d rdot.
    """
    dim = spec.dimension
    xs = spec.variables[:-1]
    rdot = sp.symbols(f"rdot_1:{dim + 1}", real=True)
    rddot = sp.symbols(f"rddot_1:{dim + 1}", real=True)
    L, Kx, R = around_particle(spec, rdot)

    def total(e):  # R written as rho - nu_i K: the coefficients use the total density
        return sp.expand(e.subs(R, spec.rho - NU * Kx).doit())

    pointwise, smoothed, momentum = [], [], []
    for a in range(dim):
        p = sp.diff(L, rdot[a])
        dpdt = (sp.diff(p, T) + sum(rdot[b] * shift_derivative(p, Kx, xs, b) for b in range(dim))
                + sum(rddot[b] * sp.diff(p, rdot[b]) for b in range(dim)))
        E = total(dpdt - shift_derivative(L, Kx, xs, a))
        pointwise.append(E)
        smoothed.append(sp.simplify(weak_form(E, K, xs)))
        momentum.append(sp.simplify(weak_form(total(p), K, xs)))
    free = set().union(*(g.free_symbols for g in smoothed))
    return ParticleEquation(dim=dim, pointwise=tuple(pointwise), smoothed=tuple(smoothed),
                            momentum=tuple(momentum), rdot_free=not (free & set(rdot)),
                            rddot_free=not (free & set(rddot)), rdot=rdot, rddot=rddot)
