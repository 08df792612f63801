"""The vectorisable CPU lowering of the loop IR (``[codegen] vector = true``).

Particles are in cell order when the pair passes run, so the candidates of a row of
cells are one contiguous range of j: the innermost loop over them vectorises once
it is branch-free.  This module lowers each :class:`~lagrange2c.emit.loopir.CandidateLoop`
as :func:`lagrange2c.emit.cprint.candidate_loop` does and then rewrites every
innermost loop over j:

* the cutoff (and ``j == i``) becomes a mask instead of a ``continue``;
* the pair function adds into fresh per-pair locals, and the mask selects what each
  accumulator adds (``acc += in ? acc_of_j : 0.0``): a select, not a product, so a
  non-finite value computed for a pair out of reach never reaches a sum;
* ``NAME_SIMD("omp simd reduction(...)")`` before the loop, its reductions those of
  the IR, lets the compiler reassociate the sums (SIMD lanes), nothing else.

Inside the reach every pair's contribution is the scalar path's, bit for bit; only
the order of the sums' additions differs (round-off, see docs/vectorisation.md).
The pair-once loop (each pair adding to particle j's row of a buffer too) is left
scalar: its stores at j would be a scatter.

What the other lowerings build on (emit/vector_newton.py's kept candidates, emit/tiles.py's
image buffers): :class:`Buffer` (the compacted candidates and their pair loop),
:func:`rewrite` (a candidate loop's C nodes as a scan into a buffer, or masked) and
:func:`vector_statements` (a pass's statements with each candidate loop lowered).
"""

from __future__ import annotations

from dataclasses import fields, is_dataclass, replace
from typing import Sequence, cast

from lagrange2c.emit import cprint, kept, precision, vector_tiles
from lagrange2c.emit.loopir import (
    CONTINUE,
    Accumulators,
    Block,
    CandidateLoop,
    For,
    FusedPass,
    Geometry,
    If,
    NewtonIteration,
    Node,
    PairFunction,
    PairOnce,
    PairsCall,
    Param,
    ParticleLoop,
    PassFunction,
    Reduction,
    Statement,
    Stmt,
)

#: what a per-pair local of accumulator NAME is called
SUFFIX = "_of_j"


def simd_macro(g: Geometry) -> str:
    """The model's macro around ``_Pragma`` (defined empty without OpenMP)."""
    return f"{g.name.upper()}_SIMD"


def _clause(reductions: Sequence[Reduction]) -> str:
    ops = {"sum": "+", "max": "max"}
    out = []
    for op in ("sum", "max"):
        names = [r.name for r in reductions if r.op == op]
        if names:
            out.append(f"reduction({ops[op]}:{','.join(names)})")
    return " ".join(out)


def _skips(body: Sequence[Node]) -> tuple[list[str], list[Node]]:
    """The conditions of the ``if (...) continue;`` of a loop body, and the rest."""
    skip = [n for n in body if isinstance(n, If) and n.body == (CONTINUE,) and not n.orelse]
    return [n.cond for n in skip], [n for n in body if n not in skip]


def _mask(conds: Sequence[str]) -> str:
    return " | ".join(f"({c})" for c in conds) or "0"  # (|, not ||: no branch)


def _sum_type(fn: PairFunction) -> str:
    return fn.value_type(fn.reductions[0].name) if fn.reductions else "double"


def _accumulated(
    fn: PairFunction, args: Sequence[str], out: str | None, weight: str | None = None
) -> list[Node]:
    """A call of the pair function adding into fresh per-pair locals, then their
    values added to the accumulators (nothing while the C condition ``out`` holds;
    sums times ``weight``, a C expression of 1.0 or 0.0, where one is given)."""
    local = [
        Stmt(f"{fn.value_type(r.name)} {r.name}{SUFFIX} = {'0.0' if r.op == 'sum' else '-HUGE_VAL'};")
        for r in fn.reductions
    ]
    call = [f"&{p.name}{SUFFIX}" if p.reduction else a for p, a in zip(fn.params, args)]
    nodes: list[Node] = [*local, Stmt("\n".join(cprint.wrapped(f"{fn.name}(", call, ");")))]
    for r in fn.reductions:
        nothing = "0.0" if r.op == "sum" else "-HUGE_VAL"
        value = f"{out} ? {nothing} : {r.name}{SUFFIX}" if out else r.name + SUFFIX
        if r.op == "sum" and weight:
            nodes.append(Stmt(f"{r.name} += {weight} * {value};"))
        elif r.op == "sum":
            nodes.append(Stmt(f"{r.name} += {value};"))
        else:  # (the form gcc recognises as a max reduction; clang 14 does not vectorise it)
            nodes += [
                Stmt(f"const {fn.value_type(r.name)} {r.name}_in = {value};"),
                Stmt(f"{r.name} = {r.name}_in > {r.name} ? {r.name}_in : {r.name};"),
            ]
    return nodes


