"""Print the optimised passes as C: each pass becomes loop IR (emit.loopir), printed
by emit.cprint; Jinja2 places the printed passes in the skeleton.

Expressions go through :class:`~lagrange2c.emit.printer.SPHCodePrinter`; the templates
in the top-level ``templates/`` (package data ``lagrange2c.templates``) hold the
includes, the API functions and the calls of the passes, and the model-independent
runtime (the cell-linked list).  Only what a model uses is emitted: arrays, kernel
derivatives and loads are collected from the expressions.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Literal

import jinja2
import sympy as sp

from lagrange2c import __version__
from lagrange2c.emit import (
    cprint,
    driver,
    integrator,
    kept,
    precision,
    scalar_newton,
    tiles,
    vector,
    vector_newton,
    vector_tiles,
)
from lagrange2c.emit.csafe import c_double as _c_double
from lagrange2c.emit.csafe import check_field_names, check_model_name, check_parameter_names, comment_text
from lagrange2c.emit.ghosts import header_lists
from lagrange2c.emit.loopir import (
    NEEDED,
    PASSIVE,
    SUBSET,
    Accumulate,
    Accumulators,
    CandidateLoop,
    CombineSums,
    FusedPass,
    Geometry,
    Load,
    NewtonIteration,
    PairBody,
    PairFunction,
    PairLoopKind,
    PairOnce,
    Param,
    ParticleLoop,
    Particles,
    PassFunction,
    Pointer,
    Reduction,
    ScatterSums,
    Statement,
    Stmt,
    Store,
)
from lagrange2c.emit.printer import SPHCodePrinter, power_bases_to_temporaries
from lagrange2c.errors import SpecError
from lagrange2c.fileio import package_data
from lagrange2c.ir import symbols as S
from lagrange2c.ir.equations import Array, Assignment, Equations, Pass
from lagrange2c.ir.kinds import Neighbours, Side, precision_refusal
from lagrange2c.ir.layout import CELL_BUDGET, CELL_SHAPE
from lagrange2c.ir.pairs import RINV, SIGN_DX, R
from lagrange2c.ir.symbols import Q
from lagrange2c.optimise import gradient_over_r
from lagrange2c.optimise.fold import fold_constants

#: (code, label, message) of every return code of the generated functions.
ERRORS = (
    (0, "OK", "success"),
    (1, "ERR_NULL", "a required pointer argument is NULL"),
    (2, "ERR_NOMEM", "out of memory"),
    (3, "ERR_NONFINITE_INPUT", "an input value is not finite (NaN or infinity)"),
    (4, "ERR_BAD_MASS", "a particle mass is not positive"),
    (5, "ERR_BAD_SMOOTHING_LENGTH", "a smoothing length is not positive"),
    (6, "ERR_NONFINITE_RESULT", "a result is not finite (NaN or infinity)"),
    (7, "ERR_BOX_TOO_SMALL", "a periodic box side is shorter than twice the kernel reach"),
    (8, "ERR_H_NOT_CONVERGED", "the smoothing-length iteration did not converge"),
    (9, "ERR_TIMESTEP_COLLAPSE", "the time step collapsed below dt_min"),
    (10, "ERR_BAD_NEIGHBOURS", "the neighbour lists are malformed (offsets, indices, order, or i missing)"),
    (11, "ERR_BAD_EXTENT", "the particles' extent is not finite (positions too far apart)"),
    (12, "ERR_ABI_MISMATCH", "the caller's header does not match this library (ABI, fields)"),
    (13, "ERR_NEIGHBOURS_TOO_SHORT", "a kernel reaches beyond the neighbour lists' reach"),
    (14, "ERR_BAD_ACTIVE", "the active particles' indices are not increasing, or one is out of range"),
)


#: The model-independent C every NAME.c includes, emitted beside it (the same text
#: for every model of one lagrange2c version; its functions are static).
RUNTIME_HEADER = "l2c_runtime.h"


@dataclass(frozen=True)
class EmittedSource:
    name: str
    header: str  # NAME.h
    source: str  # NAME.c
    cdef: str  # the declarations of NAME.h, for cffi
    runtime: str  # l2c_runtime.h, which NAME.c includes

    def files(self) -> dict[str, str]:
        return {f"{self.name}.h": self.header, f"{self.name}.c": self.source, RUNTIME_HEADER: self.runtime}


def _templates_dir() -> Path:
    return package_data("templates", "model.c.j2").parent


@lru_cache(maxsize=1)
def environment() -> jinja2.Environment:
    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(_templates_dir())),
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
        autoescape=False,
    )
    env.filters["add_prefix"] = lambda s, prefix: f"{prefix}{s}"
    env.filters["add_suffix"] = lambda s, suffix: f"{s}{suffix}"
    env.filters["comment"] = comment_text  # every outside text in a C comment goes through it
    return env


# Cells 1/k of the kernel reach wide: the candidates of a particle fill (2k + 1)^d
# cells, closer to the sphere of radius reach than 3^d reach-wide cells (3D: 27 %
# of the candidates are neighbours at k = 2, 15 % at k = 1), at the price of more rows
# of cells per particle.  Measured (benchmarks/README.md, N = 1e5, one thread, time
# against k = 1): 2D 0.80 at k = 2, 0.71 at k = 3; 3D 0.86 at k = 2, 0.98 at k = 3;
# adaptive h 2D 0.63, 3D 0.70 at k = 2.  1D: no measurable change (one row anyway).
CELL_SPLIT = {1: 2, 2: 3, 3: 2}


#: Where a local pointer points: the evaluation's arrays (cell order), the work
#: arrays of the context, or the caller's arrays (outputs, at the input index oi).
Holder = Literal["p", "ctx", "out"]
#: {local pointer: (holder, array, stored?)}: the arrays a function's printing touched
Touched = dict[str, tuple[Holder, Array, bool]]
#: {array name: None, or the run-time flag under which its store is skipped}
ReadLater = dict[str, str | None]
#: {symbol: its value, None for a load or the unknown}: what a loop over i holds
Held = dict[sp.Symbol, Any]


@dataclass(frozen=True)
class _Cutoff:
    """How far a candidate loop looks (radius) and which candidates it keeps."""

    radius: str | None
    lines: tuple[str, ...] = ()
    cutoff2: str | None = None
    reads: frozenset[str] = frozenset()  # particle i's names the lines and cutoff2 read


@dataclass
class _Once:
    """A pair-once pass before fusion: its scatter and combine loops over i."""

    pair: PairFunction
    sums: tuple[Reduction, ...]
    scatter: tuple[list[Load], list[Statement]]
    combine: tuple[list[Load], list[Statement]]
    held: Held
    touched: Touched
    fused: tuple[FusedPass, Touched] | None = None
    symbols: set[sp.Symbol] = field(default_factory=set)  # what its printed expressions read


@dataclass
class _Printed:
    """A pass before fusion: the loads and body of its loop over i, what that loop
    holds (where a fused pass runs), its pair function and the arrays it touched."""

    name: str
    doc: str
    neighbours: Neighbours | None
    loads: list[Load]
    body: list[Statement]
    held: Held
    pair: PairFunction | None
    touched: Touched
    fused: tuple[FusedPass, Touched] | None = None
    once: _Once | None = None
    every: bool = True  # it runs for every particle of a subset evaluation (see for_every_particle)
    symbols: set[sp.Symbol] = field(default_factory=set)  # what its printed expressions read


class _PassPrinter:
    """Turns one Pass into loop IR: the loads, body and pair function of its loop over i."""

    def __init__(self, eqs: Equations, printer: SPHCodePrinter) -> None:
        self.eqs = eqs
        self.printer = printer
        self.arrays = {a.name: a for a in eqs.arrays}
        self.geometry = self.geometry_of(eqs)
        self.touched: Touched = {}
        self._recording: list[set[sp.Symbol]] = []  # see recording()
        # arrays each pass reads (either side): an output later passes read is also
        # kept in the cell-ordered copy; any other goes straight to the caller's array
        self.reads = [
            {arr.name for arr, _ in map(self.array_of, self.used(ps, once=True)) if arr is not None}
            for ps in eqs.passes
        ]

    @staticmethod
    def geometry_of(eqs: Equations) -> Geometry:
        return Geometry(
            eqs.name,
            S.axes(eqs.dimension),
            tuple(bool(p) for p in eqs.periodic),
            tuple(_c_double(v) for v in (eqs.box_size or (0.0,) * eqs.dimension)),
            eqs.adaptive,
        )

    def expr(self, e: sp.Expr, aliases: dict[sp.Symbol, str] | None = None) -> str:
        return self.printed(e, aliases)[0]

    def printed(self, e: sp.Expr, aliases: dict[sp.Symbol, str] | None = None) -> tuple[str, frozenset[str]]:
        """``e`` printed, and the names that text reads (its symbols, as printed)."""
        folded = fold_constants(e)
        for seen in self._recording:
            seen |= folded.free_symbols
        aliases = aliases or {}
        with self.printer.aliased(aliases):
            text = self.printer.doprint(folded)
        return text, frozenset(aliases.get(s, s.name) for s in folded.free_symbols)

    def let(self, name: str, e: sp.Expr, aliases: dict[sp.Symbol, str] | None = None) -> Stmt:
        """``const double name = e;``, with what it declares and reads (emit/tiles.py)."""
        text, reads = self.printed(e, aliases)
        return Stmt(f"const double {name} = {text};", defines=name, reads=reads)

    @contextmanager
    def recording(self, seen: set[sp.Symbol]) -> Iterator[set[sp.Symbol]]:
        """Collect into ``seen`` the symbols of every expression printed meanwhile (a
        pass function declares the run-time parameters its code reads, and no other)."""
        self._recording.append(seen)
        try:
            yield seen
        finally:
            self._recording.remove(seen)

    def array_of(self, sym: sp.Symbol) -> tuple[Array, Side] | tuple[None, None]:
        name = sym.name
        if len(name) > 2 and name[-2] == "_" and name[-1] in "ij" and name[:-2] in self.arrays:
            return self.arrays[name[:-2]], ("i" if name[-1] == "i" else "j")
        return None, None

    def access(self, array: Array, holder: Holder | None = None, store: bool = False) -> str:
        """The local copy of an array's pointer (declared from what the printing
        touched, ``pointer_nodes``): a struct member would be reloaded after every
        call the compiler cannot see through, e.g. sqrt's errno path in the pair loop."""
        holder = holder or self.holder(array)
        local = self.pointer(array, holder)
        self.touched[local] = (holder, array, local in self.touched and self.touched[local][2] or store)
        return local

    @staticmethod
    def holder(array: Array) -> Holder:
        return "ctx" if array.role == "work" else "p"

    @classmethod
    def pointer(cls, array: Array, holder: Holder | None = None) -> str:
        """The local pointer of an array: ctx_NAME (work), out_NAME, or p_NAME."""
        return f"{holder or cls.holder(array)}_{array.name}"

    @staticmethod
    def pointer_nodes(*touched: Touched) -> tuple[Pointer, ...]:
        """The local pointers of the arrays the printing of a function touched."""
        merged: Touched = {}
        for t in touched:
            for local, (holder, array, stored) in t.items():
                merged[local] = (holder, array, stored or local in merged and merged[local][2])
        return tuple(
            Pointer(local, f"{'ctx->out' if holder == 'out' else holder}->{array.name}", stored)
            for local, (holder, array, stored) in sorted(merged.items())
        )

    def read_later(self, k: int) -> ReadLater:
        """The arrays a pass after pass k reads: {name: None}, or {name: the run-time
        flag} for those only the pass fused into pass k reads (with the flag set,
        that pass has them as locals: no copy need be stored)."""
        passes, later = self.eqs.passes, self.reads[k + 1 :]
        if not later:
            return {}
        rest: set[str] = set().union(*later[1:])
        fused = passes[k + 1].fused_into == passes[k].name
        return {
            name: f"ctx->fuse_{passes[k + 1].name}" if fused and name not in rest else None
            for name in later[0] | rest
        }

    def used(self, ps: Pass, once: bool = False) -> set[sp.Symbol]:
        inside = ps.iterate.inside if ps.iterate else ()
        used: set[sp.Symbol] = set()
        for a in ps.before + ps.pair + ps.sums + (ps.sums_j if once else ()) + ps.maxima + ps.after + inside:
            used |= a.expr.free_symbols
        return used

    def section(
        self, ps: Pass, exprs: Sequence[sp.Expr], defined: set[sp.Symbol], extra: Sequence[sp.Symbol] = ()
    ) -> tuple[list[Load], list[Statement], set[sp.Symbol]]:
        """The loads and ``before`` lines that ``exprs`` need (a pass visiting pairs
        once has two loops over i, each declaring only what it uses)."""
        needed = set(extra).union(*(e.free_symbols for e in exprs))
        chosen: list[Assignment] = []
        for a in reversed(ps.before):
            if a.target in needed:
                chosen.append(a)
                needed |= a.expr.free_symbols
        loaded = self.loaded(needed, "i", defined)
        return (
            self.loads(loaded, "i"),
            [self.let(a.target.name, a.expr) for a in reversed(chosen)],
            set(loaded) | {a.target for a in chosen},
        )

    def once(self, ps: Pass, read_later: ReadLater) -> _Once:
        """A symmetric pass that visits each pair once (``sums_j``): one loop over
        pairs j > i adding to both particles, then one over i (loopir.PairOnce)."""
        self.touched = {}  # (the arrays this function reads and writes)
        axes = S.axes(self.eqs.dimension)
        defined = {a.target for a in ps.before + ps.pair + ps.after}
        cutoff = [sp.Symbol(f"{a}_i", real=True) for a in axes] + [sp.Symbol("h_i", positive=True)]
        for a in axes + ("h",):  # positions and the symmetric cutoff's h_j
            self.access(self.arrays[a])
        slot = {a.target: k for k, a in enumerate(ps.sums)}
        # (a particle's sums side by side: one cache line takes all of a pair's updates)
        to_j = [(f"mine[j * {len(ps.sums)} + {slot[a.target]}]", a.expr) for a in ps.sums_j]
        start = {a.target.name: self.expr(a.expr) for a in ps.sums_self}  # the j = i terms
        loads_pair, before_pair, _ = self.section(
            ps, [a.expr for a in ps.pair + ps.sums + ps.sums_j + ps.sums_self], defined, cutoff
        )
        loads_final, before_final, scope = self.section(ps, [a.expr for a in ps.after], defined)
        held = {sym: exprs.get(sym) for exprs in [{a.target: a.expr for a in ps.before}] for sym in scope}
        fn = self.pair_function(
            f"{self.eqs.name}_{ps.name}_once_pair", ps, self.used(ps, once=True), defined, to_j, start
        )
        loop = self.candidate_loop(ps, fn, self.symmetric_cutoff(), pair_once=True)
        sums = tuple(Reduction(a.target.name, "sum") for a in ps.sums)
        scatter: list[Statement] = [*before_pair, Accumulators(fn.reductions), loop, ScatterSums(sums)]
        combine: list[Statement] = [*before_final, CombineSums(sums), *self.after_nodes(ps, read_later)]
        # (held in the loop after the pairs)
        return _Once(
            fn,
            sums,
            (loads_pair, scatter),
            (loads_final, combine),
            held | {a.target: a.expr for a in ps.after},
            self.touched,
        )

    def symmetric_cutoff(self) -> _Cutoff:
        """A pair interacts within the larger of the two kernels' reaches."""
        # (a ternary, not fmax: fmax is a libm call in the innermost loop.  The larger h
        # is its own temporary: written inside the product, gcc 12 folds the product into
        # both arms and keeps a branch, which in a scalar loop with h varying (adaptive h)
        # mispredicts half the candidates; as a temporary it is one maxsd.  The same
        # arithmetic: bit for bit the same cutoff.)
        return _Cutoff(
            "reach_i" if self.eqs.adaptive else "c->reach",
            (
                "const double h_j_cut = p_h[j];",
                "const double h_ij_cut = h_i > h_j_cut ? h_i : h_j_cut;",
                f"const double reach_ij = {self.geometry.support} * h_ij_cut;",
            ),
            "reach_ij * reach_ij",
            frozenset({"h_i", "p_h"}),
        )

    def pair_function(
        self,
        name: str,
        ps: Pass,
        used: set[sp.Symbol],
        defined: set[sp.Symbol],
        to_j: Sequence[tuple[str, sp.Expr]] = (),
        start: dict[str, str] | None = None,
    ) -> PairFunction:
        """The pair body of pass ``ps`` as one function, called from each of the pass's
        candidate loops (host lists, cell rows, layered cells).  It takes what the body
        reads by name (the separation, particle i's values, the arrays read at j) and
        the pass's accumulators by pointer; inlined, they are the loop's own registers."""
        one_d = self.eqs.dimension == 1
        reads: set[sp.Symbol] = set().union(
            *(a.expr.free_symbols for a in ps.pair + ps.sums + ps.maxima + ps.sums_j)
        )
        j_loads = self.loaded(used, "j", defined)
        local = {a.target for a in ps.pair} | set(j_loads) | {R, RINV, SIGN_DX}
        separation = [sp.Symbol("d" + a, real=True) for a in S.axes(self.eqs.dimension)]
        needs_dx = one_d and (R in reads or RINV in reads or SIGN_DX in reads)
        double, pair = "const double", f"const {precision.pair_type(self.eqs.precision)}"
        params = [Param("const size_t", "j")] if j_loads or to_j else []
        params += [Param(pair, d.name) for d in separation if d in reads or (needs_dx and d.name == "dx")]
        params += [Param(pair, "r2")] if not one_d and (R in reads or RINV in reads) else []
        params += [
            Param(double, sym.name)
            for sym in sorted(reads - local - set(separation), key=lambda sym: sym.name)
        ]
        params += [Param("const double *const", self.pointer(self.array_at(sym))) for sym in j_loads]
        params += [Param("double *const", "mine")] if to_j else []
        start = start or {}  # (pair-once: a sum starts from particle i's own term)
        reductions = tuple(
            [Reduction(a.target.name, "sum", start.get(a.target.name, "0.0")) for a in ps.sums]
            + [Reduction(a.target.name, "max") for a in ps.maxima]
        )
        sums = precision.sum_type(self.eqs.precision)
        params += [Param(f"{sums} *const", r.name, reduction=True) for r in reductions]
        wide = frozenset(p.name for p in params if p.ctype == double) | {sym.name for sym in j_loads}
        with self.pair_printing(wide):
            lines = self.pair_lines(ps, reads, defined, j_loads)
            lines += [f"{target} += {self.expr(e)};" for target, e in to_j]  # (pair-once: j's share)
        return PairFunction(name, tuple(params), tuple(lines), reductions)

    @contextmanager
    def pair_printing(self, wide: frozenset[str]) -> Iterator[None]:
        """Print a pair's expressions in its precision (emit.precision; ``wide``: the
        names that hold doubles)."""
        if not precision.narrowed(self.eqs.precision):
            yield
            return
        saved, self.printer = self.printer, precision.FloatPrinter(self.eqs.name, wide)
        try:
            yield
        finally:
            self.printer = saved

    def candidate_loop(
        self, ps: Pass, fn: PairFunction, cut: _Cutoff, pair_once: bool = False
    ) -> CandidateLoop:
        """The loop over the candidates j of particle i, from the sources that serve
        the pass (host lists unless pair-once; layers of cells for adaptive h)."""
        layered: tuple[PairLoopKind, ...] = (
            ("cell_layers",) if self.eqs.adaptive and ps.neighbours == "symmetric" else ()
        )
        sources: tuple[PairLoopKind, ...] = (
            ("all_pairs",)
            if ps.neighbours == "all"
            else ("cell_rows", *layered)
            if pair_once
            else ("host_lists", "cell_rows", *layered)
        )
        assert ps.neighbours is not None
        return CandidateLoop(
            sources,
            ps.neighbours,
            cut.radius,
            PairBody(fn, ps.skip_self, cut.lines, cut.cutoff2, cut.reads),
            pair_once,
        )

    def pair_lines(
        self, ps: Pass, reads: set[sp.Symbol], defined: set[sp.Symbol], j_loads: list[sp.Symbol]
    ) -> list[str]:
        """The lines of a pair function (accumulators are its pointer parameters)."""
        pair: list[str] = []
        one_d = self.eqs.dimension == 1
        t, f = precision.pair_type(self.eqs.precision), "f" if precision.narrowed(self.eqs.precision) else ""
        zero, one = (precision.literal(v, self.eqs.precision) for v in ("0.0", "1.0"))
        if R in reads or RINV in reads:
            pair.append(f"const {t} r = fabs{f}(dx);" if one_d else f"const {t} r = sqrt{f}(r2);")
        if RINV in reads:
            pair.append(f"const {t} rinv = r > {zero} ? {one} / r : {zero};")
        if SIGN_DX in reads:
            pair.append(f"const {t} sign_dx = ({t})((dx > {zero}) - (dx < {zero}));")
        pair += [cprint.load(node).text for node in self.loads(j_loads, "j", defined)]
        pair += [f"const {t} {a.target.name} = {self.expr(a.expr)};" for a in ps.pair]
        pair += [f"*{a.target.name} += {self.expr(a.expr)};" for a in ps.sums]
        for a in ps.maxima:
            pair += [
                f"const {t} {a.target.name}_pair = {self.expr(a.expr)};",
                f"if ({a.target.name}_pair > *{a.target.name}) *{a.target.name} = {a.target.name}_pair;",
            ]
        return pair

    def for_every_particle(self, k: int) -> bool:
        """Whether pass k runs for every particle of a subset evaluation, not only for
        the active ones: a per-particle pass, or one of the force stage whose results a
        later pass reads at a neighbour j (the density stage's results of the others
        come from the host).  Its outputs are then stored for the active ones alone."""
        passes = self.eqs.passes
        ps = passes[k]
        if not ps.neighbours or k == 0:
            return not ps.neighbours
        inside = ps.iterate.inside if ps.iterate else ()
        written = {
            array.name
            for a in ps.after + inside
            for array, side in [self.array_of(a.target)]
            if array is not None and side == "i"
        }
        return any(
            self.array_of(sym) == (self.arrays.get(sym.name[:-2]), "j") and sym.name[:-2] in written
            for later in passes[k + 1 :]
            for sym in self.used(later, once=True)
        )

    def after_nodes(self, ps: Pass, read_later: ReadLater, every: bool = False) -> list[Statement]:
        after: list[Statement] = []
        checked = []
        for a in ps.after:
            after.append(self.let(a.target.name, a.expr))
            array, side = self.array_of(a.target)
            if array is not None and side == "i":
                after += self.store(array, a.target.name, read_later, every)
                if array.role != "work":
                    checked.append(a.target.name)
        return after + self.check(checked)

    @staticmethod
    def check(names: list[str]) -> list[Statement]:
        """One add per particle: NaN or inf in any of the results makes it NaN."""
        total = names[0] if len(names) == 1 else f"({' + '.join(names)})"
        return [Accumulate("finite_check", f"{total} * 0.0", reads=frozenset(names))] if names else []

    def store(self, array: Array, value: str, read_later: ReadLater, every: bool = False) -> list[Statement]:
        """Particle i's value of an array stored (``after_nodes`` adds the results to
        the finite-result check).

        Outputs go to the caller's array at the particle's input index (no scatter
        pass afterwards); those a later pass reads also into the cell-ordered copy.
        In/out arrays (h) stay in the copy until the evaluation succeeds: on failure
        the caller's h is left as it was.  ``every``: the pass runs for every particle
        of a subset evaluation, and stores its outputs for the active ones alone.
        """
        if array.role == "work":
            return [Store(self.access(array, store=True), "i", value)]
        out: list[Statement] = []
        if array.role == "inout" or array.name in read_later:
            flag = None if array.role == "inout" else read_later[array.name]
            out.append(Store(self.access(array, store=True), "i", value, unless=flag))
        if array.role == "output":
            guard = PASSIVE if every else None
            out.append(Store(self.access(array, holder="out", store=True), "oi", value, unless=guard))
        return out

    def loaded(
        self, used: Iterable[sp.Symbol], side: Side, defined: Collection[sp.Symbol]
    ) -> list[sp.Symbol]:
        """The symbols of ``used`` that are loads from particle ``side``'s arrays."""
        return [
            sym
            for sym in sorted(used, key=lambda s: s.name)
            if self.array_of(sym)[1] == side and sym not in defined
        ]

    def array_at(self, sym: sp.Symbol) -> Array:
        """The array of a load or store ``<array>_i`` / ``<array>_j``."""
        array, _ = self.array_of(sym)
        assert array is not None, sym
        return array

    def loads(
        self, symbols: Iterable[sp.Symbol], side: Side, defined: Collection[sp.Symbol] = frozenset()
    ) -> list[Load]:
        return [
            Load(sym.name, self.access(self.array_at(sym)), side)
            for sym in self.loaded(symbols, side, defined)
        ]

    def fused(self, ps: Pass, held: Held) -> tuple[FusedPass, Touched]:
        """The lines of per-particle pass ``ps`` run inside a loop that holds ``held``
        ({symbol: value}): a value held there is not computed again (the same name is
        not declared again, another name is printed as the held one), and a temporary
        whose name the loop holds for another value is printed under a name of its own,
        so that nothing shadows.  (Aliases are applied when printing: the symbols, and
        with them the order of the printed operands, stay those of the pass.)"""
        self.touched = {}
        defined = {a.target for a in ps.before + ps.after}
        loads = self.loads([s for s in self.used(ps) if s not in held], "i", defined)
        by_value = {e: sym for sym, e in held.items() if e is not None}
        aliases: dict[sp.Symbol, str] = {}
        renamed: set[sp.Symbol] = set()
        checked: list[str] = []
        read_later = self.read_later(self.eqs.passes.index(ps))
        nodes: list[Statement] = list(loads)
        for a in ps.before + ps.after:
            same = None if a.expr.free_symbols & renamed else by_value.get(a.expr)
            if same is not None:
                aliases[a.target] = same.name  # (the same name, or the held one)
            else:
                if a.target in held:
                    renamed.add(a.target)
                    aliases[a.target] = f"{a.target.name}_{ps.name}"
                nodes.append(self.let(aliases.get(a.target, a.target.name), a.expr, aliases))
            array, side = self.array_of(a.target)
            if array is not None and side == "i" and a in ps.after:
                name = aliases.get(a.target, a.target.name)
                nodes += self.store(array, name, read_later)  # (fused only when every particle is active)
                if array.role != "work":
                    checked.append(name)
        nodes += self.check(checked)
        body = tuple(cprint.lines(cprint.statements(nodes, None)))
        return FusedPass(ps.name, body, tuple(nodes)), self.touched

    def __call__(self, ps: Pass) -> _Printed:
        """A pass's parts before fusion; one that visits pairs once also has its
        gather variant printed (for host neighbour lists, which need not be symmetric)."""
        self.touched = {}
        seen: set[sp.Symbol] = set()
        gather = ps.gather_variant if ps.sums_j else ps  # (a pair-once pass has one)
        assert gather is not None
        with self.recording(seen):
            printed = self.print_pass(gather, ps)
        printed.symbols = seen
        if ps.sums_j:
            once_seen: set[sp.Symbol] = set()
            with self.recording(once_seen):
                printed.once = self.once(ps, self.read_later(self.eqs.passes.index(ps)))
            printed.once.symbols = once_seen
        return printed

    def print_pass(self, ps: Pass, listed: Pass) -> _Printed:
        """The loads and body of the loop over i of pass ``ps`` (listed as ``listed``),
        what that loop holds (where a fused pass runs) and the pair function."""
        axes = S.axes(self.eqs.dimension)
        inside = ps.iterate.inside if ps.iterate else ()
        used = self.used(ps)
        if ps.neighbours:  # the pair loop reads positions (and h for the symmetric cutoff)
            for a in axes + (("h",) if ps.neighbours == "symmetric" else ()):
                self.access(self.arrays[a])
        k = self.eqs.passes.index(listed)
        read_later, every = self.read_later(k), self.for_every_particle(k)
        defined = {a.target for a in ps.before + ps.pair + ps.after + inside}
        if ps.iterate:
            defined.add(ps.iterate.unknown)
        if ps.neighbours:
            used |= {sp.Symbol(f"{a}_i", real=True) for a in axes}
        if ps.neighbours in ("gather", "symmetric"):
            used.add(sp.Symbol("h_i", positive=True))
        loaded = self.loaded(used, "i", defined)
        loads = self.loads(loaded, "i")
        # what the loop body over i holds where a fused pass runs, {symbol: its value, or
        # None for a load or the unknown}: with an iteration, `before` is inside its loop
        held = dict.fromkeys(loaded) | {
            a.target: a.expr for a in (() if ps.iterate else ps.before) + inside + ps.after
        }
        if ps.iterate:
            held[ps.iterate.unknown] = None
        before: list[Statement] = [self.let(a.target.name, a.expr) for a in ps.before]
        pair, neighbours = None, list[Statement]()
        if ps.neighbours:
            cut = _Cutoff(None)
            if ps.neighbours == "gather":
                radius = f"const double radius_i = {self.geometry.support} * h_i;"
                before.append(Stmt(radius, defines="radius_i", reads=frozenset({"h_i"})))
                cut = _Cutoff("radius_i", cutoff2="radius_i * radius_i", reads=frozenset({"radius_i"}))
            elif ps.neighbours == "symmetric":
                cut = self.symmetric_cutoff()
            elif ps.neighbours == "radius":
                assert ps.cutoff is not None
                cut = _Cutoff(_c_double(ps.cutoff), cutoff2=_c_double(ps.cutoff**2))
            pair = self.pair_function(f"{self.eqs.name}_{ps.name}_pair", ps, used, defined)
            loop = self.candidate_loop(ps, pair, cut)
            neighbours = [Accumulators(loop.reductions), loop]
        body: list[Statement] = [*before, *neighbours]
        if ps.iterate:
            body = [self.newton(ps, body, read_later)]
        return _Printed(
            ps.name,
            ps.doc,
            ps.neighbours,
            loads,
            body + self.after_nodes(ps, read_later, every),
            held,
            pair,
            self.touched,
            every=every,
        )

    def newton(self, ps: Pass, body: list[Statement], read_later: ReadLater) -> NewtonIteration:
        """The adaptive-h solve around ``body`` (the ``before`` lines and the
        candidate loop): each iteration's ``inside`` gives the residual and slope."""
        it = ps.iterate
        assert it is not None
        array = self.array_at(it.unknown)
        u = it.unknown.name
        stored = [
            (a.target.name, arr) for a in it.inside for arr in [self.array_of(a.target)[0]] if arr is not None
        ]
        stores: list[Statement] = [
            Store(f"p->{array.name}", "i", u),
            Accumulate("finite_check", f"{u} * 0.0"),
        ]
        stores += [node for name, arr in stored for node in self.store(arr, name, read_later)]
        stores += self.check([name for name, arr in stored if arr.role != "work"])
        return NewtonIteration(
            unknown=u,
            initial=f"p->{array.name}[i]",
            residual=it.residual.name,
            slope=it.slope.name,
            max_iterations=it.max_iterations,
            tolerance="ctx->h_tolerance",
            unconverged="ctx->unconverged",
            reductions=tuple(Reduction(a.target.name, "sum") for a in ps.sums)
            + tuple(Reduction(a.target.name, "max") for a in ps.maxima),
            state=tuple(a.target.name for a in it.inside),
            body=tuple(body),
            inside=tuple(Stmt(f"{a.target.name} = {self.expr(a.expr)};") for a in it.inside),
            stores=tuple(stores),
        )


