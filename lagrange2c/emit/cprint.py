"""Lowering and printing of the loop IR (:mod:`lagrange2c.emit.loopir`) as C99.

``candidate_loop`` lowers a :class:`~lagrange2c.emit.loopir.CandidateLoop` to C nodes
for the model's geometry (host lists, rows of cells with their periodic images,
layers of cells); ``statements`` lowers the per-particle nodes (loads, stores,
reductions, the Newton iteration, fused passes), ``particle_loop`` and
``pass_function`` the loops over particles and the function of a pass (OpenMP
for the threads); ``lines`` prints C nodes; ``pair_function`` and ``pair_call``
print the one body of a pass and its calls.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace

from lagrange2c.emit.loopir import (
    CONTINUE,
    Accumulate,
    Accumulators,
    Block,
    CandidateLoop,
    CombineSums,
    Directive,
    For,
    FusedPass,
    Geometry,
    If,
    Load,
    NewtonIteration,
    Node,
    PairBody,
    PairFunction,
    PairOnce,
    ParticleLoop,
    Particles,
    PassFunction,
    Pointer,
    ScatterSums,
    Statement,
    Stmt,
    Store,
    Sweep,
    Validate,
    counted,
)
from lagrange2c.ir.symbols import RUNTIME_PREFIX

INDENT = "    "


def lines(nodes: Sequence[Node], depth: int = 0) -> list[str]:
    """The C text of ``nodes``, one string per line, indented ``depth`` levels."""
    pad, out = INDENT * depth, []
    for node in nodes:
        if isinstance(node, Directive):
            out.append(node.text)
        elif isinstance(node, Stmt):
            out += [pad + line for line in node.text.splitlines()]
        elif isinstance(node, If) and node.body == (CONTINUE,) and not node.orelse:
            out.append(f"{pad}if ({node.cond}) continue;")
        else:
            head = {Block: "{{", For: "for ({0.init}; {0.cond}; {0.step}) {{", If: "if ({0.cond}) {{"}[
                type(node)
            ].format(node)
            out.append(pad + head + (f" /* {node.comment} */" if node.comment else ""))
            out += lines(node.body, depth + 1)
            if isinstance(node, If) and node.orelse:
                out.append(pad + "} else {")
                out += lines(node.orelse, depth + 1)
            out.append(pad + "}")
    return out


def wrapped(head: str, items: list[str], tail: str, width: int = 100) -> list[str]:
    """head + items joined by commas + tail, as lines of at most ``width`` characters
    (continuations aligned under the first item)."""
    out, line = [], head
    for k, item in enumerate(items):
        piece = item + ("," if k < len(items) - 1 else tail)
        if len(line) + len(piece) + 1 > width and line.strip() and line != head:
            out.append(line.rstrip())
            line = " " * len(head)
        line += piece + " "
    return out + [line.rstrip()]


def pair_function(fn: PairFunction) -> list[str]:
    params = [f"{p.ctype} {p.name}" for p in fn.params]
    doc = (
        fn.comment
        or "One pair (i, j) within the cutoff: the body that every candidate loop of the pass calls."
    )
    return (
        comment(doc.splitlines())
        + wrapped(f"L2C_PAIR_FUNCTION void {fn.name}(", params, ")")
        + ["{"]
        + [INDENT + line for line in fn.body]
        + ["}"]
    )


def pair_call(fn: PairFunction, args: list[str] | None = None) -> str:
    """The call of ``fn``: its parameters' names (reductions by address), or ``args``."""
    if args is None:
        args = [("&" if p.reduction else "") + p.name for p in fn.params]
    return "\n".join(wrapped(f"{fn.name}(", args, ");"))


def through_pointers(sums: Sequence[tuple[str, str]], body: Sequence[str]) -> list[str]:
    """``body`` between reading each sum (name, C type) from its pointer ``total_NAME``
    into a local and writing it back: a buffered pair loop's function (emit/vector.py)."""
    return [
        *(f"{ctype} {name} = *total_{name};" for name, ctype in sums),
        *body,
        *(f"*total_{name} = {name};" for name, _ in sums),
    ]


