"""Stage 2: Euler-Lagrange equations of the discrete Lagrangian, lowered to loop passes.

With L = sum_i Lambda_i(rho_i, v_i, r_i) - sum_{i<j} V(r_ij) and rho_i = sum_j S(i, j),
the chain rule gives (seed eq. 18, 24, 27)

    dL/dr_k = sum_i dLambda_i/drho_i * drho_i/dr_k + dLambda_k/dr_k|explicit - dV/dr_k,
    drho_i/dr_k = [delta_ik sum_j dS(i,j)/dr_i + sum_j delta_jk dS(i,j)/dr_j] / Omega_i,

where Omega_i = 1 unless h_i is tied to rho_i by a constraint; then Omega_i comes
from differentiating the constraint implicitly.  The Euler-Lagrange equation
d/dt dL/dv_k = dL/dr_k is solved for a_k with the mass matrix d2 Lambda_k/dv_k^2.
Every derivative here is taken by SymPy on the spec's own expressions; nothing
below knows the SPH force formula or the grad-h term.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import sympy as sp

from lagrange2c import budget
from lagrange2c.derive.dissipation import (
    dissipation_pass,
    gradient_arrays,
    gradient_pass,
    switch_pass,
    switch_rate,
)
from lagrange2c.derive.recipe import DiscreteLagrangian, discretise, particle_substitution
from lagrange2c.errors import NotSupportedError, SpecError
from lagrange2c.front.kernels import pieces
from lagrange2c.ir import symbols as S
from lagrange2c.ir.equations import Array, Assignment, Equations, Iteration, Pass
from lagrange2c.ir.pairs import RINV, PairDistance, R, particle, self_term, separation, swap_particles


@dataclass(frozen=True)
class Derivation:
    """The intermediate results, kept for ``lagrange2c derive`` and for checks."""

    discrete: DiscreteLagrangian
    momentum: tuple[sp.Expr, ...]  # dLambda_i/dv_i
    mass_matrix: sp.Matrix  # d2 Lambda_i / dv_i dv_i
    dlagr_drho: sp.Expr  # dLambda_i/drho_i
    explicit_force: tuple[sp.Expr, ...]  # dLambda_i/dr_i at fixed rho_i
    grad_own: tuple[sp.Expr, ...]  # dS(i,j)/dr_i, pair form
    grad_other: tuple[sp.Expr, ...]  # dS(j,i)/dr_i, pair form
    omega: sp.Expr  # d(constraint)/drho_i: 1 for fixed h
    h_constraint: sp.Expr | None  # h_i as a function of rho_i (adaptive h)
    equations: Equations


class _GatheredDensity(sp.Function):
    """sum_j S(i, j) as a function of h_i; its h-derivative is the symbol DRHO_DH."""

    nargs = 1

    def fdiff(self, argindex=1):
        return DRHO_DH


DRHO_DH = sp.Symbol("drho_dh_i", real=True)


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


def _mass_matrix(spec, momentum, vel):
    """d2 Lambda/dv dv, with a clear error where it is singular."""
    M = sp.Matrix([[sp.diff(p, v) for v in vel] for p in momentum])
    det = sp.simplify(M.det())
    if det == 0:
        raise NotSupportedError(
            "the mass matrix d2L/dv2 of this Lagrangian is singular (a velocity-free or "
            "linear-in-velocity density cannot be solved for accelerations)",
            file=spec.source, key="[lagrangian] density")
    return M


def _arrays(spec, has_u, momentum_differs, adaptive):
    axes = S.axes(spec.dimension)
    arrays = [Array(a, "input", f"position, {a} component") for a in axes]
    arrays += [Array("v" + a, "input", f"velocity, {a} component") for a in axes]
    arrays += [Array("m", "input", "particle mass")]
    arrays += [Array("h", "inout", "smoothing length: initial guess in, converged value out")
               if adaptive else Array("h", "input", "smoothing length")]
    arrays += [Array(f, "input", "per-particle field (spec [particles])") for f in spec.fields]
    arrays += [Array("rho", "output", "density, sum_j m_j W(r_ij, h_i)"),
               Array("drho_dt", "output", "density rate drho_i/dt")]
    if adaptive:
        arrays.append(Array("omega", "output", "grad-h factor d(rho_i - sum_j S_ij)/drho_i"))
    arrays += [Array("a" + a, "output", f"acceleration, {a} component") for a in axes]
    if has_u:
        arrays += [Array("pressure", "output", "pressure rho^2 du/drho"),
                   Array("du_dt", "output", "specific internal energy rate du/drho drho/dt")]
    if momentum_differs:
        arrays += [Array("p" + a, "output", f"canonical momentum dL/dv_{a}") for a in axes]
    if spec.energy_output:
        arrays.append(Array("energy", "output", "energy of the particle, p.v - Lambda_i "
                                                "(sums, with any pair energies, to the Hamiltonian)"))
    arrays.append(Array("dL_drho", "work", "dL/drho_i including 1/Omega_i"))
    sim = spec.simulation
    if sim is not None:
        diss = sim.dissipation
        if sim.walls:
            arrays.insert(2 * len(axes) + 2, Array("fixed", "input",
                                                   "1 for a frozen wall particle, else 0"))
        if diss is not None and diss.switch_alpha_min is not None:
            arrays.insert(2 * len(axes) + 2, Array("alpha", "inout", "viscosity switch alpha"))
            arrays.append(Array("dalpha_dt", "output", "Morris-Monaghan switch rate"))
        arrays += [Array("sound_speed", "output", "adiabatic sound speed sqrt(dP/drho)"),
                   Array("u", "output", "specific internal energy")]
        if diss is not None:
            arrays += [Array(f"viscosity_force_{a}", "work", "artificial viscosity force")
                       for a in axes]
            arrays += [Array("heating", "work", "dissipative heating rate per unit mass"),
                       Array("vsig_max", "output", "largest pair signal speed")]
            arrays += list(gradient_arrays(spec, diss))
        if sim.heat_field is not None:
            arrays.append(Array(f"d{sim.heat_field}_dt", "output",
                                f"rate of {sim.heat_field} from dissipative heating"))
    for pot in spec.pair_potentials:
        arrays += [Array(f"{pot.name}_force_{a}", "work", f"force of pair potential {pot.name}")
                   for a in axes]
        if spec.energy_output:
            arrays.append(Array(f"{pot.name}_energy", "output",
                                f"half the pair potential energy {pot.name} of the particle's pairs"))
    return tuple(arrays)


def _density_pass(spec, disc, grad_own, grad_at_j, constrained_h):
    """The density pass; with adaptive h, a per-particle solve for h_i and Omega_i."""
    d = spec.dimension
    axes = S.axes(d)
    rho_i, h_i, m_i = particle("rho", "i"), particle("h", "i"), particle("m", "i")
    s_ij = disc.density_summand
    rho_sum = sp.Symbol("rho_sum", real=True)
    drho_dt_sum = sp.Symbol("drho_dt_sum", real=True)
    drho_summand = sp.collect(sp.factor_terms(sum(
        g_own * particle("v" + a, "i") + g_j * particle("v" + a, "j")
        for a, g_own, g_j in zip(axes, grad_own, grad_at_j))), [separation(a) for a in axes])
    sums = [Assignment(rho_sum, to_pair_form(s_ij, d)), Assignment(drho_dt_sum, drho_summand)]
    if spec.smoothing.mode == "fixed":
        return Pass(
            name="density_pass",
            doc="rho_i = sum_j S(i,j) and drho_i/dt = sum_j dS(i,j)/dr_i.v_i + dS(i,j)/dr_j.v_j",
            neighbours="gather", sums=tuple(sums),
            after=(Assignment(rho_i, rho_sum), Assignment(particle("drho_dt", "i"), drho_dt_sum))
        ), sp.Integer(1), None

    # h_i = eta (m_i w_i/rho_i)^(1/d), solved together with rho_i = sum_j S(i, j; h_i)
    # (w = 1 unless the interpolant is weighted: then m_i w_i / rho_i is still a volume)
    w_i = spec.expanded_weight().xreplace(particle_substitution(spec, "i"))
    constraint = spec.smoothing.eta * (m_i * w_i / rho_i) ** sp.Rational(1, d)
    solutions = [s for s in sp.solve(sp.Eq(h_i, constraint), rho_i) if s.is_positive is not False]
    if len(solutions) != 1:
        raise NotSupportedError("cannot invert the smoothing-length constraint for rho",
                                key="[smoothing]")
    rho_of_h = solutions[0]
    drho_dh_sum = sp.Symbol("drho_dh_sum", real=True)
    sums.insert(1, Assignment(drho_dh_sum, to_pair_form(sp.diff(s_ij, h_i), d)))
    # residual in h: (gathered density) - (density the constraint asks for); < 0 below the root
    residual = _GatheredDensity(h_i) - rho_of_h
    slope = sp.diff(residual, h_i)
    # implicit differentiation of G(rho) = rho - sum_j S(i, j; h(rho)) gives Omega_i
    omega = sp.diff(rho_i - _GatheredDensity(constraint), rho_i) if constrained_h else sp.Integer(1)
    to_symbols = {_GatheredDensity(h_i): rho_i}
    F, dF = sp.Symbol("h_residual", real=True), sp.Symbol("h_slope", real=True)
    omega_i = particle("omega", "i")
    iteration = Iteration(
        unknown=h_i, tolerance=spec.smoothing.tolerance,
        inside=(Assignment(rho_i, rho_sum), Assignment(DRHO_DH, drho_dh_sum),
                Assignment(F, residual.xreplace(to_symbols)), Assignment(dF, slope.xreplace(to_symbols))),
        residual=F, slope=dF)
    after = (Assignment(omega_i, omega),
             Assignment(particle("drho_dt", "i"), drho_dt_sum / omega_i))
    return Pass(
        name="density_pass",
        doc=f"solve h_i = {constraint} with rho_i = sum_j S(i,j; h_i) (safeguarded Newton); "
            "Omega_i and drho_i/dt = sum_j [dS(i,j)/dr_i.v_i + dS(i,j)/dr_j.v_j] / Omega_i",
        neighbours="gather", sums=tuple(sums), iterate=iteration, after=after
    ), omega, constraint


def _pair_potential_pass(spec, pot):
    """Forces and energies of one pair potential: -d/dr_i of the symmetrised V."""
    d = spec.dimension
    axes = S.axes(d)
    values = spec.parameter_values()
    distance = PairDistance(*[particle(a, "i") - particle(a, "j") for a in axes])
    V = pot.potential.subs(values).xreplace({R: distance})
    V_sym = (V + swap_particles(V)) / 2
    sums, after = [], []
    for a in axes:
        acc = sp.Symbol(f"{pot.name}_force_{a}_sum", real=True)
        sums.append(Assignment(acc, to_pair_form(-sp.diff(V_sym, particle(a, "i")), d)))
        after.append(Assignment(particle(f"{pot.name}_force_{a}", "i"), acc))
    if spec.energy_output:
        energy = sp.Symbol(f"{pot.name}_energy_sum", real=True)
        sums.append(Assignment(energy, to_pair_form(V_sym, d) / 2))
        after.append(Assignment(particle(f"{pot.name}_energy", "i"), energy))
    kind = "all" if pot.cutoff is None else "radius"
    return Pass(name=f"{pot.name}_pass",
                doc=f"pair potential {pot.name}: V = {pot.potential}, "
                    + ("all pairs, O(N^2)" if pot.cutoff is None else f"r < {pot.cutoff}"),
                neighbours=kind, cutoff=pot.cutoff, skip_self=True,
                sums=tuple(sums), after=tuple(after))


@dataclass(frozen=True)
class HeatBalance:
    """What a heat field A needs when the interpolant's weight depends on it.

    Heating A_k at fixed positions changes the weighted density of k's neighbours
    (rho_i = sum_j S(i, j) holds w(A_k) in S(i, k)), so their internal energies too:

        dE/dA_k = de_k/dA_k|rho + sum_i (de_i/drho_i) drho_i/dA_k,
        drho_i/dA_k = [dS(i, k)/dA_k + delta_ik (sum_j dS(i, j)/dh_i) dh_i/dA_i] / Omega_i,

    with e_i = p_i.v_i - Lambda_i the particle's energy, h_i = h(rho_i, A_i) the
    smoothing-length constraint (Omega_i and the delta term only for adaptive h).
    The rate dA_k/dt = m_k q_k / (dE/dA_k) then adds exactly the dissipated power
    m_k q_k of particle k to the total energy.  Every derivative is SymPy's, on the
    spec's own expressions; the i != k part is a pair sum over the neighbours j of k
    (kernels of h_j), done in the dissipation pass.

    The rate needs dE/dA_k > 0.  On a lattice of pressure-entropy SPH it is ~ m u/A
    (gamma times m du/dA|rho); measured 0.8-1.3 m u/A in the square scene and > 0 for
    400 disordered particles.  Only a particle with Omega_k far below 1 (the h_k term
    is negative) can bring it near 0 -- seen with 10 particles, Omega = 0.18 -- and
    then its rate is large (a non-finite one stops the C with ERR_NONFINITE_RESULT).
    """

    arrays: tuple[Array, ...]
    density_after: tuple[Assignment, ...]  # Omega_k drho_k/dA_k through k's own term and h_k
    particle_after: tuple[Assignment, ...]  # de_i/drho_i / Omega_i, where it is not -dL/drho_i
    pair_sum: Assignment  # sum_j (de_j/drho_j / Omega_j) dS(j, i)/dA_i
    after: Assignment  # dE/dA_i
    capacity: sp.Symbol  # dE/dA_i, read by the force pass


def _heat_balance(spec, heat, s_ij, energy, dlagr_drho, constraint, adaptive):
    """dE/dA_i for a heat field A in the interpolant's weight; None if S(i, j) is free of A."""
    d = spec.dimension
    heat_i, heat_j = particle(heat, "i"), particle(heat, "j")
    rho_i = particle("rho", "i")
    if s_ij.has(heat_i):  # the recipe puts only w_j in S(i, j); anything else is not derived here
        raise NotSupportedError(f"the density summand S(i, j) depends on particle i's own "
                                f"'{heat}': the heat-field energy balance assumes w_j only",
                                file=spec.source, key="[lagrangian] weight")
    ds_dheat = sp.diff(s_ij, heat_j)
    if ds_dheat == 0:
        return None
    omega_i = particle("omega", "i") if adaptive else sp.Integer(1)
    own = self_term(to_pair_form(ds_dheat, d))  # particle i's own term in rho_i
    if constraint is not None:  # and h_i = h(rho_i, A_i): dS/dh_i dh_i/dA_i
        own += sp.diff(_GatheredDensity(constraint), heat_i)
    own_sym = particle(f"drho_d{heat}_own", "i")
    arrays = [Array(own_sym.name[:-2], "work",
                    f"Omega_i drho_i/d{heat}_i through particle i's own weight and h_i")]
    de_drho = sp.diff(energy, rho_i)
    if sp.simplify(de_drho + dlagr_drho) == 0:  # e = p.v - Lambda with p free of rho
        coeff_i, coeff_j = -particle("dL_drho", "i"), -particle("dL_drho", "j")
        particle_after = ()
    else:
        coeff_i, coeff_j = particle("dE_drho", "i"), particle("dE_drho", "j")
        particle_after = (Assignment(coeff_i, de_drho / omega_i),)
        arrays.append(Array("dE_drho", "work", "de_i/drho_i / Omega_i"))
    capacity = particle(f"dE_d{heat}", "i")
    arrays.append(Array(capacity.name[:-2], "output",
                        f"dE/d{heat}_i: total energy per unit {heat}_i at fixed positions "
                        "and velocities (the particle's own energy and its neighbours')"))
    acc = sp.Symbol(f"dE_d{heat}_sum", real=True)
    neighbours = coeff_j * to_pair_form(sp.diff(swap_particles(s_ij), heat_i), d)
    return HeatBalance(
        arrays=tuple(arrays),
        density_after=(Assignment(own_sym, own),),
        particle_after=particle_after,
        pair_sum=Assignment(acc, neighbours),
        after=Assignment(capacity, sp.diff(energy, heat_i) + coeff_i * own_sym + acc),
        capacity=capacity)


