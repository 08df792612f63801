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

from dataclasses import dataclass, field
from typing import Literal, Union

from lagrange2c.ir.kinds import Neighbours

#: Where the neighbour candidates of particle i come from: the host's CSR lists,
#: rows of cells (contiguous in cell order), cells visited layer by layer (adaptive h,
#: symmetric passes, where h varies strongly), or every particle.
PairLoopKind = Literal["host_lists", "cell_rows", "cell_layers", "all_pairs"]
#: Which pairs interact: r < support h_i, r < support max(h_i, h_j), a constant
#: radius, or all (equations.Pass.neighbours); one closed set, defined in ir/kinds.
Cutoff = Neighbours
ReductionOp = Literal["sum", "max", "min"]
#: How a particle loop's iterations are shared between threads: a parallel loop of
#: its own, the work-shared loop of an enclosing parallel region (pair-once), or one
#: thread (the integrator's loops: a kick or drift is memory-bound, and the step's
#: minimum with its argmin stays the first particle's in order).
Schedule = Literal["parallel", "in_region", "serial"]
#: How a store writes particle i's element: set it, or update it in place (a kick,
#: a drift, a periodic wrap, the adaptive h's start).
StoreOp = Literal["=", "+=", "-=", "*="]


# ----------------------------------------------------------------------- C nodes
@dataclass(frozen=True)
class Stmt:
    """One C statement or declaration (possibly several lines), printed as is.
    ``defines``: the local it declares, ``reads``: the names it reads, where its
    maker knows them (emit/tiles.py keeps only the declarations that are read:
    from these, not from the printed text)."""

    text: str
    defines: str | None = field(default=None, compare=False)
    reads: frozenset[str] | None = field(default=None, compare=False)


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
    #: (var, begin, end) of a loop made by :func:`counted` (emit/vector.py's blocked
    #: scan splits such a loop's range; it reads the bounds here, not from the text)
    bounds: tuple[str, str, str] | None = field(default=None, compare=False)


def counted(var: str, begin: str, end: str, body: tuple["Node", ...], comment: str | None = None) -> For:
    """``for (size_t var = begin; var < end; ++var)``, its bounds kept."""
    return For(f"size_t {var} = {begin}", f"{var} < {end}", f"++{var}", body, comment, (var, begin, end))


@dataclass(frozen=True)
class If:
    cond: str
    body: tuple["Node", ...]
    orelse: tuple["Node", ...] = ()
    comment: str | None = None


@dataclass(frozen=True)
class Directive:
    """A preprocessor line (``#pragma``, ``#ifdef``), printed in the first column."""

    text: str


CONTINUE = Stmt("continue;")

Node = Union[Stmt, Block, For, If, Directive]


@dataclass(frozen=True)
class PairsCall(Stmt):
    """A call of the function of a buffered pair loop (emit/vector.py), printed once per
    pass with its pair functions: the lowering collects them from the calls."""

    function: "PairFunction | None" = field(default=None, compare=False)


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
    #: the C comment above it (None: a pair's; emit/vector.py's buffered pair loops say theirs)
    comment: str | None = None

    def value_type(self, name: str) -> str:
        """The C type of parameter ``name`` (or of its pointee), as codegen chose it for
        the precision (emit/precision.py): what a loop over pairs declares."""
        ctype = next(p.ctype for p in self.params if p.name == name)
        return " ".join(w for w in ctype.replace("*", " ").split() if w != "const")


@dataclass(frozen=True)
class PairBody:
    """What a candidate loop does with candidate j: the separation (minimum image on
    periodic axes), the cutoff test, then the pair function."""

    function: PairFunction
    skip_self: bool = False
    cutoff_lines: tuple[str, ...] = ()  # (the symmetric cutoff's reach_ij)
    cutoff2: str | None = None  # candidates with r2 >= this are skipped
    #: the names of particle i's locals and pointers the cutoff lines and cutoff2 read
    cutoff_reads: frozenset[str] = field(default=frozenset(), compare=False)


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
    #: the same as nodes (loads, lines, stores, the finite check); lowered when given
    nodes: tuple["Statement", ...] = ()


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


# ------------------------------------------------------ per-particle domain nodes
@dataclass(frozen=True)
class Load:
    """``const double target = pointer[index];``: particle ``index``'s value of an array."""

    target: str
    pointer: str
    index: str = "i"


@dataclass(frozen=True)
class Store:
    """``pointer[index] op value;``, skipped while the run-time condition ``unless``
    holds (a fused pass holds the value as a local; the particle is not active)."""

    pointer: str
    index: str
    value: str
    unless: str | None = None
    op: StoreOp = "="


@dataclass(frozen=True)
class Accumulate:
    """One trip's share of a reduction of the enclosing loop: ``name op= value``;
    for a max or min, ``argument`` (an lvalue) is set to i where the extreme moves
    (strictly: the first particle of a tie keeps it)."""

    name: str
    value: str
    op: ReductionOp = "sum"
    argument: str | None = None
    reads: frozenset[str] | None = field(default=None, compare=False)  # value's names, if known


@dataclass(frozen=True)
class Accumulators:
    """The declarations of a candidate loop's reductions, each from its ``init``."""

    reductions: tuple[Reduction, ...]