def pair_body(body: PairBody, g: Geometry, images: bool) -> list[Node]:
    """Candidate j of particle i.  images: the cell list's loops know which image of
    the box each cell lies in (x_img is x_i less its shift), so a periodic axis needs
    no minimum image per pair; host lists and the all-pairs loop take it with a floor."""
    out: list[Node] = [If("j == i", (CONTINUE,))] if body.skip_self else []
    for a, periodic, size in zip(g.axes, g.periodic, g.box_size):
        if periodic and images:
            out.append(Stmt(f"const double d{a} = {a}_img - p_{a}[j];"))
        elif periodic:
            out += [
                Stmt(f"double d{a} = {a}_i - p_{a}[j];"),
                Stmt(f"d{a} -= {size} * floor(d{a} / {size} + 0.5);"),
            ]
        else:
            out.append(Stmt(f"const double d{a} = {a}_i - p_{a}[j];"))
    out.append(Stmt(f"const double r2 = {' + '.join(f'd{a} * d{a}' for a in g.axes)};"))
    out += [Stmt(line) for line in body.cutoff_lines]
    if body.cutoff2:
        out.append(If(f"r2 >= {body.cutoff2}", (CONTINUE,)))
    return out + [Stmt(pair_call(body.function))]


def _image(g: Geometry, k: int) -> list[Node]:
    """x_img etc. of the cells at unwrapped coordinate o[k] on a periodic axis."""
    if not g.periodic[k]:
        return []
    a = g.axes[k]
    return [Stmt(f"const double {a}_img = {a}_i - l2c_image_shift(geometry, c, {k}, o[{k}]);")]


def _first_j(begin: str, once: bool) -> str:
    return f"{begin} > i ? {begin} : i + 1" if once else begin


def _row_range(loop: CandidateLoop, g: Geometry, first: str, last: str, row: str | None) -> tuple[Node, ...]:
    """The candidates of the cells ``first`` .. ``last`` along x of the row of cells o:
    one contiguous range of j (or one per image of the box they pass through, x
    periodic).  ``row``: the index of the row's cell 0 (x open), or None to declare it."""
    pair = tuple(pair_body(loop.body, g, images=True))
    if g.periodic[0]:
        return (
            Stmt("size_t seg_begin[3], seg_end[3];"),
            Stmt("double seg_shift[3];"),
            Stmt(
                f"const int nseg = l2c_row_images(geometry, c, o, {first}, {last}, "
                "seg_begin, seg_end, seg_shift);"
            ),
            For(
                "int s = 0",
                "s < nseg",
                "++s",
                (
                    Stmt("const double x_img = x_i - seg_shift[s];"),
                    counted("j", _first_j("seg_begin[s]", loop.pair_once), "seg_end[s]", pair),
                ),
            ),
        )
    open_row = "const size_t row = l2c_row_offset(geometry, c, o); /* x open: the row is one range */"
    declare = () if row else (Stmt(open_row),)
    row = row or "row"
    return (
        *declare,
        Stmt(
            f"const size_t row_begin = c->start[{row} + (size_t){first}], "
            f"row_end = c->start[{row} + (size_t){last} + 1];"
        ),
        counted("j", _first_j("row_begin", loop.pair_once), "row_end", pair),
    )


def _rows(loop: CandidateLoop, g: Geometry) -> list[Node]:
    """The rows of cells along x within the range, each one contiguous range of j (or
    one per image of the box it passes through, x periodic)."""
    inner = _row_range(loop, g, "first[0]", "last[0]", None)
    for k in range(len(g.axes) - 1, 0, -1):
        inner = (
            For(f"o[{k}] = first[{k}]", f"o[{k}] <= last[{k}]", f"++o[{k}]", tuple(_image(g, k)) + inner),
        )
    return [Stmt("o[0] = 0;"), *inner]


#: the head of either layered walk
_LAYERED = (
    Stmt(
        "/* h varies strongly: visit only cells that some kernel of the pair can reach.\n"
        " * The distance to a cell is a sum over axes, so each layer's share is added\n"
        " * once, and a layer already out of reach is skipped whole. */"
    ),
    Stmt("const double bound2 = reach_i * reach_i;"),
)


