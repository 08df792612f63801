"""The derivation of seed section 5 ("Beyond Monaghan") as Markdown with LaTeX.

Every displayed result is computed by :mod:`lagrange2c.studies.beyond` with SymPy when
``markdown()`` runs; the prose states what each one means.
``python -m lagrange2c.studies.beyond_doc`` prints it; ``--update docs/beyond_monaghan.md``
rewrites the derivation part of that page and keeps its measurements (which
``python -m lagrange2c.studies.beyond --compare`` writes).
"""

from __future__ import annotations

from pathlib import Path

import sympy as sp

from lagrange2c.fileio import write_text
from lagrange2c.studies import beyond as B


def _tex(e):
    return sp.latex(e)


def _eq(lhs, rhs=0):
    return f"$$ {lhs} = {_tex(rhs) if not isinstance(rhs, str) else rhs} $$"


def markdown() -> str:
    fe = B.field_equations(3)
    pe1 = B.particle_equation(1)
    pe2 = B.particle_equation(2)
    be1, be2, be3 = (B.bateman_equations(d) for d in (1, 2, 3))
    L, _, _, _ = B.lagrangian_particle_form(2)
    out = []
    w = out.append
    w("# Beyond Monaghan: the velocity field and its multiplier (seed section 5)\n")
    w("All results below are computed by `lagrange2c.studies.beyond` with SymPy when this page is "
      "generated (`python -m lagrange2c.studies.beyond_doc`); the checks quoted as *True* are "
      "evaluated, not asserted.\n")
    w(spec_format())
    w("## The Lagrangian\n")
    w("The seed (eq. 29) adds a Eulerian velocity field $v(x,t)$ and a multiplier "
      "$\\lambda(x,t)$, with $\\rho$ the particle interpolant (eq. 16) "
      "$\\rho(x)=\\sum_i \\nu_i W\\!\\left(\\frac{x-r_i}{h}\\right)$:\n")
    w("$$ \\mathcal{L} = -\\epsilon(\\rho)\\rho + \\lambda\\rho\\,\\partial_x v + \\frac{\\rho v^2}{2}"
      " + \\frac{\\lambda}{h}\\sum_i \\left(v(x)-\\dot r_i\\right) W'\\!\\left(\\frac{x-r_i}{h}"
      "\\right)\\nu_i . $$\n")
    w("With two explicit particles SymPy writes it as\n")
    w(f"$$ {_tex(L)} $$\n")
    w("Eqs. 17 and 19 are reproduced by differentiating the interpolant "
      f"(residuals: {_tex(fe.eq17_residual)}, {_tex(fe.eq19_residual)}), so "
      "$\\frac{\\lambda}{h}\\sum_i (v-\\dot r_i)W'\\nu_i = \\lambda(v\\,\\rho_x + \\rho_t)$ and the "
      "multiplier terms add up to $\\lambda\\left(\\rho_t + (\\rho v)_x\\right)$ "
      "(since $\\lambda\\rho v_x + \\lambda v\\rho_x = \\lambda(\\rho v)_x$). The particle form and "
      "the continuum form $-\\epsilon\\rho+\\rho v^2/2+\\lambda(\\rho_t+(\\rho v)_x)$ with "
      f"$\\rho$ = eq. 16 are identical: **{fe.lagrangians_agree}** (3 particles).\n")

    w("## δv: the velocity is the gradient of the multiplier\n")
    w("`euler_equations` in $v(x,t)$, particle form (3 particles):\n")
    w(_eq(_tex(fe.dv_particle)))
    w("\ncontinuum form, simplified:\n")
    w(_eq(_tex(fe.dv_simplified)))
    w("\n(both forms agree once $\\rho$ is the interpolant: "
      f"**{fe.forms_agree}**). **Meaning:** $v = \\partial_x\\lambda$ wherever $\\rho>0$; the "
      "multiplier is the velocity potential. Where $\\rho = 0$ (outside the particles' "
      "kernels) $v$ is undetermined.\n")

    w("## δλ: continuity\n")
    w("`euler_equations` in $\\lambda(x,t)$, particle form:\n")
    w(_eq(_tex(fe.dlam_particle)))
    w("\ncontinuum form:\n")
    w(_eq(_tex(fe.dlam_simplified)))
    w("\n**Meaning:** $\\partial_t\\rho+\\partial_x(\\rho v)=0$, mass conservation carried by the "
      "field $v$. With eq. 19, $\\rho_t = -\\partial_x \\sum_j \\nu_j\\dot r_j W_j$, so the "
      "particle form is exactly (checked: "
      f"**{fe.dlam_is_flux_divergence}**)\n")
    w("$$ \\partial_x\\Big(\\rho(x)\\,v(x) - \\sum_j \\nu_j\\,\\dot r_j\\,W\\!\\left(\\tfrac{x-r_j}{h}"
      "\\right)\\Big) = 0 , $$\n")
    w("i.e. (the constant vanishing where $\\rho=0$) "
      "$v(x) = \\sum_j \\nu_j \\dot r_j W_j(x) / \\sum_j \\nu_j W_j(x)$: the Eulerian velocity is "
      "the kernel-weighted (Shepard) average of the particle velocities. This is where the "
      "relation between the two velocities comes from: $\\dot r_i = v(r_i)$ satisfies it up "
      "to the kernel smoothing, $O(h^2)$ for smooth flow. It is not exact for finitely many "
      "particles (a continuum of conditions on $N$ velocities): the discrete scheme below "
      "imposes it by collocation, $\\dot r_i = v_i$. In 2D/3D δλ fixes only "
      "$\\nabla\\cdot(\\rho v - \\sum_j\\nu_j\\dot{\\mathbf r}_j W_j) = 0$.\n")

    w("## δrᵢ: the particle equation\n")
    w("Vary $r_i$ in $\\int\\mathcal{L}\\,dx$. Write $K(x-r_i)=W((x-r_i)/h)$ and "
      "$\\rho=\\nu_i K+R$ with $R$ the other particles; $r_i$ enters through $K$ (eq. 15: "
      "$\\partial_{r_i}K=-\\partial_x K$) and $\\dot r_i$ through the multiplier term "
      "$\\lambda\\nu_i(v-\\dot r_i)\\partial_xK$. The canonical momentum after integrating by "
      "parts is\n")
    w(_eq("p_i = \\frac{\\partial L}{\\partial \\dot r_i}",
          "\\int K(x-r_i)\\," + _tex(pe1.momentum[0]) + "\\,dx"))
    w("\n(the particle momentum is the kernel-smoothed potential gradient). The integrand of "
      "$\\frac{d}{dt}\\frac{\\partial L}{\\partial \\dot r_i}-\\frac{\\partial L}{\\partial r_i}$, "
      "written around the particle ($K=K(x)$) in terms of the total density, is\n")
    w(f"$$ {_tex(pe1.pointwise[0])} $$\n")
    w("(the $\\dot r_i\\,\\lambda\\,\\partial_x^2K$ terms of $\\partial L/\\partial r_i$ and of "
      "$dp_i/dt$ have cancelled). Integrating by parts until no derivative acts on $K$ "
      "(`weak_form`) and simplifying gives $\\int K(x-r_i)\\,G\\,dx = 0$ with\n")
    w(_eq("G", pe1.smoothed[0]))
    w("\nwhich SymPy confirms equals $\\nu_i\\,\\partial_x B$ with the Bernoulli function "
      f"(**{pe1.matches_grad_bernoulli}**)\n")
    w(_eq("B", pe1.bernoulli))
    w("\n($w = d(\\rho\\epsilon)/d\\rho$, the enthalpy). The same $G$ comes from Bateman's "
      f"form of the Lagrangian (**{pe1.bateman_agrees}**). So the particle equation is\n")
    w("$$ \\int W\\!\\left(\\frac{x-r_i}{h}\\right)\\,\\partial_x\\!\\left[\\lambda_t + v\\lambda_x"
      " - \\frac{v^2}{2} + w(\\rho)\\right] dx = 0 "
      "\\quad\\Longleftrightarrow\\quad \\int W\\!\\left(\\frac{x-r_i}{h}\\right)"
      "\\left[\\partial_t v + v\\,\\partial_x v + \\frac{\\partial_x P}{\\rho}\\right] dx = 0 $$\n")
    w("(the second form with $v=\\lambda_x$ from δv; $\\partial_x w = \\partial_x P/\\rho$). "
      "**Meaning:** the Euler equation — the energy term gives the pressure force "
      "$-\\partial_xP/\\rho$, the λ-terms the Eulerian acceleration $v_t+vv_x$ — holds in the "
      "kernel-smoothed (convolved) sense around every particle. What it does *not* contain: "
      f"no $\\ddot r_i$ (**{pe1.rddot_free}**) and no $\\dot r_i$ (**{pe1.rdot_free}**). The "
      "Lagrangian is linear in $\\dot r_i$ with a momentum that is a gradient, so the "
      "gyroscopic terms cancel and the particle equation is not an equation of motion for "
      "$r_i$ at all: it is one smoothed projection of the Bernoulli equation "
      "$\\partial_x B = 0$ ($B$ = a function of $t$ only, which the gauge "
      "$\\lambda\\to\\lambda+f(t)$ sets to 0). The particle velocity constraint "
      "$\\dot r_i = v(r_i)$ comes from δλ (above), not from δrᵢ.\n")
    w("In 2D the same computation gives, per component $a$, "
      f"$G_a = \\nu_i\\partial_a B$ (**{pe2.matches_grad_bernoulli}**, no $\\dot r_i$: "
      f"**{pe2.rdot_free}**, Bateman form agrees: **{pe2.bateman_agrees}**).\n")

    w("## Bateman form and the 2D/3D equations\n")
    w("Up to total derivatives, $\\lambda(\\rho_t+\\nabla\\cdot(\\rho v)) \\simeq "
      "-\\rho(\\lambda_t + v\\cdot\\nabla\\lambda)$, so\n")
    w("$$ \\mathcal{L} \\simeq -\\rho\\left(\\lambda_t + \\mathbf v\\cdot\\nabla\\lambda - "
      "\\frac{|\\mathbf v|^2}{2} + \\epsilon(\\rho)\\right), $$\n")
    w("Bateman's potential-flow Lagrangian: the Euler–Lagrange expressions of the difference "
      f"vanish identically in 1D/2D/3D ({_tex(be1.total_derivative_el)}, "
      f"{_tex(be2.total_derivative_el)}, {_tex(be3.total_derivative_el)}). With $\\rho$ a "
      "field, in 2D:\n")
    for k, e in enumerate(be2.dv):
        w(_eq(f"\\delta v_{'xy'[k]}:\\; {_tex(e)}"))
    w(_eq(f"\\delta\\lambda:\\; {_tex(be2.dlam)}"))
    w(_eq(f"\\delta\\rho:\\; {_tex(be2.drho)}"))
    w("\nOn shell ($\\mathbf v=\\nabla\\lambda$): continuity "
      f"${_tex(be2.continuity_on_shell)} = 0$ and Bernoulli "
      f"${_tex(-be2.bernoulli_on_shell)} = 0$, i.e.\n")
    w("$$ \\mathbf v = \\nabla\\lambda,\\qquad \\rho_t+\\nabla\\cdot(\\rho\\nabla\\lambda)=0,\\qquad "
      "\\lambda_t + \\tfrac12|\\nabla\\lambda|^2 + w(\\rho) = 0 . $$\n")
    w("The vorticity of $\\nabla\\lambda$ is identically zero "
      f"(2D: {_tex(be2.vorticity_on_shell)}, 3D: {_tex(be3.vorticity_on_shell)}), and the "
      "gradient of Bernoulli is the Euler equation "
      "$\\mathbf v_t + (\\mathbf v\\cdot\\nabla)\\mathbf v + \\nabla w = 0$ (residual "
      f"{_tex(be2.euler_from_bernoulli)} in 2D, {_tex(be3.euler_from_bernoulli)} in 3D). "
      "(With $\\rho$ the particle interpolant instead of a field, δρ is replaced by δrᵢ: the "
      "Bernoulli gradient smoothed over each kernel, as above.)\n")

    w("## The particle discretisation\n")
    w("Per-particle potential $\\lambda_i$; $\\rho_i = \\sum_j m_j W_{ij}$ (eq. 16); "
      "$v_i = \\sum_j \\frac{m_j}{\\rho_j}(\\lambda_j-\\lambda_i)\\partial_{x_i}W_{ij} \\big/ "
      "\\sum_j \\frac{m_j}{\\rho_j}(x_j-x_i)\\partial_{x_i}W_{ij}$ (δv; normalised so a linear "
      "$\\lambda$ is differentiated exactly); $\\dot x_i = v_i$ (δλ by collocation); "
      "$\\dot\\lambda_i = \\lambda_t + v_i\\lambda_x = v_i^2/2 - w(\\rho_i)$ (Bernoulli along the "
      "particle, $w(\\rho_{ref})$ subtracted as a gauge). It is built as loop passes "
      "(`lagrange2c.studies.beyond.potential_flow_equations`) and goes through the same "
      "optimise → emit → build as every model. Linearised, "
      "$\\delta\\rho_i = -\\rho_0 (D\\xi)_i$ and $\\dot\\xi = D\\lambda$ with the same "
      "antisymmetric lattice operator $D$, so $\\ddot\\lambda = c^2 D^2\\lambda$: stable, "
      "dispersion $\\omega = c\\,|d(k)|$.\n")

    w("## Limits\n")
    w("* **Irrotational only.** $\\mathbf v=\\nabla\\lambda$ has no vorticity, and Kelvin's "
      "theorem keeps it so: no Gresho vortex, no Kelvin–Helmholtz roll-up, no shear layers, "
      "no rotating flows (a rigid rotation needs $\\nabla\\times\\mathbf v\\ne0$). Circulation "
      "needs Clebsch potentials ($\\mathbf v=\\nabla\\lambda+\\alpha\\nabla\\beta$) or the "
      "Lagrangian (Monaghan) formulation, where particle labels carry it.\n"
      "* **Barotropic only.** $\\epsilon(\\rho)$ with no entropy: no contact discontinuities "
      "with an entropy jump (Sod's initial data cannot even be set up; we run Sod's densities "
      "with $P=\\rho^{1.4}$ on both sides). With an entropy field Bateman's form needs "
      "a Clebsch term, otherwise $\\nabla w\\neq\\nabla P/\\rho$.\n"
      "* **No shocks.** The formulation has no dissipation: $\\dot x_i = \\nabla\\lambda$ "
      "makes particles follow characteristics, which cross where a shock forms; the "
      "kernel-smoothed Bernoulli equation has no mechanism to stop them. Even with "
      "viscosity added, the potential form conserves $v$ (the weak form of "
      "$v_t + (v^2/2 + w)_x = 0$) rather than momentum $\\rho v$, so its shocks have the "
      "wrong jump conditions.\n"
      "* **Multivalued potentials.** $\\lambda$ must be single-valued on the particles; "
      "flows around obstacles with circulation are out of reach.\n"
      "* **The particle equation is a constraint, not dynamics.** δrᵢ contains neither "
      "$\\ddot r_i$ nor $\\dot r_i$; the particle velocities come from δλ only up to kernel "
      "smoothing, and the collocation $\\dot r_i=v_i$ is an extra modelling choice (it does "
      "not follow exactly from the variation for finite $N$).\n")
    return "\n".join(out)