def _masked(body: tuple[Node, ...], fn: PairFunction) -> tuple[Node, ...]:
    """A loop over j with no cutoff (all pairs but j == i): every candidate computed,
    the mask selecting what it adds."""
    conds, rest = _skips(body)
    call = cprint.pair_call(fn)
    out: list[Node] = []
    for n in rest:
        if isinstance(n, Stmt) and n.text == call:
            out.append(Stmt(f"const int pair_out = {_mask(conds)}; /* j == i: adds nothing */"))
            out += _accumulated(fn, [p.name for p in fn.params], "pair_out")
        else:
            out.append(n)
    return tuple(out)


def called(nodes: object) -> list[PairFunction]:
    """The functions of the :class:`PairsCall` in ``nodes`` (any IR node or tuple of
    them, at any depth), each once, in order."""
    found: dict[PairFunction, None] = {}
    stack = [nodes]
    while stack:
        node = stack.pop()
        if isinstance(node, PairsCall) and node.function:
            found[node.function] = None
        elif isinstance(node, (tuple, list)):
            stack += reversed(node)
        elif is_dataclass(node) and not isinstance(node, (Stmt, PairFunction)):
            stack += reversed([getattr(node, f.name) for f in fields(node)])
    return list(found)


class Buffer:
    """The candidates within reach of particle i, compacted into a local array of
    their j (and their separation on periodic axes, where it depends on the image),
    up to NAME_PAIR_CHUNK of them; then the pair loop over them, vectorised, with no
    lane spent on a candidate out of reach.  The scan stores as little as it can (its
    reach test is a vector loop, its compaction a scalar one, see :meth:`scan_loop`);
    the pair loop recomputes the rest from gathered loads, bit for bit as the scan
    computed it.  The pair loop is one function of the pass (:meth:`function`), called
    where the buffer is full and after the scan: the body is printed once."""

    #: what the pair loop's function says of itself, and how its name ends
    what = (
        "The pairs in the buffer (held of them): the pass's vector loop over them,\n"
        "called where the scan has filled the buffer and after the scan."
    )
    suffix = "s"

    def __init__(self, fn: PairFunction, g: Geometry, keeping: kept.Kept | None = None) -> None:
        self.fn, self.g, self.macro, self.size = fn, g, simd_macro(g), f"{g.name.upper()}_PAIR_CHUNK"
        self.keeping = keeping  # (the density pass: the force pass's candidates kept too, emit/kept.py)
        names = {p.name for p in fn.params}
        self.axes = [a for a in g.axes if "r2" in names or f"d{a}" in names]
        self.kept = [a for a, periodic in zip(g.axes, g.periodic) if periodic and a in self.axes]
        narrowed = any(p.name in ("r2", *(f"d{a}" for a in g.axes)) and "float" in p.ctype for p in fn.params)
        self.relative = precision.relative_copies(narrowed, len(g.axes), g.periodic, g.adaptive, True)

    def declarations(self) -> list[Node]:
        out: list[Node] = [
            Stmt("size_t held = 0; /* candidates in the buffer */"),
            Stmt(f"size_t held_j[{self.size}];"),
        ]
        return out + [Stmt(f"double held_d{a}[{self.size}];") for a in self.kept]

    def flush(self) -> list[Node]:
        return [self.call(), Stmt("held = 0;")]

    def sum_type(self, r: Reduction) -> str:
        """The C type of the accumulator the pair loop adds into (the caller's)."""
        return self.fn.value_type(r.name)

    def origin(self, a: str) -> str:
        """What the pair loop subtracts p_A[j] from on axis A (particle i's position)."""
        return f"{a}_i"

    def _from(self, a: str) -> str:
        """The pair loop's name of :meth:`origin`: x_i, unless the pair function reads an
        x_i of its own while the origin is another (then x_origin)."""
        own = any(p.name == f"{a}_i" for p in self.fn.params)
        return f"{a}_origin" if own and self.origin(a) != f"{a}_i" else f"{a}_i"

    def extra(self) -> list[tuple[Param, str]]:
        """Parameters of the pair loop's function beyond the buffer and the pair's, with
        their argument at the call (none here)."""
        return []

    def _params(self) -> list[tuple[Param, str]]:
        """The pair loop's parameters, each with its argument at the call: the buffer,
        the positions of i and at j (axes not held), the pair function's (less the
        pair's own), :meth:`extra`, the accumulators by pointer."""
        fn = self.fn
        out = [(Param("const size_t", "held"), "held"), (Param("const size_t *const", "held_j"), "held_j")]
        out += [(Param("const double *const", f"held_d{a}"), f"held_d{a}") for a in self.kept]
        gathered = [a for a in self.axes if a not in self.kept]
        out += [(Param("const double", self._from(a)), self.origin(a)) for a in gathered]
        out += [(Param("const double *const", f"p_{a}"), f"p_{a}") for a in gathered]
        local = {"j", "r2", *(f"d{a}" for a in self.g.axes)}
        out += [(p, p.name) for p in fn.params if not p.reduction and p.name not in local]
        out += self.extra()
        out += [
            (Param(f"{self.sum_type(r)} *const", f"total_{r.name}", True), f"&{r.name}")
            for r in fn.reductions
        ]
        unique: dict[str, tuple[Param, str]] = {}
        for p, arg in out:  # (p_x, or x_i where it is the origin, may be the pair function's too)
            unique.setdefault(p.name, (p, arg))
        return list(unique.values())

    def function(self) -> PairFunction:
        """``NAME_PASS_pairs``: the pair loop over the buffer, the accumulators read
        from their pointers and written back around it (inlined like the pair function:
        the additions and their order are those of the loop printed in place)."""
        fn = self.fn
        sums = [(r.name, self.sum_type(r)) for r in fn.reductions]
        body = cprint.through_pointers(sums, cprint.lines(self.pair_loop()))
        params = tuple(p for p, _ in self._params())
        name = fn.name + self.suffix + ("_held" if self.kept else "")  # (a tile's buffer holds none)
        if any(self.sum_type(r) != fn.value_type(r.name) for r in fn.reductions):
            name += "_double"  # (a tile's sums, in a float build)
        if any(self._from(a) != f"{a}_i" for a in self.axes):
            name += "_images"  # (a tile's, whose pair function reads x_i too)
        return PairFunction(name, params, tuple(body), fn.reductions, self.what)

    def call(self) -> PairsCall:
        pairs = self.function()
        return PairsCall(cprint.pair_call(pairs, [arg for _, arg in self._params()]), function=pairs)

    def before(self) -> list[Node]:
        """Lines of the pair loop after the separations, before the call."""
        return []

    def weight(self) -> str | None:
        """A C expression of 1.0 or 0.0 that weighs each pair's sums (see _accumulated)."""
        return None

    def pair_loop(self) -> list[Node]:
        """The vector pair loop over the buffer (:meth:`before`, :meth:`weight`)."""
        before, weight = self.before(), self.weight()
        body: list[Node] = [Stmt("const size_t j_k = held_j[kh];")]
        names = {p.name for p in self.fn.params}
        for a in self.axes:  # (formed in double, narrowed by the declaration in a float build)
            value = f"held_d{a}[kh]" if a in self.kept else f"{self._from(a)} - p_{a}[j_k]"
            ctype = self.fn.value_type(f"d{a}") if f"d{a}" in names else "double"
            body.append(Stmt(f"const {ctype} d{a}_k = {value};"))
        if "r2" in names:
            r2 = " + ".join(f"d{a}_k * d{a}_k" for a in self.g.axes)
            body.append(Stmt(f"const {self.fn.value_type('r2')} r2_k = {r2};"))
        local = {"j", "r2", *(f"d{a}" for a in self.g.axes)}
        args = [f"{p.name}_k" if p.name in local else p.name for p in self.fn.params]
        body += [*before, *_accumulated(self.fn, args, None, weight)]
        return [
            Stmt(f'{self.macro}("omp simd {_clause(self.fn.reductions)}")'),
            For("size_t kh = 0", "kh < held", "++kh", tuple(body)),
        ]

    def scan(self, body: tuple[Node, ...]) -> tuple[Node, ...]:
        """A loop body over candidates j: j kept (branch-free) when within reach, the
        buffer's pair loop run when it is full (the fallback for a loop whose bounds
        :meth:`scan_loop` is not given: one not made by loopir.counted)."""
        conds, rest = _skips(body)
        call = cprint.pair_call(self.fn)
        out: list[Node] = []
        for n in rest:
            if isinstance(n, Stmt) and n.text == call:
                out += [Stmt("held_j[held] = j;"), *(Stmt(f"held_d{a}[held] = d{a};") for a in self.kept)]
                out.append(Stmt(f"held += !({_mask(conds)}); /* kept if within reach */"))
                out.append(If(f"held == {self.size}", tuple(self.flush())))
            else:
                out.append(n)
        return tuple(out)

    def scan_loop(self, loop: For) -> list[Node]:
        """The loop over candidates in blocks of SCAN (in 3D): per block, a vector loop computes
        which are within reach (and their j, and separations kept) into small arrays,
        then a scalar loop with no arithmetic and no branch compacts them into the
        buffer.  (Scalar, the scan was most of the 3D force stage: gcc leaves a loop
        with a store at a data-dependent index, and the flush inside it, unvectorised.)"""
        if loop.bounds is None or len(self.g.axes) < 3:  # (1D, 2D: measured slower)
            return [replace(loop, body=self.scan(loop.body))]
        var, begin, end = loop.bounds
        if self.relative and (var, begin) == ("j", "row_begin"):  # (a row of cprint's cell list)
            relative = self.relative_scan(loop)
            if relative:
                return relative
        conds, rest = _skips(loop.body)
        call = cprint.pair_call(self.fn)
        # (a range of j: the compaction forms j again, rather than storing it in the vector
        # loop and loading it back, one store and one load a candidate fewer; host lists
        # load j from theirs)
        ranged = var == "j"
        j_of_ks = "scan_0 + ks" if ranged else "scan_j[ks]"
        keep = [] if ranged else [Stmt("scan_j[ks] = j;")]
        keep += [Stmt(f"scan_in[ks] = !({_mask(conds)}); /* kept if within reach */")]
        keep += [Stmt(f"scan_d{a}[ks] = d{a};") for a in self.kept]
        reach = [n for n in rest if not (isinstance(n, Stmt) and n.text == call)]
        compact = [Stmt(f"held_j[held] = {j_of_ks};")]
        compact += [Stmt(f"held_d{a}[held] = scan_d{a}[ks];") for a in self.kept]
        loop_k = For("size_t ks = 0", "ks < scan_n", "++ks", (*compact, Stmt("held += scan_in[ks];")))
        compaction: list[Node] = [loop_k]
        keep_before: list[Node] = []
        if self.keeping and (var, begin) == ("j", "row_begin"):  # (the cell list's rows)
            keeping = self.keeping, self.g, self.size, SCAN
            keep_before, reach, compaction = kept.record_block(*keeping, reach, loop_k)
        first = Stmt(f"const size_t {var} = scan_0 + ks;")
        block: list[Node] = [
            Stmt(f"const size_t scan_n = {end} - scan_0 < {SCAN} ? {end} - scan_0 : {SCAN};"),
            Stmt(f"size_t scan_in[{SCAN}];" if ranged else f"size_t scan_j[{SCAN}], scan_in[{SCAN}];"),
            *(Stmt(f"double scan_d{a}[{SCAN}];") for a in self.kept),
            *([Stmt(f"size_t scan_kf[{SCAN}];")] if keep_before else []),
            If(f"held > {self.size} - {SCAN}", tuple(self.flush())),
            *keep_before,
            Stmt(f'{self.macro}("omp simd")'),
            For("size_t ks = 0", "ks < scan_n", "++ks", (first, *reach, *keep)),
            *compaction,
        ]
        step = f"scan_0 += {SCAN}"
        return [For(f"size_t scan_0 = {begin}", f"scan_0 < {end}", step, tuple(block), loop.comment)]

    def relative_scan(self, loop: For) -> list[Node] | None:
        """:meth:`scan_loop` over a row of cells on the float32 copies of a float
        build (emit/precision.py, RELATIVE): x from its power-of-two multiple (exact)
        and the rest, y and z relative to the row's cell, whose lower edge is
        subtracted from particle i's in double once per row; 8 float lanes.  Only
        which candidates are within reach is decided here, to float32's round-off of
        the cell-relative offsets (run/precision.py refuses a state where that is
        more than SCAN_TOL of a reach); the pair loop forms the separations of those
        kept in double, as before.  Every block is a full SCAN (the copies are
        padded, ks >= scan_n masked): with a variable trip the last, partial block
        of each row ran in the scalar epilogue, and the float scan was slower than
        the double one.  The flags are the bits of one int (no store and reload of
        an array between the two loops; each bit a load from NAME_BIT: a shift by
        the lane's ks made the SSE2 build 1.3x slower), compacted 8 at a time by a
        table (precision.pack_table; 0.9 of the time of one candidate at a time).  None
        where a cutoff line reads another array at j than h (the double scan then)."""
        assert loop.bounds is not None
        var, begin, end = loop.bounds
        conds, rest = _skips(loop.body)
        reach = [n for n in rest if isinstance(n, Stmt) and n.text != cprint.pair_call(self.fn)]
        d = len(self.g.axes)
        cut = [precision.float_cutoff_line(n.text) for n in reach[d + 1 :]]
        lines = [line for line in cut if line is not None]
        if len(lines) < len(cut) or not all(n.text.startswith("const double d") for n in reach[:d]):
            return None
        if not all(c == "j == i" or c.startswith("r2 >= ") for c in conds):
            return None
        NAME = self.g.name.upper()
        out = ["ks >= scan_n"]
        out += ["ks == scan_self" if c == "j == i" else f"r2 >= (float)({c[6:]})" for c in conds]
        body = [
            Stmt(f"const size_t {var} = scan_0 + (size_t)ks;"),
            Stmt("const float dx = (rel_x_i_hi - rel_x_hi[j]) + (rel_x_i_lo - rel_x_lo[j]);"),
            *(Stmt(f"const float d{a} = rel_{a}_row - rel_{a}[j];") for a in self.g.axes[1:]),
            Stmt(f"const float r2 = {' + '.join(f'd{a} * d{a}' for a in self.g.axes)};"),
            *map(Stmt, lines),
            Stmt(f"scan_mask |= -(unsigned int)!({_mask(out)}) & {NAME}_BIT[ks]; /* kept if within reach */"),
        ]
        table = f"{NAME}_PACK[(scan_mask >> k8) & 255u]"
        store = "held_j[held + (size_t)q] = scan_0 + (size_t)(k8 + pack[q]);"
        compact = (
            Stmt(f"const unsigned char *const pack = {table};"),
            Stmt(f"for (int q = 0; q < 8; ++q)\n{cprint.INDENT}{store}"),
            Stmt("held += pack[8];"),
        )
        left = f"{end} - scan_0"
        block: list[Node] = [Stmt(f"const int scan_n = (int)({left} < {SCAN} ? {left} : {SCAN});")]
        if "j == i" in conds:
            here = f"i >= scan_0 && i - scan_0 < {SCAN}"
            block.append(Stmt(f"const int scan_self = {here} ? (int)(i - scan_0) : -1;"))
        block += [
            Stmt("unsigned int scan_mask = 0; /* bit ks: candidate scan_0 + ks is within reach */"),
            If(f"held > {self.size} - {SCAN}", tuple(self.flush())),
            Stmt(f'{self.macro}("omp simd reduction(|:scan_mask)")'),
            For("int ks = 0", f"ks < {SCAN}", "++ks", tuple(body)),
            For("int k8 = 0", f"k8 < {SCAN}", "k8 += 8", compact, "8 at a time (precision.pack_table)"),
        ]
        used = [r for r in precision.RELATIVE if r != "rel_h" or any("rel_h[" in line for line in lines)]
        row: list[Node] = [Stmt(f"const float *const {r} = ctx->{r}; /* (NULL: host lists) */") for r in used]
        row.append(Stmt("const float rel_x_i_hi = rel_x_hi[i], rel_x_i_lo = rel_x_lo[i];"))
        for k, a in enumerate(self.g.axes[1:], 1):
            edge = f"c->lo[{k}] + (double)o[{k}] * c->width[{k}]"
            row.append(Stmt(f"const float rel_{a}_row = (float)({a}_i - ({edge}));"))
        step = f"scan_0 += {SCAN}"
        return [*row, For(f"size_t scan_0 = {begin}", f"scan_0 < {end}", step, tuple(block), loop.comment)]