def _kernel_functions(eqs: Equations, printer: SPHCodePrinter) -> list[dict[str, Any]]:
    """The kernel's functions in double, and in float32 for the pairs of a precision build."""
    if not precision.narrowed(eqs.precision):
        return _kernel_variant(eqs, printer, "double", lambda ps: ps.pair + ps.sums + _per_particle(ps))
    # (each in the type of the code that calls it: clang warns of an unused static inline)
    return _kernel_variant(eqs, printer, "double", _per_particle) + _kernel_variant(
        eqs, precision.FloatPrinter(eqs.name), "float", lambda ps: ps.pair + ps.sums + ps.sums_j + ps.maxima
    )


def _per_particle(ps: Pass) -> tuple[Assignment, ...]:
    return ps.before + ps.after + ps.sums_self + (ps.iterate.inside if ps.iterate else ())


def _kernel_variant(
    eqs: Equations, printer: SPHCodePrinter, ctype: str, where: Callable[[Pass], Sequence[Assignment]]
) -> list[dict[str, Any]]:
    tag = "" if ctype == "double" else "_float"
    used: set[type] = set()
    for ps in eqs.passes:
        for a in where(ps):
            used |= {type(f) for f in a.expr.atoms(*(cls for cls, _ in gradient_over_r.SHAPES))}
    out = []
    for cls, suffix in gradient_over_r.SHAPES:
        if cls not in used:
            continue
        pieces = []
        for expr, bound in eqs.kernel_pieces:
            # Factored forms as written ((2 - q)**3, not its expansion): an expanded
            # polynomial loses all its digits near the support edge, where f -> 0.
            names = sp.numbered_symbols("s")
            e = gradient_over_r.shape(cls, expr)
            if e.is_polynomial(Q):  # a product of factors is cheaper and as accurate near q -> support
                factored = sp.factor(e)
                e = factored if sp.count_ops(factored) < sp.count_ops(e) else e
            temps, (body,) = sp.cse(fold_constants(e), symbols=names)
            bases, (body,) = power_bases_to_temporaries([body], names)
            temps += bases
            lines = [f"const {ctype} {t} = {printer.doprint(e)};" for t, e in temps]
            bound_c = precision.literal(_c_double(bound), "mixed" if tag else "double")
            pieces.append((bound_c, lines, printer.doprint(body)))
        out.append(dict(suffix=suffix + tag, pieces=pieces, real=ctype, zero="0.0F" if tag else "0.0"))
    return out