def spec_format() -> str:
    """The section that documents the [continuum] spec, with the seed's spec quoted."""
    example = B.SEED_SPEC.read_text().strip()
    return "\n".join([
        "## The spec: fields besides the particles (`[continuum]`)\n",
        "The Lagrangian of eq. 29 is not hard-coded: it is the spec "
        "`examples/beyond_monaghan.toml`, and δv, δλ and δrᵢ below are derived from its text "
        "by the same code as for any continuum spec (`lagrange2c.continuum.spec` parses it, "
        "`lagrange2c.continuum.variation` varies it, `lagrange2c.continuum.meaning` recognises what "
        "each equation means). `lagrange2c derive examples/beyond_monaghan.toml` (or "
        "`lagrange2c derive --beyond`) prints the three equations, simplified, with their "
        "meanings.\n",
        "```toml", example, "```\n",
        "* `name`, `dimension` (1, 2 or 3) and an optional `[parameters]` table of numbers, "
        "as in a particle spec. A `[continuum]` spec has no `[lagrangian]` or `[kernel]`: it "
        "is derived, not compiled (`emit` refuses it).",
        "* `[continuum] fields`: the fields to vary (at least one), each a function of "
        "$(x, \\dots, t)$. λ is spelled `lamda`, SymPy's spelling, which it prints as "
        "$\\lambda$ (`lambda` is a Python keyword).",
        "* `[continuum] lagrangian_density`: the density, in the fields, `rho` (the particle "
        "interpolant, eq. 16: not varied itself; its derivatives follow from the particles), "
        "the coordinates `x` (`y`, `z`) and `t`, the smoothing length `h`, parameters, "
        "definitions, `pi`, `E`, and the functions of every formula (`sqrt`, `exp`, "
        "`Piecewise` ...) plus `diff(expr, var, ...)` (var a coordinate or `t`), "
        "`epsilon(rho)` (an unspecified internal energy per mass) and `sum_particles(f)` = "
        "$\\sum_i f_i$, with `r`, `rdot`, `nu` the position, velocity and mass of particle "
        "$i$ and `W(q)`, `Wprime(q)` the kernel and its derivative at `q = (x - r)/h`. A sum "
        "must be linear in `nu` and in `W`, `Wprime`, with `rdot` multiplying only `Wprime`: "
        "then it is $a\\rho + h b\\,\\partial_x\\rho - h c\\,\\partial_t\\rho$ by "
        "eqs. 16, 17 and 19. Sums are 1D only; in 2D/3D the coupling is written with "
        "`diff(rho, t)`, `diff(rho, x)` ... (`lagrange2c.studies.beyond.seed_spec(2)` does so).",
        "* `[continuum.definitions]` (optional): `name = \"formula\"`, each usable in the "
        "later ones and in the density, e.g. an equation of state "
        "`u = \"K*rho**(gamma - 1)/(gamma - 1)\"` used as `-u*rho`.\n",
        "The formulas go through the whitelist parser (no `eval`). What is derived: for each "
        "field the Euler–Lagrange equation (`euler_equations` in $x, \\dots, t$) of the "
        "continuum form (the sums through ρ), and in 1D also of the density written out for "
        "explicit particles, which must agree; for a particle the variation of $r_i$ with "
        "$\\rho = \\nu_i K(x-r_i) + R$, integrated by parts to "
        "$\\int K(x-r_i)\\,G\\,dx = 0$. Meanings are recognised by structure, each a "
        "checked SymPy identity: continuity ($\\rho_t + \\nabla\\cdot(\\rho u) = 0$), an "
        "algebraic constraint (a potential flow when it reads $v = \\partial_x\\lambda$), "
        "the kernel-smoothed Euler equation (on shell, $G = \\nu_i\\nabla(\\phi_t + "
        "|\\nabla\\phi|^2/2 + w)$); anything else is reported as *not recognised*. Bad input "
        "is one line naming the file, the key and the expression, e.g. `c.toml: [continuum] "
        "lagrangian_density: diff(v(x, t), K): 'K' is not a variable; differentiate with "
        "respect to x, t` (a `SpecError`; exit code 2 from the CLI).\n"])


def update(path="docs/beyond_monaghan.md"):
    """Rewrite the derivation part of the page; keep the measurements from --compare."""
    path = Path(path)
    old = path.read_text() if path.exists() else ""
    cut = old.find("\n## Measurements")
    write_text(path, markdown() + "\n" + (old[cut:] if cut >= 0 else ""))
    return path


def main(argv=None):
    import argparse

    ap = argparse.ArgumentParser(prog="python -m lagrange2c.studies.beyond_doc", description=__doc__)
    ap.add_argument("--update", metavar="PAGE", help="rewrite PAGE's derivation, keep the rest")
    args = ap.parse_args(argv)
    if args.update:
        print(update(args.update))
    else:
        print(markdown())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
