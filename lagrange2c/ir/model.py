"""Frozen dataclasses for the front half of the pipeline: what a spec says.

The pipeline is a chain of small stages, each taking one of these and returning
the next::

    spec.load_spec  -> ModelSpec          (what the user wrote, parsed and checked)
    recipe.discretise -> DiscreteLagrangian (Monaghan recipe: L as a sum over particles)
    variation.derive  -> Equations          (Euler-Lagrange, lowered to loop passes)
    optimise.optimise -> Equations          (CSE, hoisting)
    codegen.emit      -> EmittedSource      (C text)
    jit.build         -> compiled module    (cffi, cached)

Anything that changes the emitted C is a field of one of these dataclasses or of
:class:`lagrange2c.emit.codegen.EmitOptions`, so hashing them gives a cache key.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import sympy as sp

from lagrange2c.ir.kinds import PairLoop, Precision, SmoothingMode


@dataclass(frozen=True)
class Kernel:
    """W(r, h) = sigma * f(r/h) / h**dimension, zero for r/h >= support."""

    name: str
    f: sp.Expr  # shape function of symbols.Q, valid on 0 <= q < support
    support: sp.Rational  # in units of h
    dimension: int
    sigma: sp.Expr  # normalisation, computed so that the integral of W is 1
    description: str = ""


@dataclass(frozen=True)
class Smoothing:
    """How h is obtained: given with the state ('fixed') or solved with rho ('adaptive')."""

    mode: SmoothingMode = "fixed"
    eta: sp.Rational | None = None
    tolerance: float = 1e-10


@dataclass(frozen=True)
class PairPotential:
    """A discrete pair term: L -= sum over pairs i<j of potential(r_ij, m_i, m_j, ...).

    ``cutoff`` None means unbounded range (an all-pairs loop, O(N^2)); a number
    is an absolute radius beyond which the potential is zero (neighbour loop).
    """

    name: str
    potential: sp.Expr  # in symbols recipe.R (distance), particle("m", "i"), ...
    cutoff: sp.Rational | None


@dataclass(frozen=True)
class Dissipation:
    """Artificial dissipation of a scene (None fields: that term is absent).

    Viscosity is Monaghan's (1997) signal-velocity form, written as a Rayleigh
    dissipation function that the tool differentiates; conductivity is Price's
    (2008) pair flux of u with v_sig = sqrt(|P_i - P_j|/rho_ij) (or the approach speed);
    the switch is
    Morris & Monaghan's (1997) or Cullen & Dehnen's (2010) per-particle alpha.
    """

    viscosity_alpha: sp.Rational | None = None
    viscosity_beta: sp.Rational = sp.Integer(2)
    conductivity_alpha: sp.Rational | None = None
    conductivity_signal: str = "pressure"  # or "approach": |v_ij . r_ij|/r (Wadsley et al. 2008)
    # "limited_linear": differences reconstructed to the pair's midpoint (Rosswog 2020)
    viscosity_reconstruction: str = "none"
    conductivity_reconstruction: str = "none"
    # "balsara": alpha_ij scaled by the mean of Balsara's (1995) factors
    # |div v| / (|div v| + |curl v| + 1e-4 c/h), ~0 in shear flow, ~1 in a shock
    viscosity_shear_limiter: str = "none"
    switch_alpha_min: sp.Rational | None = None  # None: constant alpha
    # "morris_monaghan" (1997): alpha rises with -div v; "cullen_dehnen" (2010): with
    # -d(div v)/dt, to alpha_loc at once, decaying to it on 10 support radii / v_sig
    switch_kind: str = "morris_monaghan"
    switch_alpha_max: sp.Rational = sp.Integer(1)
    switch_decay: sp.Rational = sp.Rational(1, 10)  # tau = h / (decay * c)
    # coefficients (of DISSIPATION_COEFFICIENTS) read from NAME_parameters at run time
    runtime: tuple[str, ...] = ()


#: The dissipation coefficients a scene can make run-time parameters, by their names
#: in NAME_parameters (those of the Dissipation fields).
DISSIPATION_COEFFICIENTS = (
    "viscosity_alpha",
    "viscosity_beta",
    "conductivity_alpha",
    "switch_alpha_min",
    "switch_alpha_max",
)


@dataclass(frozen=True)
class Simulation:
    """What running a scene adds to the emitted C: the integrator and its needs."""

    dissipation: Dissipation | None = None
    walls: bool = False  # a per-particle 'fixed' mask (frozen boundary particles)
    heat_field: str | None = None  # the field that absorbs dissipated heat (e.g. entropy A)


@dataclass(frozen=True)
class ModelSpec:
    """A model spec after parsing and validation (names resolved, no raw strings)."""

    name: str
    dimension: int
    density: sp.Expr  # continuum Lagrangian density, in continuum + definition symbols
    definitions: tuple[tuple[str, sp.Expr], ...]
    parameters: tuple[tuple[str, sp.Expr], ...]  # exact values (a symbol: with_runtime_symbols)
    kernel: Kernel
    smoothing: Smoothing = field(default_factory=Smoothing)
    fields: tuple[str, ...] = ()  # per-particle fields the motion does not change
    box: Box | None = None  # None: open boundaries
    pair_potentials: tuple[PairPotential, ...] = ()
    # "gather": each particle sums over its neighbours (thread-count independent);
    # "once": symmetric pair passes visit each pair once and add to both particles
    pair_loop: PairLoop = "gather"
    # [codegen] energy = false: no per-particle energy outputs (a host that does not
    # monitor the Hamiltonian); scenes need them for their energy error
    energy_output: bool = True
    # [codegen] vector: the innermost pair loops branch-free, for the compiler's SIMD
    # vectoriser (false: the scalar loops, kept for comparison and for hosts)
    vector: bool = True
    # [codegen] precision: the pair loops' arithmetic (docs/precision.md)
    precision: Precision = "double"
    simulation: Simulation | None = None  # set by a scene: emit the time integrator
    source: str = "<string>"  # file name shown in the generated header
    source_sha256: str = ""
    # w in the density interpolant rho_i = sum_j m_j w_j W_ij (None: w = 1), in
    # parameter and field symbols; e.g. A^(1/gamma) for pressure-entropy SPH
    weight: sp.Expr | None = None
    # [codegen] runtime_parameters: these [parameters] are fields of NAME_parameters in
    # the C (set at run time, no recompilation) instead of folded constants
    runtime_parameters: tuple[str, ...] = ()
    # [outputs] sensitivities: parameters whose derivatives the C returns beside the
    # outputs (lagrange2c.differentiate), e.g. drho_dgamma, dax_dgamma
    sensitivities: tuple[str, ...] = ()

    def parameter_values(self) -> dict[sp.Symbol, sp.Expr]:
        """Symbol -> exact value, for folding parameters into the expressions."""
        from lagrange2c.ir.symbols import parameter

        return {parameter(n): v for n, v in self.parameters}

    def with_runtime_symbols(self) -> ModelSpec:
        """This spec as the derivation sees it: each run-time parameter's value is the
        symbol of the C local that holds it (``symbols.runtime_parameter``), so that
        folding the parameters leaves it a variable; the others keep their values."""
        from lagrange2c.ir.symbols import runtime_parameter

        sim = self.simulation
        diss = sim.dissipation if sim is not None else None
        if not self.runtime_parameters and (diss is None or not diss.runtime):
            return self
        values = tuple(
            (n, runtime_parameter(n) if n in self.runtime_parameters else v) for n, v in self.parameters
        )
        if sim is not None and diss is not None and diss.runtime:
            coefficients = {n: runtime_parameter(n) for n in diss.runtime}
            sim = replace(sim, dissipation=replace(diss, **coefficients))
        return replace(self, parameters=values, simulation=sim)

    def runtime_values(self) -> tuple[tuple[str, sp.Expr], ...]:
        """(name, default) of every run-time parameter, in the order of NAME_parameters:
        the [parameters] listed in runtime_parameters, then the scene's dissipation
        coefficients that it makes run-time parameters."""
        out = tuple((n, v) for n, v in self.parameters if n in self.runtime_parameters)
        diss = self.simulation.dissipation if self.simulation is not None else None
        return out + (tuple((n, getattr(diss, n)) for n in diss.runtime) if diss is not None else ())

    def expanded_density(self, fold_parameters: bool = True) -> sp.Expr:
        """The density with definitions substituted (last first), parameters folded."""
        expr = self.density
        for name, value in reversed(self.definitions):
            expr = expr.subs(sp.Symbol(name, real=True), value)
        if fold_parameters:
            expr = expr.subs(self.parameter_values())
        return expr

    def expanded_weight(self, fold_parameters: bool = True) -> sp.Expr:
        """The interpolant weight (1 when absent), parameters folded."""
        if self.weight is None:
            return sp.Integer(1)
        return self.weight.subs(self.parameter_values()) if fold_parameters else self.weight

    def definition(self, name: str, fold_parameters: bool = True) -> sp.Expr | None:
        """A definition (e.g. the internal energy ``u``) fully expanded, or None."""
        names = [n for n, _ in self.definitions]
        if name not in names:
            return None
        expr = sp.Symbol(name, real=True)
        for n, value in reversed(self.definitions):
            expr = expr.subs(sp.Symbol(n, real=True), value)
        if fold_parameters:
            expr = expr.subs(self.parameter_values())
        return expr


@dataclass(frozen=True)
class Box:
    """A rectangular domain [lower, lower + size) with per-axis periodicity."""

    lower: tuple[float, ...]
    size: tuple[float, ...]
    periodic: tuple[bool, ...]