def _cell_test(loop: CandidateLoop, g: Geometry) -> tuple[Node, ...]:
    """The layered walk's test of cell k0 of the row (d2_0: its distance) against the
    larger of h_i and its largest h, then its candidates."""
    return (
        Stmt("const size_t cell = row_first + (size_t)k0; /* (no division per cell) */"),
        Stmt("const double h_cell = c->hmax[cell] > h_i ? c->hmax[cell] : h_i;"),
        Stmt(f"const double reach_cell = {g.support} * h_cell;"),
        If("d2_0 >= reach_cell * reach_cell", (CONTINUE,)),
        counted(
            "j",
            _first_j("c->start[cell]", loop.pair_once),
            "c->start[cell + 1]",
            tuple(pair_body(loop.body, g, True)),
        ),
    )


def _row_cells(loop: CandidateLoop, g: Geometry, outer2: str | None) -> tuple[Node, ...]:
    """A row of cells along x in the layered walk: only the runs of cells that some
    kernel of their block reaches (l2c_row_runs_at, taken once for the row of blocks),
    and of those the cells within the particle's own reach as one range of j
    (l2c_row_within: every one of them passes the test per cell); each other cell
    tested.  What is skipped the test per cell would skip too (a nearer bound, a
    larger h), and the cells are visited in the same order, so the pairs and their
    order are those of the test per cell alone.  ``outer2``: "d2_1" (the rows' share
    of the distance) or None (one axis)."""
    outer = f"{outer2} + " if outer2 else ""
    wrap = (
        "o[0] < 0 ? o[0] + c->n[0] : (o[0] >= c->n[0] ? o[0] - c->n[0] : o[0])" if g.periodic[0] else "o[0]"
    )
    cell = (
        If(
            "o[0] >= within_first && o[0] <= within_last",
            (
                *_row_range(loop, g, "o[0]", "within_last", "row_first"),
                Stmt("o[0] = within_last;"),
                CONTINUE,
            ),
            comment="the cells within the particle's own reach: one range",
        ),
        Stmt(f"const long k0 = {wrap}; /* the real cell along x */"),
        Stmt(f"const double d2_0 = {outer}l2c_layer_distance2(geometry, c, 0, pos_i[0], o[0]);"),
        If("d2_0 >= bound2", (CONTINUE,)),
        *_image(g, 0),
        *_cell_test(loop, g),
    )
    return (
        Stmt("const size_t row_first = l2c_row_offset(geometry, c, o); /* the row's cell 0 */"),
        Stmt(
            "const int runs = l2c_row_runs_at(geometry, c, pos_i, o, first[0], last[0], "
            f"{g.support}, h_i, bound2, &row_runs);"
        ),
        *((If("runs == 0", (CONTINUE,)),) if outer2 else ()),
        Stmt("long within_first, within_last;"),
        Stmt(
            f"l2c_row_within(geometry, c, pos_i[0], {outer2 or '0.0'}, own2, "
            "first[0], last[0], &within_first, &within_last);"
        ),
        For(
            "int q = 0",
            "q < runs",
            "++q",
            (For("o[0] = row_runs.from[q]", "o[0] <= row_runs.to[q]", "++o[0]", cell),),
        ),
    )


def _layers(loop: CandidateLoop, g: Geometry) -> list[Node]:
    """Cells visited layer by layer, a layer out of reach skipped whole, each row of
    cells along x as ``_row_cells`` walks it.  In 3D the rows along x are a few cells
    long and a row's fixed work (its row of blocks' runs, its range within the own
    reach) cost more than the tests it saves (Sedov 3D n = 24: the forces stage 12 %
    slower; docs/block_steps.md, session 18): there each run is tested in each row
    (``_layers_by_rows``)."""
    d = len(g.axes)
    if d == 3:
        return _layers_by_rows(loop, g)
    inner = _row_cells(loop, g, "d2_1" if d > 1 else None)
    for k in range(1, d):
        outer = f"d2_{k + 1} + " if k < d - 1 else ""
        share = f"const double d2_{k} = {outer}l2c_layer_distance2(geometry, c, {k}, pos_i[{k}], o[{k}]);"
        inner = (
            For(
                f"o[{k}] = first[{k}]",
                f"o[{k}] <= last[{k}]",
                f"++o[{k}]",
                (
                    Stmt(share),
                    If(f"d2_{k} >= bound2", (CONTINUE,)),
                    *_image(g, k),
                    *inner,
                ),
            ),
        )
    return [
        *_LAYERED,
        Stmt(f"const double reach_own = {g.support} * h_i;"),
        Stmt("const double own2 = reach_own * reach_own < bound2 ? reach_own * reach_own : bound2;"),
        Stmt("l2c_row_runs row_runs = { -1, { 0 }, { 0 }, { 0 } }; /* (none yet) */"),
        *inner,
    ]