def _tolerance(eqs: Equations) -> float:
    for ps in eqs.passes:
        if ps.iterate:
            return float(ps.iterate.tolerance)
    return 0.0


def _density_outputs(eqs: Equations) -> list[str]:
    """Arrays the first (density) pass writes: what the force stage reads back."""
    first = eqs.passes[0]
    targets = [a.target for a in first.after + (first.iterate.inside if first.iterate else ())]
    names = {a.name for a in eqs.arrays}
    return sorted({t.name[:-2] for t in targets if t.name.endswith("_i") and t.name[:-2] in names})


def _sorted_arrays(eqs: Equations, reads: list[set[str]], density_outputs: list[str]) -> list[str]:
    """Arrays the passes read through the cell-ordered copies: the inputs, and the
    outputs some pass reads back (rho in the force pass, say)."""
    read: set[str] = set().union(*reads)
    return [
        a.name
        for a in eqs.arrays
        if a.role in ("input", "inout")
        or (a.role == "output" and (a.name in read or a.name in density_outputs))
    ]


def _staged_outputs(eqs: Equations, functions: Sequence[PassFunction]) -> tuple[str, ...]:
    """The outputs some pass stores (into ctx->out): staged in cell order by the driver."""
    stored = {ptr.member.removeprefix("ctx->out->") for fn in functions for ptr in fn.pointers if ptr.stored}
    return tuple(a.name for a in eqs.arrays if a.role == "output" and a.name in stored)