#: the candidates a block of the scan holds (at most NAME_PAIR_CHUNK)
SCAN = 16
# (the float32 scan reads whole blocks: its copies are padded by at least one; its
# flags are the bits of an unsigned int, compacted 8 at a time)
assert precision.RELATIVE_PAD >= SCAN and SCAN <= 32 and SCAN % 8 == 0


def rewrite(nodes: Sequence[Node], fn: PairFunction, buffer: Buffer | None, macro: str) -> list[Node]:
    """``nodes`` with every loop that calls ``fn`` rewritten: a scan into ``buffer``,
    or (None) masked and marked ``omp simd``."""
    call = cprint.pair_call(fn)
    out: list[Node] = []
    for n in nodes:
        if isinstance(n, For) and any(isinstance(b, Stmt) and b.text == call for b in n.body):
            if buffer:
                out += buffer.scan_loop(n)
            else:
                pragma = Stmt(f'{macro}("omp simd {_clause(fn.reductions)}")')
                out += [pragma, replace(n, body=_masked(n.body, fn))]
        elif isinstance(n, (For, Block)):
            out.append(replace(n, body=tuple(rewrite(n.body, fn, buffer, macro))))
        elif isinstance(n, If):
            body, orelse = rewrite(n.body, fn, buffer, macro), rewrite(n.orelse, fn, buffer, macro)
            out.append(replace(n, body=tuple(body), orelse=tuple(orelse)))
        else:
            out.append(n)
    return out


