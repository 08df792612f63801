"""Frozen dataclasses for the back half of the pipeline: equations as loop passes.

A :class:`Pass` is one loop over particles i.  It may contain a loop over the
neighbours j of i, in which pair expressions are summed into accumulators.
Symbols named ``<array>_i``/``<array>_j`` are loads from per-particle arrays;
an assignment whose target is ``<array>_i`` stores to that array.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import sympy as sp

from lagrange2c.ir.kinds import ArrayRole, Neighbours, PairLoop, Precision
from lagrange2c.ir.model import Simulation


@dataclass(frozen=True)
class Assignment:
    target: sp.Symbol
    expr: sp.Expr


@dataclass(frozen=True)
class Array:
    """A per-particle array: ``input`` (given), ``output`` (returned), ``inout`` (both)
    or ``work`` (scratch)."""

    name: str
    role: ArrayRole
    description: str


@dataclass(frozen=True)
class Iteration:
    """Solve residual(unknown_i) = 0 per particle by safeguarded Newton.

    Each iteration recomputes ``before``, the neighbour sums and ``inside``;
    ``inside`` defines ``residual`` and its derivative ``slope`` in the unknown.
    The residual must be negative below the root and positive above it, so a
    bisection bracket can back up Newton's step.
    """

    unknown: sp.Symbol
    inside: tuple[Assignment, ...]
    residual: sp.Symbol
    slope: sp.Symbol
    tolerance: float  # relative, on the unknown; overridable at run time
    max_iterations: int = 100


@dataclass(frozen=True)
class Pass:
    """for i: before; [for j in neighbours(i): pair; sums += ...]; after.

    ``neighbours``: None (no pair loop), ``"gather"`` (r < support*h_i),
    ``"symmetric"`` (r < support*max(h_i, h_j), for terms that use both kernels),
    ``"radius"`` (r < ``cutoff``, a constant) or ``"all"`` (every other particle).
    With ``iterate``, before/pair/sums/inside repeat until the unknown converges.
    """

    name: str
    doc: str
    neighbours: Neighbours | None
    before: tuple[Assignment, ...] = ()
    pair: tuple[Assignment, ...] = ()
    sums: tuple[Assignment, ...] = ()  # accumulator += expr (expr may use pair temporaries)
    # pair_loop "once": what the same pair adds to particle j's accumulators (the
    # sums with i and j exchanged); the pair loop then visits j > i only
    sums_j: tuple[Assignment, ...] = ()
    sums_self: tuple[Assignment, ...] = ()  # with sums_j from a gather pass: the j = i terms
    gather_variant: Pass | None = None  # with sums_j: the same pass as a gather loop
    maxima: tuple[Assignment, ...] = ()  # accumulator = max(accumulator, expr), from 0
    after: tuple[Assignment, ...] = ()
    skip_self: bool = False  # exclude j == i from the pair loop
    iterate: Iteration | None = None
    cutoff: sp.Expr | None = None  # for neighbours == "radius"
    # a per-particle pass run inside the loop over i of the named pass before it
    # (optimise.fuse_particle_passes), when both run in the same evaluation
    fused_into: str | None = None


@dataclass(frozen=True)
class Equations:
    """The derived equations of motion of one model, ready for printing."""

    name: str
    dimension: int
    arrays: tuple[Array, ...]
    passes: tuple[Pass, ...]
    kernel_pieces: tuple[tuple[sp.Expr, sp.Expr], ...]  # f(q) as (expr, upper bound)
    kernel_support: sp.Expr
    adaptive: bool = False  # h is solved with rho (role "inout")
    pair_loop: PairLoop = "gather"  # ModelSpec.pair_loop
    vector: bool = True  # ModelSpec.vector
    precision: Precision = "double"  # ModelSpec.precision
    simulation: Simulation | None = None  # emit the time integrator for a scene
    periodic: tuple[bool, ...] = ()
    box_lower: tuple[float, ...] = ()
    box_size: tuple[float, ...] = ()
    info: tuple[tuple[str, str], ...] = field(default=())  # provenance for the header
    # (name, default value) of each run-time parameter ([codegen] runtime_parameters),
    # in the order of the fields of NAME_parameters
    runtime_parameters: tuple[tuple[str, sp.Expr], ...] = ()

    def array(self, name: str) -> Array:
        for a in self.arrays:
            if a.name == name:
                return a
        raise KeyError(name)

    def arrays_with_role(self, role: ArrayRole) -> tuple[Array, ...]:
        return tuple(a for a in self.arrays if a.role == role)