def _box(eqs: Equations) -> tuple[list[str], list[str]]:
    """The box's lower corner and size as C literals (zeros: open)."""
    zeros = (0.0,) * eqs.dimension
    return [_c_double(v) for v in (eqs.box_lower or zeros)], [_c_double(v) for v in (eqs.box_size or zeros)]


def _simulation_context(eqs: Equations) -> dict[str, Any]:
    sim = eqs.simulation
    if sim is None:
        return dict(
            simulation=False,
            walls=False,
            dissipation=False,
            evolved=[],
            evolved_inputs=[],
            advanced=[],
            integrator={},
        )
    names = {a.name for a in eqs.arrays}
    evolved = [(f, f"d{f}_dt") for f in ([sim.heat_field] if sim.heat_field else [])]
    if "alpha" in names:
        evolved.append(("alpha", "dalpha_dt"))
    inputs = [f for f, _ in evolved if eqs.array(f).role == "input"]
    axes = S.axes(eqs.dimension)
    box, size = _box(eqs)
    loops = integrator.Integrator(
        tuple(axes),
        tuple(eqs.periodic or (False,) * eqs.dimension),
        tuple(box),
        tuple(size),
        eqs.adaptive,
        sim.walls,
        sim.dissipation is not None,
        tuple(evolved),
    )
    return dict(
        simulation=True,
        integrator=integrator.functions(loops),  # the bodies of its loops' functions
        walls=sim.walls,
        dissipation=sim.dissipation is not None,
        evolved=evolved,
        evolved_inputs=inputs,
        advanced=list(axes) + ["v" + a for a in axes] + inputs,
    )  # (advance writes them)