def derive(spec, constrained_h=True, heat_balance=True) -> Derivation:
    """Euler-Lagrange equations of ``spec`` as loop passes, within a time budget
    (:mod:`budget`: a SpecError naming the spec rather than a hang).

    ``constrained_h=False`` treats h as independent of rho in the variation (the
    Omega = 1 variant): wrong for adaptive h, kept only as a negative control.
    ``heat_balance=False`` heats a heat field A that the interpolant's weight
    depends on by dA_i/dt = q_i / (du_i/dA_i) (its own u only, the neighbours'
    change left out; see :class:`HeatBalance`): it does not conserve energy, and
    is kept only as a negative control.
    """
    stage, where = "the derivation of the equations of motion", dict(file=spec.source,
                                                                      key="[lagrangian]")
    with budget.budget(stage, **where):
        try:
            derivation = _derive(spec, constrained_h, heat_balance)
        except budget.SYMPY_FAILURES as e:
            raise budget.sympy_failure(stage, e, **where) from None
    _check_printable(derivation.equations, spec)
    return derivation


# what a derived expression can hold that has no meaning in C, and why it arose
_UNPRINTABLE = (
    ((sp.zoo, sp.nan, sp.oo, -sp.oo), "is infinite or undefined: a division by zero, or the "
     "log or a negative power of 0, in some branch of the formulas"),
    ((sp.I,), "is imaginary: a square root or log of a negative value once the parameters "
     "are put in"),
    ((sp.DiracDelta, sp.Derivative, sp.Subs), "needs the derivative of a kink (Min, Max, Abs "
     "or Piecewise) twice: make the formulas smooth in the velocities and rho"),
)