def _block_skip(g: Geometry, outer: str) -> list[Node]:
    """The innermost layer's cells, L2C_BLOCK at a time: where no kernel of their block
    (its largest h, c->block_hmax) reaches the run of them in this row, the run is
    skipped whole.  In a blast a particle beside the hot centre has the centre's reach
    (l2c_reach_at): Sedov 2D visited ~700 cells a particle this way to pair in ~40.
    What it skips the test per cell would skip too (a nearer bound, a larger h), so
    the pairs and their order are the same."""
    wrap = (
        "o[0] < 0 ? o[0] + c->n[0] : (o[0] >= c->n[0] ? o[0] - c->n[0] : o[0])" if g.periodic[0] else "o[0]"
    )
    return [
        Stmt(f"const long k0 = {wrap}; /* the real cell along x */"),
        If(
            "c->block_hmax && (o[0] == first[0] || k0 % L2C_BLOCK == 0)",
            (
                Stmt("const long block_end = (k0 / L2C_BLOCK + 1) * L2C_BLOCK;"),
                Stmt("long run_last = o[0] + (block_end < c->n[0] ? block_end : c->n[0]) - k0 - 1;"),
                Stmt("if (run_last > last[0]) run_last = last[0];"),
                Stmt("const double h_block = c->block_hmax[block_row + (size_t)(k0 / L2C_BLOCK)];"),
                Stmt(f"const double reach_block = {g.support} * (h_block > h_i ? h_block : h_i);"),
                If(
                    f"{outer}l2c_run_distance2(geometry, c, 0, pos_i[0], o[0], run_last) "
                    ">= reach_block * reach_block",
                    (Stmt("o[0] = run_last;"), CONTINUE),
                ),
            ),
            comment="a block's run of this row that no kernel of the block reaches: skipped",
        ),
    ]


def _layers_by_rows(loop: CandidateLoop, g: Geometry) -> list[Node]:
    """Cells visited layer by layer, a layer out of reach skipped whole, and along x
    a block's run of cells out of reach of its largest h (``_block_skip``): the walk
    of 3D, whose rows of cells are short (``_layers``)."""
    d = len(g.axes)
    inner: tuple[Node, ...] = _cell_test(loop, g)
    for k in range(d):
        outer = f"d2_{k + 1} + " if k < d - 1 else ""
        loop_k = For(
            f"o[{k}] = first[{k}]",
            f"o[{k}] <= last[{k}]",
            f"++o[{k}]",
            (
                *(_block_skip(g, outer) if k == 0 else ()),
                Stmt(
                    f"const double d2_{k} = {outer}l2c_layer_distance2(geometry, c, {k}, pos_i[{k}], o[{k}]);"
                ),
                If(f"d2_{k} >= bound2", (CONTINUE,)),
                *_image(g, k),
                *inner,
            ),
        )
        inner = (
            (
                Stmt("const size_t row_first = l2c_row_offset(geometry, c, o); /* the row's cell 0 */"),
                Stmt("const size_t block_row = c->block_hmax ? l2c_block_row(geometry, c, o) : 0;"),
                loop_k,
            )
            if k == 0
            else (loop_k,)
        )
    return [
        *_LAYERED,
        *inner,
    ]


def _cells(loop: CandidateLoop, g: Geometry) -> list[Node]:
    d = len(g.axes)
    out: list[Node] = [
        Stmt("const l2c_cells *c = &ctx->cells;"),
        *(
            (
                Stmt(f"const l2c_geometry opened = l2c_opened(&{g.name}_geometry, ctx->open_axes);"),
                Stmt("const l2c_geometry *geometry = &opened;"),
            )
            if any(g.periodic)
            else (Stmt(f"const l2c_geometry *geometry = &{g.name}_geometry;"),)
        ),
    ]
    layered = "cell_layers" in loop.sources
    if layered or g.adaptive:  # (adaptive h: the cells about i's position, l2c_cell_range_at)
        out.append(Stmt(f"const double pos_i[{d}] = {{ {', '.join(a + '_i' for a in g.axes)} }};"))
    if layered:
        out.append(Stmt("const double reach_i = l2c_reach_at(geometry, c, i);"))
    cell_range = (
        f"l2c_cell_range_at(geometry, c, i, pos_i, {loop.radius}, first, last);"
        if g.adaptive
        else f"l2c_cell_range(geometry, c, i, {loop.radius}, first, last);"
    )
    out += [Stmt(f"long first[{d}], last[{d}], o[{d}];"), Stmt(cell_range)]
    if layered:
        return out + [
            If(
                f"c->hmax && reach_i > 2.0 * {g.support} * h_i",
                tuple(_layers(loop, g)),
                tuple(_rows(loop, g)),
            )
        ]
    return out + _rows(loop, g)