def vectorisable(loop: CandidateLoop) -> bool:
    """Whether the candidate loop is lowered for the vectoriser: not the pair-once loop
    (its stores at j would be a scatter)."""
    return not loop.pair_once and not any(p.name == "mine" for p in loop.body.function.params)


def candidate_loop(loop: CandidateLoop, g: Geometry, keep: kept.Role | None = None) -> list[Node]:
    """The C of a candidate loop for the vectoriser: with a cutoff, a scan of the
    candidates into a buffer and a vector loop over those within reach; without (all
    pairs), one vector loop, masked.  ``keep``: the pass's part in the kept lists
    (emit/kept.py), if it has one."""
    nodes = cprint.candidate_loop(loop, g)
    if not vectorisable(loop):
        return nodes
    fn = loop.body.function
    if loop.body.cutoff2 is None:
        return rewrite(nodes, fn, None, simd_macro(g))
    records = keep is not None and keep.records(loop)
    # (a float32 build's lists are its tiles', emit/kept.py: its scans keep none)
    buffer = Buffer(fn, g, keep.plan if keep and records and not keep.plan.tiles else None)
    rewritten = rewrite(nodes, fn, buffer, simd_macro(g))
    tile = _tile(loop, g, kept.tile_keep(keep, loop))
    if tile:  # (the cell list's rows: the tile of i's group where there is one)
        rewritten = cprint.cells_branch(rewritten, tile.branch)
    if keep and records:
        rewritten = kept.recording(keep.plan, rewritten)
    elif keep and keep.reads(loop):
        rewritten = kept.reading(keep.plan, rewritten, buffer.flush())
    body = buffer.declarations() + rewritten + buffer.flush()[:-1]
    if keep and records:
        body += kept.recorded()
    return [Block(tuple(body), "the candidates within reach, buffered for the vector loop")]