SCRATCH_FIXED = 13


def render_context(eqs: Equations) -> dict[str, Any]:
    printer = SPHCodePrinter(eqs.name)
    pass_printer = _PassPrinter(eqs, printer)
    density_outputs = _density_outputs(eqs)
    d = eqs.dimension
    info = dict(eqs.info)
    periodic_axes = [a for a, p in zip(S.axes(d), eqs.periodic) if p]
    boundaries = (
        "open"
        if not periodic_axes
        else f"periodic in {', '.join(periodic_axes)}, box lower {list(eqs.box_lower)} "
        f"size {list(eqs.box_size)}"
    )
    sorted_arrays = _sorted_arrays(eqs, pass_printer.reads, density_outputs)
    relative = precision.relative_copies(  # (the float32 scan's copies: docs/precision.md)
        precision.narrowed(eqs.precision), d, tuple(eqs.periodic or ()), eqs.adaptive, eqs.vector
    )
    printed = _fuse_passes(eqs, pass_printer, [pass_printer(ps) for ps in eqs.passes])
    window = driver.subset_window([(ps.neighbours, ps.every) for ps in printed], relative)
    passes = _pass_context(eqs, printed, window)
    cells = CELL_SHAPE[d] if eqs.vector and not eqs.adaptive else (CELL_SPLIT[d], 1)
    staged = _staged_outputs(eqs, passes["pass_ir"])
    the_driver = _driver(eqs, passes, sorted_arrays, density_outputs, relative, staged, window)
    outputs = driver.outputs_pass(eqs.passes, eqs.arrays, density_outputs)
    return dict(
        name=eqs.name,
        NAME=eqs.name.upper(),
        version=__version__,
        dimension=d,
        axes=S.axes(d),
        spec=info.get("spec", "<unknown>"),
        spec_sha256=info.get("spec_sha256", "")[:16] or "n/a",
        kernel=info.get("kernel", ""),
        boundaries=boundaries,
        errors=ERRORS,
        arrays=eqs.arrays,
        # the struct's members in order, with their roles: NAME_FIELDS of the ABI check
        abi_fields=" ".join(
            [f"{a.name}:{a.role}" for a in eqs.arrays if a.role != "work"]
            + [f"{n}:parameter" for n, _ in eqs.runtime_parameters]
        ),
        work_arrays=eqs.arrays_with_role("work"),
        adaptive=eqs.adaptive,
        h_tolerance=repr(_tolerance(eqs)),
        support=_c_double(eqs.kernel_support),
        periodic=[1 if p else 0 for p in eqs.periodic],
        box_lower=_box(eqs)[0],
        box_size=_box(eqs)[1],
        kernel_functions=_kernel_functions(eqs, printer),
        vector=eqs.vector,
        contract=precision.contract_pragma(eqs.precision),  # (FMA: float32 builds only)
        cell_split=cells[0],
        x_split=cells[1],
        **_simulation_context(eqs),
        **_parameter_context(eqs),
        density_outputs=density_outputs,
        ghosts=header_lists(eqs),  # (what a distributed host exchanges: NAME.h's macro lists)
        sorted_arrays=sorted_arrays,
        # the workspace's buffers: the cell list's five, each cell's largest h, each
        # block's largest h and reach, the unconverged flags, the pair-once sums, a
        # subset's three (its indices in cell order, the passive flags, the ranks), and
        # the copies and work arrays
        # (and a subset's window: its cells' spans, its particles; driver.subset_window)
        scratch_slots=SCRATCH_FIXED
        + len(sorted_arrays)
        + len(eqs.arrays_with_role("work"))
        + 2 * relative
        + len(set(staged) - set(sorted_arrays))
        + 2 * window
        + kept.SLOTS * passes["kept_lists"],
        subset_window=window,
        relative_copies=precision.RELATIVE if relative else (),
        relative_pack=precision.pack_table(eqs.name) + _tile_defs(eqs, passes) if relative else "",
        **passes,
        **tiles.context(eqs, passes["pass_ir"], passes["geometry"]),  # (entry points for task-based hosts)
        outputs_pass=outputs,  # (NAME_evaluate_outputs: emitted where it is a full evaluation's)
        evaluate_outputs=driver.evaluate_outputs(the_driver, outputs),
        evaluate_with=driver.evaluate_with(the_driver),
    )


