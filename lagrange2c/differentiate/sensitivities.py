"""The equations of a spec with derivatives: d(outputs)/d(parameter) for the spec's
``[outputs] sensitivities``, and the tangent model (the outputs' tangents for input
tangents of the positions and velocities, J v).

The parameters stay symbols through the derivation (``replace(spec, parameters=())``
folds none), are differentiated, and only then take their values."""

from __future__ import annotations

from dataclasses import replace

from lagrange2c.derive.variation import derive
from lagrange2c.differentiate.forward import Direction, explicit_kinks, forward
from lagrange2c.differentiate.reverse import adjoint
from lagrange2c.errors import SpecError
from lagrange2c.ir import symbols as S
from lagrange2c.ir.equations import Assignment, Equations, Pass
from lagrange2c.ir.model import DISSIPATION_COEFFICIENTS, ModelSpec


class SensitivityError(SpecError):
    """A sensitivity asked of a parameter the model does not depend on."""


def _dissipation(spec: ModelSpec):
    return spec.simulation.dissipation if spec.simulation is not None else None


def _assignments(p: Pass) -> tuple[Assignment, ...]:
    inside = p.iterate.inside if p.iterate else ()
    return p.before + p.pair + p.sums + p.sums_j + p.sums_self + p.maxima + p.after + inside


def map_expressions(eqs: Equations, f) -> Equations:
    """``eqs`` with f applied to every expression of every pass."""
    def group(g):
        return tuple(Assignment(a.target, f(a.expr)) for a in g)

    passes = []
    for p in eqs.passes:
        q = replace(p, **{g: group(getattr(p, g)) for g in
                          ("before", "pair", "sums", "sums_j", "sums_self", "maxima", "after")})
        if p.iterate is not None:
            q = replace(q, iterate=replace(p.iterate, inside=group(p.iterate.inside)))
        passes.append(q)
    return replace(eqs, passes=tuple(passes))


def _coefficient_sensitivities(spec: ModelSpec) -> tuple[str, ...]:
    """The sensitivities that are a scene's dissipation coefficients (viscosity_alpha...)."""
    diss = _dissipation(spec)
    return tuple(n for n in spec.sensitivities if n in DISSIPATION_COEFFICIENTS
                 and diss is not None and getattr(diss, n) is not None)


def symbolic_equations(spec: ModelSpec) -> Equations:
    """The derived equations with the parameters kept as symbols, and the dissipation
    coefficients that are sensitivities too (as parameter symbols of their names)."""
    sim = spec.simulation
    coefficients = _coefficient_sensitivities(spec)
    if sim is not None and sim.dissipation is not None and coefficients:
        diss = replace(sim.dissipation, runtime=tuple(n for n in sim.dissipation.runtime
                                                      if n not in coefficients),
                       **{n: S.parameter(n) for n in coefficients})
        sim = replace(sim, dissipation=diss)
    return derive(replace(spec, parameters=(), runtime_parameters=(), sensitivities=(),
                          simulation=sim)).equations


def fold_parameters(eqs: Equations, spec: ModelSpec) -> Equations:
    """The parameters' values put in, but a run-time parameter's C variable for its
    value (so a sensitivity in it is taken at the value the host sets)."""
    values = spec.with_runtime_symbols().parameter_values()
    diss = _dissipation(spec)
    for n in _coefficient_sensitivities(spec):  # (diss is not None then)
        values[S.parameter(n)] = S.runtime_parameter(n) if n in diss.runtime else getattr(diss, n)
    folded = map_expressions(eqs, lambda e: e.xreplace(values))
    return replace(folded, runtime_parameters=spec.runtime_values())


def check_dependence(eqs: Equations, spec: ModelSpec, names) -> None:
    used = set().union(*(a.expr.free_symbols for p in eqs.passes for a in _assignments(p)))
    for n in names:
        if S.parameter(n) not in used:
            raise SensitivityError(f"the model does not depend on parameter '{n}': its "
                                   "derivatives would all be 0", file=spec.source,
                                   key="[outputs] sensitivities")