def candidate_loop(loop: CandidateLoop, g: Geometry) -> list[Node]:
    """The C of a candidate loop, in the scope of particle i's loop body."""
    if loop.sources == ("all_pairs",):
        return [counted("j", "0", "p->n", tuple(pair_body(loop.body, g, images=False)))]
    cells = tuple(_cells(loop, g))
    if "host_lists" not in loop.sources:
        return [
            Block(
                cells, "the cell list only: host lists need not be symmetric (the gather variant serves them)"
            )
        ]
    host = counted(
        "kj",
        "ctx->nb->offsets[i]",
        "ctx->nb->offsets[i + 1]",
        (Stmt("const size_t j = ctx->nb->indices[kj];"), *pair_body(loop.body, g, images=False)),
    )
    return [If("ctx->nb", (host,), cells, comment="neighbour candidates given by the host")]


def cells_branch(nodes: Sequence[Node], change: Callable[[list[Node]], list[Node]]) -> list[Node]:
    """``nodes`` (a candidate loop's C) with the cell list's branch, ``change(its nodes)``:
    the else of ``if (ctx->nb)``, or the block of a loop with no host lists."""
    out: list[Node] = []
    for n in nodes:
        if isinstance(n, If) and n.cond == "ctx->nb":
            out.append(replace(n, orelse=tuple(change(list(n.orelse)))))
        elif isinstance(n, Block) and n.comment and n.comment.startswith("the cell list only"):
            out.append(replace(n, body=tuple(change(list(n.body)))))
        else:
            out.append(n)
    return out


def fused_pass(fused: FusedPass, g: Geometry | None = None) -> list[Node]:
    body = (
        tuple(statements(fused.nodes, g)) if fused.nodes and g else tuple(Stmt(line) for line in fused.body)
    )
    return [If(f"ctx->fuse_{fused.name}", body, comment=f"{fused.name} for particle i, here: one loop less")]


def load(node: Load) -> Stmt:
    return Stmt(f"const double {node.target} = {node.pointer}[{node.index}];")


def store(node: Store) -> Stmt:
    unless = node.unless and (f"({node.unless})" if " " in node.unless else node.unless)  # (one operand)
    guard = f"if (!{unless}) " if unless else ""
    return Stmt(f"{guard}{node.pointer}[{node.index}] {node.op} {node.value};")


def accumulate(node: Accumulate) -> Node:
    if node.op == "sum":
        if node.argument:
            raise ValueError("a sum has no argument")
        return Stmt(f"{node.name} += {node.value};")
    moves = f"{node.value} {'>' if node.op == 'max' else '<'} {node.name}"
    if node.argument is None:
        return Stmt(f"if ({moves}) {node.name} = {node.value};")
    return If(moves, (Stmt(f"{node.name} = {node.value};"), Stmt(f"{node.argument} = i;")))