def _driver(
    eqs: Equations,
    passes: dict[str, Any],
    sorted_arrays: list[str],
    density_outputs: list[str],
    relative: bool,
    staged: tuple[str, ...],
    window: bool = False,
) -> driver.Driver:
    """What the driver functions (emit/driver.py) need of the model."""
    calls = tuple(
        driver.PassCall(ps["name"], k == 0, ps["fused"], ps["fused_into"], ps["once"], ps["iterate"])
        for k, ps in enumerate(passes["passes"])
    )
    return driver.Driver(
        eqs.name,
        passes["geometry"],
        eqs.arrays,
        tuple(sorted_arrays),
        tuple(density_outputs),
        calls,
        passes["once_sums"],
        repr(_tolerance(eqs)),
        bool(eqs.runtime_parameters),
        relative,
        staged,
        window,
        passes["kept_lists"],
        passes["kept_plan"] is not None and passes["kept_plan"].tiles,
    )


def _tile_defs(eqs: Equations, passes: dict[str, Any]) -> str:
    """The tiles' type of a float32 3D build (emit/vector_tiles.py), after the scan's tables."""
    fields = vector.tile_fields(passes["pass_ir"], passes["geometry"], passes["kept_plan"])
    return "\n\n" + vector_tiles.tile_defs(eqs.name, max(fields, 1))