def _tile(
    loop: CandidateLoop, g: Geometry, keep: vector_tiles.TileKeep | None = None
) -> vector_tiles.Tile | None:
    """The tile of a float32 3D build's candidate loop over the cell list (emit/vector_tiles.py),
    or None where its scan stays per particle (no float scan, or an array read otherwise)."""
    fn, body = loop.body.function, loop.body
    names = {p.name for p in fn.params}
    narrowed = any(p.name in ("r2", *(f"d{a}" for a in g.axes)) and "float" in p.ctype for p in fn.params)
    if not (precision.relative_copies(narrowed, len(g.axes), g.periodic, g.adaptive, True) and body.cutoff2):
        return None
    lines = [precision.float_cutoff_line(line) for line in body.cutoff_lines]
    arrays = vector_tiles.tile_arrays(fn)
    if arrays is None or any(line is None for line in lines) or not {"dx", "dy", "dz"} & names:
        return None
    conds = (["j == i"] if body.skip_self else []) + [f"r2 >= {body.cutoff2}"]
    kept = [line for line in lines if line is not None]
    return vector_tiles.Tile(fn, g, arrays, kept, conds, _accumulated, _clause(fn.reductions), keep)


def vector_statements(
    nodes: Sequence[Statement], g: Geometry, keep: kept.Role | None = None
) -> tuple[Statement, ...]:
    """The statements with each candidate loop replaced by its vector C nodes (which
    cprint.statements passes through as they are)."""
    out: list[Statement] = []
    single = {
        r.name
        for n in nodes
        if isinstance(n, CandidateLoop) and _sum_type(n.body.function) == "float"
        for r in n.body.function.reductions
    }
    for n in nodes:
        if isinstance(n, Accumulators) and single.issuperset(r.name for r in n.reductions):
            # (precision = "single": the sums over pairs in float32 too)
            out += [Stmt(f"float {r.name} = {r.init};") for r in n.reductions]
        elif isinstance(n, CandidateLoop):
            out += cast(list[Statement], candidate_loop(n, g, keep))  # (no Directive among them)
        elif isinstance(n, NewtonIteration):
            out.append(replace(n, body=vector_statements(n.body, g)))
        elif isinstance(n, FusedPass) and n.nodes:
            out.append(replace(n, nodes=vector_statements(n.nodes, g)))
        else:
            out.append(n)
    return tuple(out)


