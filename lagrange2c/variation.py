"""Stage 2: Euler-Lagrange equations of the discrete Lagrangian, lowered to loop passes.

With L = sum_i Lambda_i(rho_i, v_i, r_i) and rho_i = sum_j S(i, j), the chain rule
gives (seed eq. 18, 24, 27)

    dL/dr_k = sum_i dLambda_i/drho_i * drho_i/dr_k + dLambda_k/dr_k|explicit,
    drho_i/dr_k = delta_ik sum_j dS(i,j)/dr_i + sum_j delta_jk dS(i,j)/dr_j,

so the force on k gathers dLambda_k/drho_k dS(k,j)/dr_k + dLambda_j/drho_j dS(j,k)/dr_k
over its neighbours j.  Every derivative here is taken by SymPy on the spec's own
expressions; nothing below knows the SPH force formula.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from . import symbols as S
from .equations import Array, Assignment, Equations, Pass
from .errors import NotSupportedError
from .kernels import pieces
from .recipe import (RINV, DiscreteLagrangian, PairDistance, R, discretise, particle,
                     particle_substitution, separation)


@dataclass(frozen=True)
class Derivation:
    """The intermediate results, kept for ``lagrange2c derive`` and for checks."""

    discrete: DiscreteLagrangian
    momentum: tuple[sp.Expr, ...]  # dLambda_i/dv_i
    dlagr_drho: sp.Expr  # dLambda_i/drho_i
    explicit_force: tuple[sp.Expr, ...]  # dLambda_i/dr_i at fixed rho_i
    grad_own: tuple[sp.Expr, ...]  # dS(i,j)/dr_i, pair form
    grad_other: tuple[sp.Expr, ...]  # dS(j,i)/dr_i, pair form
    equations: Equations


def to_pair_form(expr, dimension):
    """Write an i/j expression in pair variables: |r_i - r_j| -> r, x_i - x_j -> dx, 1/r -> rinv."""
    expr = expr.replace(lambda e: isinstance(e, PairDistance), lambda e: R)
    shift = {particle(a, "i"): particle(a, "j") + separation(a) for a in S.axes(dimension)}
    expr = expr.xreplace(shift)
    expr = expr.replace(lambda e: e.is_Pow and e.base == R and e.exp.is_negative,
                        lambda e: RINV ** (-e.exp))
    leftover = {particle(a, s) for a in S.axes(dimension) for s in "ij"} & expr.free_symbols
    if leftover:  # a pair term that depends on absolute position, not on r_i - r_j
        raise NotSupportedError(f"pair term depends on absolute position: {expr}")
    return expr


def _check_kinetic(spec, lagr_i):
    """Issue-2 scope: the velocity dependence must be exactly m_i |v_i|^2 / 2."""
    axes = S.axes(spec.dimension)
    at_rest = lagr_i.subs({particle("v" + a, "i"): 0 for a in axes})
    kinetic = sp.simplify(lagr_i - at_rest)
    expected = particle("m", "i") * sum(particle("v" + a, "i") ** 2 for a in axes) / 2
    extra = sp.simplify(kinetic - expected)
    if extra != 0:
        continuum = sp.simplify(extra * particle("rho", "i") / particle("m", "i"))
        raise NotSupportedError(
            f"velocity-dependent term '{continuum}' is not supported yet: the kinetic part "
            "must be exactly rho*v2/2", file=spec.source, key="[lagrangian] density")
    return at_rest


def _arrays(spec, has_u):
    axes = S.axes(spec.dimension)
    arrays = [Array(a, "input", f"position, {a} component") for a in axes]
    arrays += [Array("v" + a, "input", f"velocity, {a} component") for a in axes]
    arrays += [Array("m", "input", "particle mass"),
               Array("h", "input", "smoothing length")]
    arrays += [Array(f, "input", "per-particle field (spec [particles])") for f in spec.fields]
    arrays += [Array("rho", "output", "density, sum_j m_j W(r_ij, h_i)"),
               Array("drho_dt", "output", "density rate, sum_j m_j v_ij . grad_i W(r_ij, h_i)")]
    arrays += [Array("a" + a, "output", f"acceleration, {a} component") for a in axes]
    if has_u:
        arrays += [Array("pressure", "output", "pressure rho^2 du/drho"),
                   Array("du_dt", "output", "specific internal energy rate du/drho drho/dt")]
    arrays += [Array("energy", "output", "energy of the particle, p.v - Lambda_i "
                                         "(sums to the conserved Hamiltonian)"),
               Array("dL_drho", "work", "dLambda_i/drho_i, the pressure-like factor")]
    return tuple(arrays)


def derive(spec, fold_parameters=True) -> Derivation:
    if spec.smoothing.mode != "fixed":
        raise NotSupportedError(f"smoothing mode {spec.smoothing.mode!r} is not supported yet",
                                file=spec.source, key="[smoothing] mode")
    disc = discretise(spec, fold_parameters=fold_parameters)
    d = spec.dimension
    axes = S.axes(d)
    lagr_i = disc.particle_lagrangian
    _check_kinetic(spec, lagr_i)
    rho_i, m_i = particle("rho", "i"), particle("m", "i")
    vel_i = [particle("v" + a, "i") for a in axes]
    pos_i = [particle(a, "i") for a in axes]

    momentum = tuple(sp.diff(lagr_i, v) for v in vel_i)
    dlagr_drho = sp.simplify(sp.diff(lagr_i, rho_i))
    explicit = tuple(sp.simplify(sp.diff(lagr_i, x)) for x in pos_i)

    s_ij = disc.density_summand
    s_ji = disc.swap(s_ij)
    grad_own = tuple(to_pair_form(sp.diff(s_ij, x), d) for x in pos_i)
    grad_other = tuple(to_pair_form(sp.diff(s_ji, x), d) for x in pos_i)
    grad_at_j = tuple(to_pair_form(sp.diff(s_ij, particle(a, "j")), d) for a in axes)

    A_i, A_j = particle("dL_drho", "i"), particle("dL_drho", "j")
    rho_sum, drho_sum = sp.Symbol("rho_sum", real=True), sp.Symbol("drho_dt_sum", real=True)
    drho_summand = sp.collect(sp.factor_terms(sum(
        g_own * particle("v" + a, "i") + g_j * particle("v" + a, "j")
        for a, g_own, g_j in zip(axes, grad_own, grad_at_j))), [separation(a) for a in axes])
    density_pass = Pass(
        name="density_pass",
        doc="rho_i = sum_j S(i,j) and drho_i/dt = sum_j dS(i,j)/dr_i.v_i + dS(i,j)/dr_j.v_j",
        neighbours="gather",
        sums=(Assignment(rho_sum, to_pair_form(s_ij, d)), Assignment(drho_sum, drho_summand)),
        after=(Assignment(rho_i, rho_sum), Assignment(particle("drho_dt", "i"), drho_sum)))

    u = spec.definition("u", fold_parameters=fold_parameters)
    particle_after = [Assignment(A_i, dlagr_drho)]
    if u is not None:
        u_i = u.xreplace(particle_substitution(spec, "i"))
        du_drho = sp.simplify(sp.diff(u_i, rho_i))
        particle_after += [
            Assignment(particle("pressure", "i"), sp.simplify(rho_i**2 * du_drho)),
            Assignment(particle("du_dt", "i"), du_drho * particle("drho_dt", "i"))]
    energy = sum(p * v for p, v in zip(momentum, vel_i)) - lagr_i
    particle_after.append(Assignment(particle("energy", "i"), sp.simplify(energy)))
    particle_pass = Pass(name="particle_pass",
                         doc="per-particle factors of the Euler-Lagrange equations",
                         neighbours=None, after=tuple(particle_after))

    force_sums, force_after = [], []
    for a, g_own, g_other, f_explicit in zip(axes, grad_own, grad_other, explicit):
        acc = sp.Symbol(f"force_{a}_sum", real=True)
        force_sums.append(Assignment(acc, A_i * g_own + A_j * g_other))
        force_after.append(Assignment(particle("a" + a, "i"), (acc + f_explicit) / m_i))
    force_pass = Pass(
        name="force_pass",
        doc="m_i a_i = dL/dr_i = sum_j [dLambda_i/drho_i dS(i,j)/dr_i "
            "+ dLambda_j/drho_j dS(j,i)/dr_i] + dLambda_i/dr_i",
        neighbours="symmetric", skip_self=True,
        sums=tuple(force_sums), after=tuple(force_after))

    box = spec.box
    eqs = Equations(
        name=spec.name, dimension=d, arrays=_arrays(spec, u is not None),
        passes=(density_pass, particle_pass, force_pass),
        kernel_pieces=tuple(pieces(spec.kernel)), kernel_support=spec.kernel.support,
        periodic=box.periodic if box else (False,) * d,
        box_lower=box.lower if box else (), box_size=box.size if box else (),
        info=(("spec", spec.source), ("spec_sha256", spec.source_sha256),
              ("kernel", spec.kernel.description)))
    return Derivation(discrete=disc, momentum=momentum, dlagr_drho=dlagr_drho,
                      explicit_force=explicit, grad_own=grad_own, grad_other=grad_other,
                      equations=eqs)