def _fuse_passes(eqs: Equations, pass_printer: _PassPrinter, printed: list[_Printed]) -> list[_Printed]:
    """Print each pass marked ``fused_into`` (optimise.fuse_particle_passes) inside
    the loop of the pass before it, against what that loop holds."""
    for k, ps in enumerate(eqs.passes):
        if not ps.fused_into:
            continue
        outer = printed[k - 1]
        with pass_printer.recording(outer.symbols):
            outer.fused = pass_printer.fused(ps, outer.held)
        if outer.once:  # there it runs in the loop after the pairs, with other values held
            with pass_printer.recording(outer.once.symbols):
                outer.once.fused = pass_printer.fused(ps, outer.once.held)
    return printed


def _stores_out(*touched: Touched) -> bool:
    """Whether a loop stores into the caller's arrays (at the particle's input index oi)."""
    return any(holder == "out" for t in touched for holder, _, _ in t.values())


def _with_fused(
    body: Sequence[Statement], fused: tuple[FusedPass, Touched] | None
) -> tuple[tuple[Statement, ...], Touched]:
    """A loop body with the pass fused into it at its end, and what that pass touched."""
    return (tuple(body) + (fused[0],), fused[1]) if fused else (tuple(body), {})


def _pass_functions(eqs: Equations, printed: list[_Printed], window: bool = False) -> list[PassFunction]:
    """The function of each pass (and of its pair-once variant), its fused pass in its loop;
    ``window``: a subset evaluation runs the force stage's per-particle passes over the
    active particles' windows (driver.subset_window), not every particle."""
    context, particles = f"{eqs.name}_context", f"{eqs.name}_particles"
    in_cells = "particles are in cell order here"
    out = []
    for k, ps in enumerate(printed):
        body, fused_touched = _with_fused(ps.body, ps.fused)
        trip = (NEEDED if window and k > 0 and not ps.neighbours else Particles()) if ps.every else SUBSET
        loop = ParticleLoop(
            trip,
            tuple(ps.loads),
            body,
            output_index=_stores_out(ps.touched, fused_touched),
            comment=in_cells if ps.neighbours and ps.neighbours != "all" else None,
        )
        out.append(
            PassFunction(
                f"{eqs.name}_{ps.name}",
                context,
                particles,
                (
                    f"{ps.name}: {comment_text(ps.doc)}",
                    "Returns the sum of 0 * (each result): 0 if all are finite, NaN otherwise.",
                ),
                _PassPrinter.pointer_nodes(ps.touched, fused_touched),
                loop,
                (ps.pair,) if ps.pair else (),
                parameters=_parameters_read(eqs, ps.symbols),
            )
        )
        once = ps.once
        if not once:
            continue
        combine, fused_touched = _with_fused(once.combine[1], once.fused)
        pair_once = PairOnce(
            once.sums,
            ParticleLoop(
                Particles("n"),
                tuple(once.scatter[0]),
                tuple(once.scatter[1]),
                reductions=(),
                schedule="in_region",
                comment=in_cells,
            ),
            ParticleLoop(
                Particles("n"),
                tuple(once.combine[0]),
                combine,
                output_index=_stores_out(once.touched, fused_touched),
            ),
        )
        out.append(
            PassFunction(
                f"{eqs.name}_{ps.name}_once",
                context,
                particles,
                (
                    f"{ps.name}, each pair visited once: pairs j > i (in cell order) add to the sums",
                    "of both particles, each thread into its own copy; the copies are then added in",
                    "thread order, so a result depends on the thread count only at round-off.",
                ),
                _PassPrinter.pointer_nodes(once.touched, fused_touched),
                pair_once,
                (once.pair,),
                parameters=_parameters_read(eqs, once.symbols),
            )
        )
    return out