def with_sensitivities(spec: ModelSpec) -> Equations:
    """The equations of ``spec`` and their derivatives in its sensitivity parameters."""
    eqs = symbolic_equations(spec)
    check_dependence(eqs, spec, spec.sensitivities)
    directions = tuple(Direction(n, parameter=S.parameter(n)) for n in spec.sensitivities)
    return fold_parameters(map_expressions(forward(eqs, directions), explicit_kinks), spec)


def switched(spec: ModelSpec) -> bool:
    """Whether the viscosity's alpha is a per-particle state (the Morris-Monaghan switch)."""
    diss = _dissipation(spec)
    return diss is not None and diss.switch_alpha_min is not None


def tangent_inputs(spec: ModelSpec) -> tuple[str, ...]:
    """The inputs the tangent and adjoint models differentiate: x, v, the fields and,
    with the switch, its per-particle alpha."""
    axes = S.axes(spec.dimension)
    return tuple(axes) + tuple("v" + a for a in axes) + spec.fields + (("alpha",) if switched(spec) else ())


def tangent_model(spec: ModelSpec) -> Equations:
    """The equations and the tangents of their outputs for tangents ``x_dot``, ``vx_dot``,
    ``<field>_dot`` of the positions, velocities and fields (the Jacobian's action J v),
    at fixed masses (and fixed h where h is an input)."""
    eqs = derive(replace(spec, sensitivities=())).equations
    return map_expressions(forward(eqs, (Direction("dot", inputs=tangent_inputs(spec)),)), explicit_kinks)





def state_rates(spec: ModelSpec) -> tuple[str, ...]:
    """The rates of the per-particle state a scene's dissipation evolves besides x and v:
    d<heat field>/dt (the entropy A the heating raises) and, with the switch, dalpha/dt."""
    sim = spec.simulation
    heat = (f"d{sim.heat_field}_dt",) if sim is not None and _dissipation(spec) is not None \
        and sim.heat_field is not None else ()
    return heat + (("dalpha_dt",) if switched(spec) else ())


def cotangent_outputs(spec: ModelSpec) -> tuple[str, ...]:
    """The outputs whose cotangents the adjoint model takes: rho, drho/dt, a (and h, and
    the dissipation's state rates)."""
    solved = ("h",) if spec.smoothing.mode == "adaptive" else ()
    return ("rho", "drho_dt") + tuple("a" + a for a in S.axes(spec.dimension)) + solved + state_rates(spec)


def adjoint_model(spec: ModelSpec) -> Equations:
    """The equations and the adjoints ``x_bar``, ``vx_bar``, ``<field>_bar`` of the inputs
    for the cotangents ``rho_bar``, ``drho_dt_bar``, ``ax_bar``... (w^T J)."""
    eqs = derive(replace(spec, sensitivities=())).equations
    return map_expressions(adjoint(eqs, cotangent_outputs(spec), tangent_inputs(spec)), explicit_kinks)


def derivatives(out: dict, name: str, dimension: int, parameter: bool = True) -> dict:
    """From an evaluation's outputs, the derivatives in direction ``name`` under the
    primal names: {"rho": drho_d<name>, "a": (N, d) of dax_d<name>..., ...}
    (``parameter=False``: the tangent model's rho_dot, a_dot...)."""
    direction = Direction(name, parameter=S.parameter(name) if parameter else None)
    found = {}
    for base in ("rho", "drho_dt", "h", "omega", "du_dt", "pressure", "energy"):
        key = direction.tangent_name(base)
        if key in out:
            found[base] = out[key]
    axes = [direction.tangent_name("a" + a) for a in S.axes(dimension)]
    if all(k in out for k in axes):
        import numpy as np

        found["a"] = np.stack([out[k] for k in axes], axis=1)
    return found