def _check_printable(eqs, spec):
    """A derived expression the C cannot hold (zoo from log(0) in a Piecewise branch,
    found only by differentiating; DiracDelta from Min twice) is a SpecError here."""
    for p in eqs.passes:
        for group in (p.before, p.pair, p.sums, p.after):
            for a in group:
                _check_expression(a.expr, f"{a.target} ({p.name})", spec)


def _check_expression(expr, what, spec):
    for atoms, why in _UNPRINTABLE:
        if expr.has(*atoms):
            raise SpecError(f"the derived {what} {why}", file=spec.source, key="[lagrangian]")


def _derive(spec, constrained_h, heat_balance):
    runtime = spec.runtime_values()
    clash = [n for n, _ in runtime[len(spec.runtime_parameters):] if n in dict(spec.parameters)]
    if clash:  # (both would be the field NAME_parameters.<name>)
        raise SpecError(f"the run-time dissipation coefficient '{clash[0]}' is also a name of [parameters]",
                        file=spec.source, key="[parameters]")
    spec = spec.with_runtime_symbols()  # (run-time parameters stay variables of the C)
    disc = discretise(spec)
    d = spec.dimension
    axes = S.axes(d)
    lagr_i = disc.particle_lagrangian
    rho_i, m_i = particle("rho", "i"), particle("m", "i")
    vel_i = [particle("v" + a, "i") for a in axes]
    pos_i = [particle(a, "i") for a in axes]

    momentum = tuple(sp.simplify(sp.diff(lagr_i, v)) for v in vel_i)
    M = _mass_matrix(spec, momentum, vel_i)
    _check_expression(M, "mass matrix d2L/dv2", spec)  # early: the rest would be slow with it
    dlagr_drho = sp.simplify(sp.diff(lagr_i, rho_i))
    explicit = tuple(sp.simplify(sp.diff(lagr_i, x)) for x in pos_i)
    budget.check()  # where no alarm can interrupt SymPy (a thread), at least between steps

    s_ij = disc.density_summand
    s_ji = swap_particles(s_ij)
    grad_own = tuple(to_pair_form(sp.diff(s_ij, x), d) for x in pos_i)
    grad_other = tuple(to_pair_form(sp.diff(s_ji, x), d) for x in pos_i)
    grad_at_j = tuple(to_pair_form(sp.diff(s_ij, particle(a, "j")), d) for a in axes)
    density_pass, omega, constraint = _density_pass(spec, disc, grad_own, grad_at_j,
                                                    constrained_h)
    adaptive = constraint is not None

    u = spec.definition("u")
    sim = spec.simulation
    diss = sim.dissipation if sim is not None else None
    if sim is not None and u is None:
        raise NotSupportedError("a scene needs an internal energy 'u' in [lagrangian.definitions] "
                                "(for the sound speed and the time step)", file=spec.source,
                                key="[lagrangian.definitions]")
    if sim is not None and not spec.energy_output:
        raise NotSupportedError("a scene reports its energy error, so it needs the energy "
                                "outputs: remove 'energy = false'", file=spec.source,
                                key="[codegen] energy")
    drho_dt_i = particle("drho_dt", "i")
    A_i, A_j = particle("dL_drho", "i"), particle("dL_drho", "j")
    particle_after = [Assignment(A_i, dlagr_drho / particle("omega", "i")
                                 if adaptive else dlagr_drho)]
    energy = sp.simplify(sum(p * v for p, v in zip(momentum, vel_i)) - lagr_i)
    heat = sim.heat_field if diss is not None else None
    balance = None
    if heat is not None and heat_balance:
        balance = _heat_balance(spec, heat, s_ij, energy, dlagr_drho, constraint, adaptive)
    if balance is not None:
        density_pass = replace(density_pass, after=density_pass.after + balance.density_after)
        particle_after += balance.particle_after
    if u is not None:
        u_i = u.xreplace(particle_substitution(spec, "i"))
        du_drho = sp.simplify(sp.diff(u_i, rho_i))
        # with a weighted interpolant rho_i = w_i * (mass density): P = rho^2 du/drho / w
        # and c^2 = w dP/drho (w fixed along the motion); both reduce to the usual for w = 1
        w_i = spec.expanded_weight().xreplace(particle_substitution(spec, "i"))
        pressure = sp.simplify(rho_i**2 * du_drho / w_i)
        particle_after.append(Assignment(particle("pressure", "i"), pressure))
        if diss is None:
            particle_after.append(Assignment(particle("du_dt", "i"), du_drho * drho_dt_i))
        if sim is not None:
            particle_after += [
                Assignment(particle("sound_speed", "i"),
                           sp.sqrt(sp.simplify(w_i * sp.diff(pressure, rho_i)))),
                Assignment(particle("u", "i"), u_i)]
    plain_momentum = all(sp.simplify(p - m_i * v) == 0 for p, v in zip(momentum, vel_i))
    if not plain_momentum:
        particle_after += [Assignment(particle("p" + a, "i"), p) for a, p in zip(axes, momentum)]
    if spec.energy_output:
        particle_after.append(Assignment(particle("energy", "i"), energy))
    particle_pass = Pass(name="particle_pass",
                         doc="per-particle factors of the Euler-Lagrange equations",
                         neighbours=None, after=tuple(particle_after))

    # M a = dL/dr - dp/dt|_(a = 0),  dp/dt|_(a=0) = dp/drho drho/dt + dp/dr . v
    force_sums, rhs = [], []
    for k, (a, g_own, g_other, f_explicit) in enumerate(zip(axes, grad_own, grad_other, explicit)):
        acc = sp.Symbol(f"force_{a}_sum", real=True)
        force_sums.append(Assignment(acc, A_i * g_own + A_j * g_other))
        p = momentum[k]
        transport = sp.diff(p, rho_i) * drho_dt_i + sum(sp.diff(p, x) * v
                                                        for x, v in zip(pos_i, vel_i))
        pair_forces = sum(particle(f"{pot.name}_force_{a}", "i") for pot in spec.pair_potentials)
        if diss is not None and diss.viscosity_alpha is not None:
            pair_forces += particle(f"viscosity_force_{a}", "i")
        rhs.append(acc + f_explicit + pair_forces - sp.simplify(transport))
    budget.check()
    accel = M.LUsolve(sp.Matrix(rhs))
    force_after = [Assignment(particle("a" + a, "i"), accel[k]) for k, a in enumerate(axes)]
    if diss is not None:  # total du/dt = adiabatic + dissipative heating
        du_drho = sp.diff(u.xreplace(particle_substitution(spec, "i")), rho_i)
        force_after.append(Assignment(particle("du_dt", "i"),
                                      du_drho * drho_dt_i + particle("heating", "i")))
        if heat is not None:
            du_dA = sp.diff(u.xreplace(particle_substitution(spec, "i")), particle(heat, "i"))
            if du_dA == 0:
                raise NotSupportedError(f"u does not depend on the heat field '{heat}'",
                                        file=spec.source, key="[scene.dissipation]")
            # the particle's dissipated power m_i q_i, all of it into the total energy:
            # q_i / (du_i/dA_i) when A_i changes only u_i, else m_i q_i / (dE/dA_i)
            rate = particle("heating", "i") / du_dA if balance is None else \
                m_i * particle("heating", "i") / balance.capacity
            force_after.append(Assignment(particle(f"d{heat}_dt", "i"), rate))
        if diss.switch_alpha_min is not None and switch_rate(spec, diss) is not None:
            force_after.append(Assignment(particle("dalpha_dt", "i"), switch_rate(spec, diss)))
    force_pass = Pass(
        name="force_pass",
        doc="dL/dr_i = sum_j [dL/drho_i dS(i,j)/dr_i + dL/drho_j dS(j,i)/dr_i] + dLambda_i/dr_i; "
            "solve M_i a_i = dL/dr_i - dp_i/dt|(a=0)",
        neighbours="symmetric", skip_self=True,
        sums=tuple(force_sums), after=tuple(force_after))

    potential_passes = tuple(_pair_potential_pass(spec, pot) for pot in spec.pair_potentials)
    if diss is not None:
        gradients = gradient_pass(spec, diss)  # (reconstructed dissipation only)
        potential_passes += (() if gradients is None else (gradients,)) + (
            dissipation_pass(spec, diss, to_pair_form, balance),)
    box = spec.box
    eqs = Equations(
        name=spec.name, dimension=d,
        arrays=_arrays(spec, u is not None, not plain_momentum, adaptive)
        + (balance.arrays if balance is not None else ()),
        passes=(density_pass, particle_pass) + potential_passes + (force_pass,)
        + tuple(p for p in [switch_pass(spec, diss)] if p is not None),  # (after a: it reads a_j)
        kernel_pieces=tuple(pieces(spec.kernel)), kernel_support=spec.kernel.support,
        adaptive=adaptive, simulation=sim, pair_loop=spec.pair_loop, vector=spec.vector,
        precision=spec.precision,
        periodic=box.periodic if box else (False,) * d,
        box_lower=box.lower if box else (), box_size=box.size if box else (),
        info=(("spec", spec.source), ("spec_sha256", spec.source_sha256),
              ("kernel", spec.kernel.description)), runtime_parameters=runtime)
    return Derivation(discrete=disc, momentum=momentum, mass_matrix=M, dlagr_drho=dlagr_drho,
                      explicit_force=explicit, grad_own=grad_own, grad_other=grad_other,
                      omega=omega, h_constraint=constraint, equations=eqs)