def _parameters_read(eqs: Equations, seen: set[sp.Symbol]) -> tuple[str, ...]:
    """The run-time parameters a pass function's printed expressions read (recorded by
    _PassPrinter.recording): it declares a local for each and no other, so that no
    local is left unused (-Wunused-variable) whichever lines the printing kept."""
    return tuple(n for n, _ in eqs.runtime_parameters if S.runtime_parameter(n) in seen)


def _parameter_context(eqs: Equations) -> dict[str, Any]:
    """The run-time parameters for the templates: [(name, default as a C literal)]."""
    return dict(parameters=[(n, _c_double(v)) for n, v in eqs.runtime_parameters])


def _pass_context(eqs: Equations, printed: list[_Printed], window: bool = False) -> dict[str, Any]:
    """What the template's skeleton needs of the passes: their names and flags for the
    context struct and the calls, and the printed pass functions."""
    geometry = _PassPrinter.geometry_of(eqs)
    passes = [
        dict(
            name=ps.name,
            fused_into=ps.fused_into,
            iterate=ps.iterate is not None,
            once=out.once is not None,
            fused=out.fused[0].name if out.fused else None,
        )
        for ps, out in zip(eqs.passes, printed)
    ]
    functions = tuple(_pass_functions(eqs, printed, window))
    # (fixed h, 3D, open, double: the density pass keeps the force pass's candidates)
    plan = kept.plan(functions, geometry, precision.narrowed(eqs.precision)) if eqs.vector else None
    lowered = [
        vector.pass_function(vector_newton.pass_function(fn, geometry), geometry, plan)
        if eqs.vector
        else scalar_newton.pass_function(fn, geometry)
        for fn in functions
    ]
    return dict(
        passes=passes,
        once_sums=max((len(out.once.sums) for out in printed if out.once), default=0),
        pass_functions=["\n".join(cprint.pass_function(fn, geometry)) for fn in lowered],
        kept_lists=plan is not None,
        kept_plan=plan,
        kept_per=kept.KEPT_PER,
        # the nodes themselves and the geometry, for the other printers of the loop IR (emit.cuda)
        pass_ir=functions,
        geometry=geometry,
    )


def _symbol_names(eqs: Equations) -> dict[str, bool]:
    """{name: assigned?} of every symbol a pass (or its gather variant) prints."""
    names: dict[str, bool] = {}
    for ps in eqs.passes + tuple(p.gather_variant for p in eqs.passes if p.gather_variant):
        inside = ps.iterate.inside if ps.iterate else ()
        for a in ps.before + ps.pair + ps.sums + ps.sums_j + ps.sums_self + ps.maxima + ps.after + inside:
            names[a.target.name] = True
            for s in a.expr.free_symbols:
                names.setdefault(s.name, False)
    return names


def emit(eqs: Equations) -> EmittedSource:
    spec = dict(eqs.info).get("spec")  # (the errors name the file)
    check_model_name(eqs.name, spec)
    check_field_names(eqs, _symbol_names(eqs), spec)
    check_parameter_names(eqs, spec)
    why = precision_refusal(eqs.precision, eqs.adaptive, eqs.vector)  # (a spec built in Python, too)
    if why:
        raise SpecError(why, file=spec, key="[codegen] precision")
    env = environment()
    try:
        ctx = render_context(eqs)
    except SpecError as e:  # (a constant with no literal: c_double knows no file)
        raise SpecError(e.problem, file=e.file or spec, key=e.key) from None
    return EmittedSource(
        name=eqs.name,
        header=env.get_template("model.h.j2").render(ctx),
        source=env.get_template("model.c.j2").render(ctx),
        cdef=env.get_template("api.h.j2").render(ctx),
        runtime=runtime_header(),
    )


@lru_cache(maxsize=1)
def runtime_header() -> str:
    """The text of l2c_runtime.h: it depends on nothing of a model."""
    template = environment().get_template(f"{RUNTIME_HEADER}.j2")
    return template.render(version=__version__, errors=ERRORS, cell_budget=CELL_BUDGET)