def _newton(it: NewtonIteration, g: Geometry) -> list[Node]:
    """Safeguarded Newton: a step that leaves the bracket [lo, hi] of the root
    bisects it (or doubles the unknown while no upper bound is known)."""
    u, res = it.unknown, it.residual
    body = statements(it.body, g, declared=frozenset(r.name for r in it.reductions))
    step = (
        Stmt(f"if ({res} < 0.0) lo = {u};\nelse hi = {u};"),
        Stmt(f"double next = {u} - {res} / {it.slope};"),
        Stmt(
            "if (!(next > lo && next < hi)) /* outside the bracket: bisect, or expand */\n"
            f"{INDENT}next = hi < HUGE_VAL ? 0.5 * (lo + hi) : 2.0 * {u};"
        ),
        If(
            f"fabs(next - {u}) <= {it.tolerance} * {u}",
            (Stmt("converged = 1; /* keep this iterate: the sums above belong to it */"), Stmt("break;")),
        ),
        Stmt(f"{u} = next;"),
    )
    return [
        Stmt(f"/* safeguarded Newton on {res}({u}) = 0, bracketed by [lo, hi] */"),
        Stmt(f"double {u} = {it.initial};"),
        Stmt("double lo = 0.0, hi = HUGE_VAL;"),
        Stmt("int converged = 0;"),
        *(Stmt(f"double {r.name} = {r.init};") for r in it.reductions),
        *(Stmt(f"double {name} = 0.0;") for name in it.state),
        *statements(it.prelude, g),
        For(
            "int iteration = 0",
            f"iteration < {it.max_iterations}",
            "++iteration",
            (*body, *statements(it.inside, g), *step),
        ),
        Stmt(f"{it.unconverged}[i] = (unsigned char)!converged;"),
        *statements(it.stores, g),
    ]


def statements(
    nodes: Sequence[Statement], g: Geometry | None, declared: frozenset[str] = frozenset()
) -> list[Node]:
    """C nodes of the statements of a loop body; ``declared``: accumulators declared
    outside (a Newton iteration's), which ``Accumulators`` then only resets."""
    out: list[Node] = []
    for node in nodes:
        if isinstance(node, Load):
            out.append(load(node))
        elif isinstance(node, Store):
            out.append(store(node))
        elif isinstance(node, Accumulate):
            out.append(accumulate(node))
        elif isinstance(node, Accumulators):
            out += [
                Stmt(f"{'' if r.name in declared else 'double '}{r.name} = {r.init};")
                for r in node.reductions
            ]
        elif isinstance(node, ScatterSums):
            w = len(node.sums)
            out += [Stmt(f"{node.buffer}[i * {w} + {k}] += {r.name};") for k, r in enumerate(node.sums)]
        elif isinstance(node, CombineSums):
            w = len(node.sums)
            for k, r in enumerate(node.sums):
                out += [
                    Stmt(f"double {r.name} = 0.0;"),
                    Stmt(
                        f"for (int t = 0; t < ctx->num_threads; ++t) {r.name} += "
                        f"{node.buffer}[((size_t)t * {node.count} + i) * {w} + {k}];"
                    ),
                ]
        elif isinstance(node, (CandidateLoop, NewtonIteration)):
            if g is None:
                raise ValueError("a candidate loop is lowered for a geometry")
            out += candidate_loop(node, g) if isinstance(node, CandidateLoop) else _newton(node, g)
        elif isinstance(node, FusedPass):
            out += fused_pass(node, g)
        elif isinstance(node, Validate):
            out += validate(node)
        elif isinstance(node, Sweep):
            out += sweep(node, g)
        else:
            out.append(node)
    return out


def _worksharing(directive: str) -> list[Node]:
    return [Directive("#ifdef _OPENMP"), Directive(directive), Directive("#endif")]


def _trip(trip: Particles, body: Sequence[Node], comment: str | None = None) -> For:
    """for i in the trip space: i itself, or the k-th entry of its index array."""
    if trip.active is None:
        return For("size_t i = 0", f"i < {trip.count}", "++i", tuple(body), comment)
    index = Stmt(f"const size_t i = {trip.active} ? {trip.active}[k] : k;")
    return For("size_t k = 0", f"k < {trip.count}", "++k", (index, *body), comment)


def validate(node: Validate) -> list[Node]:
    """The checks of every particle of the trip space, in order; behind the screen's
    parallel loop where there is one (the culprit looked for only if it fails)."""
    checks = [
        Stmt(f"if ({check.fails})\n{INDENT}return l2c_fail(error_index, i, {check.code});")
        for check in node.checks
    ]
    search = _trip(node.trip, checks)
    if node.screen is None:
        return [search]
    if node.trip.active is not None:
        raise ValueError("a screened check runs over every particle")
    pragma = f"#pragma omp parallel for simd schedule(static) num_threads({node.threads}) reduction(&:valid)"
    return [
        Stmt("int valid = 1;"),
        *_worksharing(pragma),
        _trip(node.trip, [Stmt(f"valid &= {node.screen};")]),
        If("!valid", (search,)),
    ]