def _particle_loop(loop: ParticleLoop, g: Geometry, keep: kept.Role | None = None) -> ParticleLoop:
    return replace(loop, body=vector_statements(loop.body, g, keep))


def pass_function(fn: PassFunction, g: Geometry, plan: kept.Kept | None = None) -> PassFunction:
    """The pass with its candidate loops lowered for the vectoriser (print it with
    cprint.pass_function); ``plan``: the build's kept lists (emit/kept.py), if any."""
    if isinstance(fn.loop, PairOnce):
        loop: ParticleLoop | PairOnce = replace(
            fn.loop, scatter=_particle_loop(fn.loop.scatter, g), combine=_particle_loop(fn.loop.combine, g)
        )
    else:
        loop = _particle_loop(fn.loop, g, kept.Role(plan, fn.name) if plan else None)
    tiles = [t.variant for t in (_tile(c, g) for c in _candidate_loops(fn)) if t]
    pairs = fn.pair_functions + tuple(dict.fromkeys(tiles))
    return replace(fn, loop=loop, pair_functions=pairs + tuple(f for f in called(loop) if f not in pairs))


def _candidate_loops(fn: PassFunction) -> list[CandidateLoop]:
    loops = [fn.loop] if isinstance(fn.loop, ParticleLoop) else []
    return [n for lp in loops for n in lp.body if isinstance(n, CandidateLoop) and vectorisable(n)]


def tile_fields(fns: Sequence[PassFunction], g: Geometry, plan: kept.Kept | None = None) -> int:
    """The most float arrays a tile of these passes holds (0: no tiles; ``plan``: the kept
    lists, whose density tile holds h for the force cutoff)."""
    tiles = (
        _tile(c, g, kept.tile_keep(kept.Role(plan, fn.name) if plan else None, c))
        for fn in fns
        for c in _candidate_loops(fn)
    )
    return max((t.size for t in tiles if t), default=0)
