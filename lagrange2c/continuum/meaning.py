"""What a derived field or particle equation means, recognised by its structure.

Each recogniser compares the equation with one standard form by SymPy
(``simplify(a - b) == 0``), so a meaning is stated only when it was checked:

* continuity: delta F = c (rho_t + div(rho u)) with u a field or a gradient;
* an algebraic constraint: delta F is linear in F and has no derivative of F, so
  it fixes F; a potential flow when F = d_a G for another field G;
* the kernel-smoothed Euler equation: on shell (the algebraic constraints
  substituted), G_a = nu_i d_a (phi_t + |grad phi|^2/2 + w(rho)) with w = dU/drho,
  U(rho) the density with every field set to 0 (minus sign: -U is the energy term).

Anything else is reported as not recognised.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import permutations

import sympy as sp

from lagrange2c.continuum.variation import NU, FieldEquation, ParticleEquation, is_zero


@dataclass(frozen=True)
class Meaning:
    recognised: bool
    kind: str  # "continuity", "potential flow", "algebraic constraint",
    #            "kernel-smoothed Euler equation" or "not recognised"
    text: str  # one line of Markdown with LaTeX
    solution: tuple[sp.Expr, sp.Expr] | None = None  # (F, expr) of a constraint F = expr
    bernoulli: sp.Expr | None = None  # Euler: G_a = nu_i d_a bernoulli on shell


def _tex(e):
    return sp.latex(e)


def _velocity_candidates(spec):
    """Velocity fields u for the continuity test: d-tuples of fields, or gradients."""
    xs = spec.variables[:-1]
    fs = spec.field_functions
    out = [tuple(p) for p in permutations(fs, len(xs))]
    out += [tuple(sp.diff(f, x) for x in xs) for f in fs]
    return out


def continuity(eq: FieldEquation, spec) -> Meaning | None:
    rho, xs = spec.rho, spec.variables[:-1]
    e = sp.expand(eq.continuum)
    c = e.coeff(sp.diff(rho, spec.variables[-1]))
    if c == 0:
        return None
    for u in _velocity_candidates(spec):
        if is_zero(e - c * (sp.diff(rho, spec.variables[-1])
                            + sum(sp.diff(rho * ua, x) for ua, x in zip(u, xs)))):
            flux = (f"\\partial_x\\left({_tex(rho)}\\,{_tex(u[0])}\\right)" if len(xs) == 1
                    else f"\\nabla\\cdot\\left({_tex(rho)}\\,\\left({', '.join(map(_tex, u))}"
                         "\\right)\\right)")
            factor = "" if c == 1 else f" (times ${_tex(c)}$)"
            return Meaning(True, "continuity",
                           f"continuity: $\\partial_t {_tex(rho)} + {flux} = 0${factor}, mass "
                           "conservation with the density carried by the velocity "
                           f"${', '.join(map(_tex, u))}$.")
    return None


def constraint(eq: FieldEquation, spec) -> Meaning | None:
    F, e = eq.function, sp.expand(eq.continuum)
    if not e.has(F) or any(d.expr == F for d in e.atoms(sp.Derivative)):
        return None
    c = sp.diff(e, F)
    if c == 0 or c.has(F):
        return None
    sol = sp.expand(F - e / c)
    if not is_zero(c * (F - sol) - e):
        return None
    where = "" if c.is_number else f" wherever ${_tex(c)} \\neq 0$"
    for G in spec.field_functions:
        for x in spec.variables[:-1]:
            if G != F and is_zero(sol - sp.diff(G, x)):
                return Meaning(True, "potential flow",
                               f"potential flow: ${_tex(F)} = {_tex(sol)}${where}; "
                               f"${_tex(G)}$ is the velocity potential (no vorticity).",
                               solution=(F, sol))
    return Meaning(True, "algebraic constraint", f"an algebraic constraint: ${_tex(F)} = {_tex(sol)}$"
                   f"{where}, fixing ${_tex(F)}$ by the other fields.", solution=(F, sol))


def field_meaning(eq: FieldEquation, spec) -> Meaning:
    if eq.continuum == 0:
        return Meaning(False, "not recognised", f"the variation of ${_tex(eq.function)}$ "
                       "vanishes identically: the density does not constrain it.")
    for recognise in (continuity, constraint):
        m = recognise(eq, spec)
        if m is not None:
            return m
    return Meaning(False, "not recognised", "not recognised: neither continuity nor an "
                   "algebraic constraint on the field (the equation is shown as derived).")


def internal_energy(spec, continuum_density):
    """U(rho): minus the density with every field set to 0; None if it has rho_x or rho_t."""
    U = -continuum_density.subs({f: sp.Integer(0) for f in spec.field_functions}).doit()
    if any(d.expr == spec.rho for d in U.atoms(sp.Derivative)):
        return None
    return U


def particle_meaning(pe: ParticleEquation, spec, continuum_density, solutions) -> Meaning:
    """Euler (kernel-smoothed) if on shell G_a = nu_i d_a (phi_t + |grad phi|^2/2 + w)."""
    xs, t = spec.variables[:-1], spec.variables[-1]
    rho = spec.rho
    motion = ("It contains no $\\ddot r_i$" + (" and no $\\dot r_i$" if pe.rdot_free else "")
              + ": a condition on the fields around each particle, not an equation of motion."
              if pe.rddot_free else "It contains $\\ddot r_i$: an equation of motion.")
    U = internal_energy(spec, continuum_density)
    on_shell = dict(solutions)
    G = [sp.expand(g.subs(on_shell).doit()) for g in pe.smoothed]
    if U is not None:
        w = sp.simplify(sp.diff(U, rho))
        for phi in spec.field_functions:
            if phi in on_shell:
                continue
            B = sp.diff(phi, t) + sum(sp.diff(phi, x) ** 2 for x in xs) / 2 + w
            if all(is_zero(g - NU * sp.diff(B, x)) for g, x in zip(G, xs)):
                u = ", ".join(_tex(sp.diff(phi, x)) for x in xs)
                return Meaning(True, "kernel-smoothed Euler equation",
                               "the kernel-smoothed Euler equation: on shell, with the velocity "
                               f"$u = ({u})$, $G = \\nu_i\\nabla B$ with $B$ above, i.e. "
                               "$\\int W_i\\,[\\partial_t u + (u\\cdot\\nabla) u + \\nabla w]\\,dx = 0$ "
                               f"with the enthalpy $w = {_tex(w)}$ ($\\nabla w = \\nabla P/\\rho$). "
                               + motion, bernoulli=B)
    return Meaning(False, "not recognised", "not recognised as a kernel-smoothed Euler "
                   "equation (the equation is shown as derived). " + motion)