def sweep(node: Sweep, g: Geometry | None) -> list[Node]:
    head = (
        _worksharing(f"#pragma omp parallel for schedule(static) num_threads({node.threads})")
        if node.threads
        else []
    )
    return head + [_trip(node.trip, statements(node.body, g), node.comment)]


def particle_loop(loop: ParticleLoop, g: Geometry | None) -> list[Node]:
    """for i in the loop's trip space (every particle, or the active ones), in a
    parallel loop whose reduction is the finite check, in the work-shared loop of a
    region (no reduction), or on one thread (any; declared by the caller).  ``g``:
    the geometry of its candidate loops (None: it has none, one thread)."""
    parallel = loop.schedule == "parallel"  # (NAME_PARALLEL_FOR reduces the finite check)
    head: list[Node] = []
    if loop.schedule != "serial":
        if loop.reductions != (ParticleLoop.reductions if parallel else ()):
            raise ValueError(f"a {loop.schedule} particle loop cannot reduce {loop.reductions}")
        if g is None:
            raise ValueError("a threaded particle loop is lowered for a geometry")
        head = (
            [Stmt(f"{g.name.upper()}_PARALLEL_FOR")]
            if parallel
            else _worksharing("#pragma omp for schedule(static)")
        )
    body: list[Node] = (
        [Stmt("const size_t oi = ctx->out_order ? ctx->out_order[i] : i;")] if loop.output_index else []
    )
    body += [load(node) for node in loop.loads] + statements(loop.body, g)
    return head + [_trip(loop.trip, body, loop.comment)]


def pair_once(once: PairOnce, g: Geometry) -> list[Node]:
    """Each thread zeroes and fills its copy of every particle's sums (pairs j > i
    add to both), then one loop over i adds the copies in thread order."""
    w, n = len(once.sums), once.combine.trip.count
    region = (
        Directive("#ifdef _OPENMP"),
        Stmt(f"double *const mine = {once.buffer} + (size_t)omp_get_thread_num() * {w} * {n};"),
        Directive("#pragma omp for schedule(static)"),
        Directive("#else"),
        Stmt(f"double *const mine = {once.buffer};"),
        Directive("#endif"),
        Stmt(f"for (size_t k = 0; k < (size_t)ctx->num_threads * {w} * {n}; ++k) {once.buffer}[k] = 0.0;"),
        *particle_loop(once.scatter, g),
    )
    return [
        *_worksharing("#pragma omp parallel num_threads(ctx->num_threads)"),
        Block(region),
        *particle_loop(once.combine, g),
    ]


def pointer(node: Pointer) -> Stmt:
    return Stmt(f"{'' if node.stored else 'const '}double *const {node.name} = {node.member};")


def comment(text: Sequence[str]) -> list[str]:
    """A C comment of the lines ``text`` (already made safe by csafe.comment_text)."""
    return [
        ("/* " if k == 0 else " * ") + line + (" */" if k == len(text) - 1 else "")
        for k, line in enumerate(text)
    ]


def comment_block(doc: str | None) -> str:
    """A docstring of the emitter (its reST ``markup`` dropped) as a C comment: where
    the C says what it does, the two are one text."""
    text = [line.strip().replace("``", "") for line in (doc or "").strip().splitlines()]
    return "\n".join(comment(text))


def pass_function(fn: PassFunction, g: Geometry) -> list[str]:
    """The pair functions of a pass, then the function of its loop(s) over particles."""
    out: list[str] = []
    for pair in fn.pair_functions:
        out += pair_function(pair) + [""]
    body: list[Node] = [Stmt(f"const {fn.particles} *p = ctx->p;"), *map(pointer, fn.pointers)]
    body += [Stmt(f"const double {RUNTIME_PREFIX}{k} = ctx->parameters.{k};") for k in fn.parameters]
    if isinstance(fn.loop, PairOnce):  # (its loops and buffer index by n)
        body += [
            Stmt(f"const size_t {fn.loop.combine.trip.count} = p->n;"),
            Stmt("double finite_check = 0.0;"),
            *pair_once(fn.loop, g),
        ]
    else:
        body += [Stmt("double finite_check = 0.0;"), *particle_loop(fn.loop, g)]
    body.append(Stmt("return finite_check;"))
    head = [f"static double {fn.name}(const {fn.context} *ctx)", "{"]
    return out + comment(fn.comment) + head + lines(body, 1) + ["}"]
