"""The loop-level IR of the emitter: the loops of the emitted C as data.

Two layers.  The *domain* nodes say what a loop is: over which trip space it runs
(the particles, or the neighbour candidates of particle i from which sources) and
what it reduces (sums, maxima), with the pair body once (:class:`PairFunction`).
:mod:`lagrange2c.emit.cprint` lowers them to the *C* nodes (``For``, ``If``, ``Block``,
``Stmt``) for the model's geometry and prints those; a SIMD or CUDA back end lowers
the same domain nodes its own way.  Arithmetic arrives printed (``Stmt.text``, by
:class:`~lagrange2c.emit.printer.SPHCodePrinter`): the IR owns the control flow, the
declarations and the reductions, not the expressions.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Union

from lagrange2c.ir.kinds import Neighbours

#: Where the neighbour candidates of particle i come from: the host's CSR lists,
#: rows of cells (contiguous in cell order), cells visited layer by layer (adaptive h,
#: symmetric passes, where h varies strongly), or every particle.
PairLoopKind = Literal["host_lists", "cell_rows", "cell_layers", "all_pairs"]
#: Which pairs interact: r < support h_i, r < support max(h_i, h_j), a constant
#: radius, or all (equations.Pass.neighbours); one closed set, defined in ir/kinds.
Cutoff = Neighbours
ReductionOp = Literal["sum", "max"]


# ----------------------------------------------------------------------- C nodes
@dataclass(frozen=True)
class Stmt:
    """One C statement or declaration (possibly several lines), printed as is."""

    text: str


@dataclass(frozen=True)
class Block:
    body: tuple["Node", ...]
    comment: str | None = None


@dataclass(frozen=True)
class For:
    init: str
    cond: str
    step: str
    body: tuple["Node", ...]
    comment: str | None = None


@dataclass(frozen=True)
class If:
    cond: str
    body: tuple["Node", ...]
    orelse: tuple["Node", ...] = ()
    comment: str | None = None


CONTINUE = Stmt("continue;")

Node = Union[Stmt, Block, For, If]


# ------------------------------------------------------------------ domain nodes
@dataclass(frozen=True)
class Reduction:
    """An accumulator of a loop: ``name op= value`` per trip, from ``init``."""

    name: str
    op: ReductionOp
    init: str = "0.0"


@dataclass(frozen=True)
class Param:
    """A parameter of a pair function; ``reduction``: passed by pointer."""

    ctype: str
    name: str
    reduction: bool = False


@dataclass(frozen=True)
class PairFunction:
    """The body of one pass for one pair (i, j) within the cutoff, emitted once and
    called from every candidate loop of the pass."""

    name: str
    params: tuple[Param, ...]
    body: tuple[str, ...]  # its statements (the reductions through their pointers)
    reductions: tuple[Reduction, ...]


@dataclass(frozen=True)
class PairBody:
    """What a candidate loop does with candidate j: the separation (minimum image on
    periodic axes), the cutoff test, then the pair function."""

    function: PairFunction
    skip_self: bool = False
    cutoff_lines: tuple[str, ...] = ()  # (the symmetric cutoff's reach_ij)
    cutoff2: str | None = None  # candidates with r2 >= this are skipped


@dataclass(frozen=True)
class CandidateLoop:
    """for j in candidates(i), from each of ``sources`` (the first that applies at run
    time: host lists when given, else the cells).  Trip space: the candidates within
    ``radius`` of particle i; ``pair_once``: j > i only (each pair visited once).
    Reductions: those of the pair function."""

    sources: tuple[PairLoopKind, ...]
    cutoff: Cutoff
    radius: str | None
    body: PairBody
    pair_once: bool = False

    @property
    def reductions(self) -> tuple[Reduction, ...]:
        return self.body.function.reductions


@dataclass(frozen=True)
class FusedPass:
    """A per-particle pass run for particle i inside the loop over i of the pass
    before it (optimise.fuse_particle_passes), when the run-time flag
    ``ctx->fuse_NAME`` says both run in this evaluation.  ``body``: its loads and
    lines against what that loop holds (codegen._PassPrinter.fused)."""

    name: str
    body: tuple[str, ...]


@dataclass(frozen=True)
class Geometry:
    """What lowering a candidate loop needs of the model."""

    name: str
    axes: tuple[str, ...]
    periodic: tuple[bool, ...]
    box_size: tuple[str, ...]  # C literals
    adaptive: bool

    @property
    def support(self) -> str:
        return f"{self.name.upper()}_KERNEL_SUPPORT"