@dataclass(frozen=True)
class NewtonIteration:
    """The adaptive-h solve of particle i: a safeguarded Newton iteration on
    ``residual(unknown) = 0``, bracketed, from ``initial``.  Each iteration runs
    ``body`` (its lines and candidate loops, whose reductions ``reductions`` are
    declared once before and reset on each iteration) and then the lines ``inside``
    that compute the residual and its slope; ``state`` are the variables ``inside``
    assigns, declared before the iteration so that the converged values outlive it.
    After it: the convergence flag, then ``stores`` (the unknown's among them)."""

    unknown: str
    initial: str
    residual: str
    slope: str
    max_iterations: int
    tolerance: str
    unconverged: str  # the flag array, set at i where the solve failed
    reductions: tuple[Reduction, ...]
    state: tuple[str, ...]
    body: tuple["Statement", ...]
    inside: tuple["Statement", ...]
    stores: tuple["Statement", ...] = ()
    #: declared before the iteration, after the reductions (the vector lowering's
    #: buffer of candidates, kept from one iteration to the next: emit/vector_newton.py)
    prelude: tuple["Statement", ...] = ()


@dataclass(frozen=True)
class ScatterSums:
    """Pair-once, after particle i's candidates: its own sums added into its row of
    the thread's copy ``buffer`` (``width`` sums a particle, side by side)."""

    sums: tuple[Reduction, ...]
    buffer: str = "mine"


@dataclass(frozen=True)
class CombineSums:
    """Pair-once, second loop: particle i's sums, the threads' copies in ``buffer``
    added in thread order (a result then depends on the thread count only at
    round-off)."""

    sums: tuple[Reduction, ...]
    buffer: str = "ctx->once_sums"
    count: str = "n"


@dataclass(frozen=True)
class Particles:
    """The trip space of a particle loop: every particle i < ``count`` of the
    evaluation's arrays, or, with ``active`` (a C expression of an index array of
    ``count`` entries, NULL at run time for every particle), only those it names,
    in its order (a permutation: all, in cell order); neighbours j range over all
    particles either way."""

    count: str = "p->n"
    active: str | None = None


#: The trip space of the passes with a neighbour loop: the particles of a subset
#: evaluation (NAME_evaluate_subset), else all (ctx->active NULL, ctx->nactive n).
SUBSET = Particles("ctx->nactive", "ctx->active")
#: The trip space of a force-stage per-particle pass where the driver restricts a subset
#: evaluation's to the active particles' windows (l2c_subset_window), else all.
NEEDED = Particles("(ctx->needed ? ctx->nneeded : p->n)", "ctx->needed")
#: Where a subset evaluation leaves a particle's outputs as they are (NULL: nowhere).
PASSIVE = "ctx->passive && ctx->passive[i]"


@dataclass(frozen=True)
class ParticleLoop:
    """for i in ``trip``: the loop of one pass over the particles.  Its body, in
    order: ``output_index`` (the caller's index oi of i, where results are stored
    into the caller's arrays), the ``loads`` of particle i, then ``body``:
    per-particle lines, accumulator declarations, candidate loops, a Newton
    iteration, stores, reductions into ``reductions`` (the finite check) and a
    fused pass.  ``schedule``: a parallel loop of its own or the work-shared loop of
    an enclosing parallel region."""

    trip: Particles
    loads: tuple[Load, ...]
    body: tuple["Statement", ...]
    reductions: tuple[Reduction, ...] = (Reduction("finite_check", "sum"),)
    output_index: bool = False
    schedule: Schedule = "parallel"
    comment: str | None = None


@dataclass(frozen=True)
class PairOnce:
    """A symmetric pass that visits each pair once: ``scatter`` (over i, each pair
    j > i adding to both particles' sums in the thread's copy ``buffer`` of
    ``len(sums)`` sums a particle, in a parallel region), then ``combine`` (over i:
    the copies added, then the per-particle lines)."""

    sums: tuple[Reduction, ...]
    scatter: ParticleLoop
    combine: ParticleLoop
    buffer: str = "ctx->once_sums"


@dataclass(frozen=True)
class Pointer:
    """A local copy of an array's pointer (a struct member would be reloaded after
    every call the compiler cannot see through)."""

    name: str
    member: str
    stored: bool


@dataclass(frozen=True)
class PassFunction:
    """``static double NAME(const CTX *ctx)``: one pass, its loop(s) over the
    particles; it returns the finite check (0, or NaN if some result is not
    finite).  ``pair_functions``: those its candidate loops call, printed before."""

    name: str
    context: str
    particles: str  # the C type of ctx->p
    comment: tuple[str, ...]
    pointers: tuple[Pointer, ...]
    loop: ParticleLoop | PairOnce
    pair_functions: tuple[PairFunction, ...] = field(default=())
    # the run-time parameters it reads: locals param_NAME = ctx->parameters.NAME
    parameters: tuple[str, ...] = field(default=())


@dataclass(frozen=True)
class Check:
    """A condition on particle i that fails the evaluation: where ``fails`` holds,
    it returns ``code`` with the particle's index in error_index."""

    fails: str
    code: str


@dataclass(frozen=True)
class Validate:
    """for i in ``trip``, in order: the first failing check of the first particle
    that fails one ends the evaluation (the inputs, the results).  ``screen``: a
    vectorisable int expression, 1 where particle i passes every check, reduced with
    ``&`` over all particles in a parallel loop of ``threads`` threads; only if it
    is 0 is the culprit looked for."""

    trip: Particles
    checks: tuple[Check, ...]
    screen: str | None = None
    threads: str = "num_threads"


@dataclass(frozen=True)
class Sweep:
    """for i in ``trip``: ``body`` (loads, stores), no reductions: the copies of the
    arrays into cell order and back (``trip.active`` is then the order).
    ``threads``: a parallel loop of that many threads, or None: one thread."""

    trip: Particles
    body: tuple["Statement", ...]
    threads: str | None = None
    comment: str | None = None


#: What a loop body holds, in order (lowered by cprint.statements).
Statement = Union[
    Stmt,
    Block,
    For,
    If,
    Load,
    Store,
    Accumulate,
    Accumulators,
    CandidateLoop,
    NewtonIteration,
    ScatterSums,
    CombineSums,
    FusedPass,
    Validate,
    Sweep,
]
