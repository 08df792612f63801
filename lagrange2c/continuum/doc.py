"""``lagrange2c derive`` for a continuum spec: every variation, simplified, with its meaning.

Everything shown is computed when the page is generated: the field equations
(``field_variation.field_equations``), the particle equation
(``field_variation.particle_equation``) and their meanings, recognised by
structure (``field_meaning``) or reported as not recognised.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from lagrange2c.continuum.meaning import Meaning, field_meaning, particle_meaning
from lagrange2c.continuum.spec import NU_I, R_I, RDOT_I, SUM, WPRIME, ContinuumSpec
from lagrange2c.continuum.variation import (
    FieldVariations,
    ParticleEquation,
    field_equations,
    particle_equation,
)


@dataclass(frozen=True)
class ContinuumDerivation:
    spec: ContinuumSpec
    fields: FieldVariations
    field_meanings: tuple[Meaning, ...]
    particle: ParticleEquation
    particle_meaning: Meaning


def derive_continuum(spec: ContinuumSpec, n_particles=2) -> ContinuumDerivation:
    fv = field_equations(spec, n_particles)
    meanings = tuple(field_meaning(e, spec) for e in fv.equations)
    pe = particle_equation(spec)
    solutions = [m.solution for m in meanings if m.solution is not None]
    return ContinuumDerivation(spec=spec, fields=fv, field_meanings=meanings, particle=pe,
                               particle_meaning=particle_meaning(pe, spec, fv.continuum_density,
                                                                 solutions))


def _tex(e):
    return sp.latex(e)


def display_density(spec):
    """The density as written: each sum_particles(f) as sum_i f_i, Wprime as W'."""
    i, n = sp.symbols("i N", integer=True)
    per = {R_I: sp.Function("r_i")(spec.variables[-1]), RDOT_I: sp.Symbol("\\dot{r}_i"),
           NU_I: sp.Symbol("nu_i")}
    wprime = sp.Function("W'")

    def shown(f):
        f = f.replace(lambda e: isinstance(e, WPRIME), lambda e: wprime(e.args[0]))
        return sp.Sum(f.xreplace(per), (i, 0, n))

    return spec.density.xreplace({s: shown(s.args[0]) for s in spec.density.atoms(SUM)})


def markdown(d: ContinuumDerivation) -> str:
    spec, fv, pe = d.spec, d.fields, d.particle
    out = []
    w = out.append
    fields = ", ".join(f"${_tex(f)}$" for f in spec.field_functions)
    w(f"# Field and particle variations: `{spec.name}`\n")
    w(f"From `{spec.source}` ({spec.dimension}D; fields {fields}; $\\rho$ is the particle "
      "interpolant $\\sum_i \\nu_i W((x-r_i)/h)$, seed eq. 16). Every equation below is "
      "derived with SymPy when this page is generated; every meaning is a checked match "
      "with a standard form, or says that none was found.\n")
    w("## The Lagrangian density\n")
    if spec.parameters or spec.definitions:
        given = [f"${_tex(sp.Symbol(p))} = {_tex(val)}$" for p, val in spec.parameters]
        given += [f"${_tex(sp.Symbol(n))} = {_tex(e)}$" for n, e in spec.definitions]
        w("With " + ", ".join(given) + " (substituted below; parameters stay symbols):\n")
    w(f"$$ \\mathcal{{L}} = {_tex(display_density(spec))} $$\n")
    if spec.density.has(SUM):
        w("With the particle sums written through the interpolant (eqs. 17 and 19: "
          "$\\sum_i \\nu_i W'_i/h = \\partial_x\\rho$, $\\sum_i \\nu_i \\dot r_i W'_i/h = "
          "-\\partial_t\\rho$):\n")
        w(f"$$ \\mathcal{{L}} = {_tex(sp.expand(fv.continuum_density))} $$\n")
    if fv.lagrangians_agree is not None:
        w(f"Written out for {fv.n_particles} explicit particles, the density is the same "
          f"function as this continuum form with $\\rho$ = eq. 16: **{fv.lagrangians_agree}**.\n")
    for eq, m in zip(fv.equations, d.field_meanings):
        w(f"## δ${_tex(sp.Symbol(eq.field))}$: {m.kind}\n")
        w(f"Euler–Lagrange equation of ${_tex(eq.function)}$ (`euler_equations`), simplified:\n")
        w(f"$$ {_tex(eq.simplified)} = 0 $$\n")
        if eq.forms_agree is not None:
            w(f"(the particle form gives the same equation: **{eq.forms_agree}**)\n")
        w(f"**Meaning:** {m.text}\n")
    pm = d.particle_meaning
    w(f"## δrᵢ: {pm.kind}\n")
    w("Vary the position $r_i$ of one particle in $\\int\\mathcal{L}\\,dx$, with "
      "$\\rho = \\nu_i K(x - r_i) + R$ ($K(s) = W(s/h)$, $R$ the other particles). The "
      "Euler–Lagrange equation $\\frac{d}{dt}\\frac{\\partial L}{\\partial \\dot r_i} = "
      "\\frac{\\partial L}{\\partial r_i}$, integrated by parts until no derivative acts on "
      "$K$, is $\\int K(x - r_i)\\,G\\,dx = 0$ with\n")
    for a, g in enumerate(pe.smoothed):
        label = "G" if pe.dim == 1 else f"G_{'xyz'[a]}"
        w(f"$$ {label} = {_tex(g)} $$\n")
    w("The canonical momentum is $p_i = \\int K(x - r_i)\\,(" +
      ", ".join(_tex(p) for p in pe.momentum) + ")\\,dx$.\n")
    if pm.bernoulli is not None:
        w(f"$$ B = {_tex(pm.bernoulli)} $$\n")
    w(f"**Meaning:** {pm.text}\n")
    return "\n".join(out)
