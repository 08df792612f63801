"""The tile entry points of a model (``NAME_tile``, docs/embedding.md, "Tiles for
task-based hosts"): the pair loops of an evaluation cut into "the particles of block
A against those of block B, B shifted by a periodic image", for hosts that schedule
cell pairs themselves (SWIFT-like task graphs, tree codes).

Built from the passes' loop IR (:mod:`lagrange2c.emit.loopir`), printed by
:mod:`lagrange2c.emit.cprint`.  Each pass with a neighbour loop is one *stage*; its
particle loop is split at its candidate loop:

* ``NAME_PASS_tile``: for i in A, the lines before the candidate loop, the sums
  loaded from the tiles' row of i, the loop over j in B (with ``x_img = x_i -
  shift``: the separation is that of B's image), the sums stored back;
* ``NAME_PASS_finish``: for i in A, the lines after it (stores, the finite check),
  then every per-particle pass up to the next stage (the work arrays the next
  stage reads at j), each over A.

The tile is the gather form (it adds to A's sums only), so a pair is counted once
per ordered pair of blocks and the host calls (A, B) and (B, A) both.  Models whose
candidate loop sits inside the adaptive-h iteration, or that loop over all pairs
(self-gravity), get no tiles (``NAME_HAS_TILES 0``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

from lagrange2c.emit import cprint, driver, vector
from lagrange2c.emit.driver import Driver
from lagrange2c.emit.loopir import (
    Accumulate,
    Accumulators,
    Block,
    CandidateLoop,
    For,
    FusedPass,
    Geometry,
    If,
    Load,
    NewtonIteration,
    Node,
    PairFunction,
    PairOnce,
    ParticleLoop,
    PassFunction,
    Reduction,
    Statement,
    Stmt,
    Store,
    counted,
)
from lagrange2c.ir.equations import Equations
from lagrange2c.ir.symbols import RUNTIME_PREFIX


@dataclass(frozen=True)
class Stage:
    """One pass with a neighbour loop, and the per-particle passes after it."""

    function: PassFunction
    prelude: tuple[Statement, ...]
    loop: CandidateLoop
    after: tuple[Statement, ...]
    then: tuple[PassFunction, ...]

    @property
    def sums(self) -> tuple[Reduction, ...]:
        return self.loop.reductions


def stages(functions: Sequence[PassFunction]) -> list[Stage] | None:
    """The stages of the passes, or None where the model has no tiles."""
    out: list[Stage] = []
    for fn in functions:
        if isinstance(fn.loop, PairOnce):
            if fn.name.endswith("_once"):
                continue  # (the pair-once variant: the tiles use the gather pass)
            return None
        body = fn.loop.body
        if any(isinstance(n, NewtonIteration) for n in body):
            return None  # (adaptive h: the neighbour loop is inside the iteration)
        loops = [k for k, n in enumerate(body) if isinstance(n, CandidateLoop)]
        if not loops:
            if not out:
                return None  # (a per-particle pass before any stage: none has been seen)
            out[-1] = replace(out[-1], then=out[-1].then + (fn,))
            continue
        k = loops[0]
        loop = body[k]
        assert isinstance(loop, CandidateLoop)
        if len(loops) > 1 or loop.sources == ("all_pairs",) or loop.body.cutoff2 is None:
            return None
        prelude = tuple(n for n in body[:k] if not isinstance(n, Accumulators))
        after = tuple(n for n in body[k + 1 :] if not isinstance(n, FusedPass))
        out.append(Stage(fn, prelude, loop, after, ()))
    return out or None


# ----------------------------------------------------------------- pruning
# A tile reads of particle i what its pair loop needs, a finish what its lines need,
# and -Wunused-variable must stay quiet: a declaration is kept where the code after it
# reads its name.  What a node declares and reads is the IR's (Load, Store, Accumulate,
# Stmt.defines and .reads, the pair function's parameters), never its printed text.
def _defines(node: Statement) -> str | None:
    if isinstance(node, Load):
        return node.target
    return node.defines if isinstance(node, Stmt) else None


def _reads(node: Statement) -> frozenset[str]:
    if isinstance(node, Load):
        return frozenset({node.pointer, node.index})
    if isinstance(node, Store):
        return frozenset({node.pointer, node.index, node.value})
    if isinstance(node, FusedPass):
        return frozenset().union(*map(_reads, node.nodes))
    reads = node.reads if isinstance(node, (Stmt, Accumulate)) else None
    if reads is None:
        raise TypeError(f"tiles: the IR does not say what this reads: {node!r}")
    return reads | {node.name} if isinstance(node, Accumulate) else reads


def _live(nodes: Sequence[Statement], read: frozenset[str]) -> tuple[list[Statement], frozenset[str]]:
    """``nodes`` less the declarations that nothing after them reads (``read``: what
    the code after them reads), and what the kept ones and that code read."""
    kept: list[Statement] = []
    for node in reversed(nodes):
        name = _defines(node)
        if name is not None and name not in read:
            continue
        kept.append(node)
        read |= _reads(node)
    return kept[::-1], read


def _function(
    head: str, fn: PassFunction, loops: Sequence[Node], tail: Sequence[Node], read: frozenset[str]
) -> list[str]:
    """A static function: the pointers and parameters its loops read (``read``), the loops."""
    decls: list[Node] = [Stmt(f"const {fn.particles} *p = ctx->p;")]
    decls += [cprint.pointer(ptr) for ptr in fn.pointers if ptr.name in read]
    decls += [
        Stmt(f"const double {RUNTIME_PREFIX}{k} = ctx->parameters.{k};")
        for k in fn.parameters
        if RUNTIME_PREFIX + k in read
    ]
    return [head, "{", *cprint.lines([*decls, *loops, *tail], 1), "}"]


def _sum(stage: Stage, k: int, r: Reduction, const: str = "") -> Stmt:
    """``double SUM = sums[...];``: particle i's sum k, from its row of the tile's sums."""
    return Stmt(f"{const}double {r.name} = {_row(stage, k)};", defines=r.name, reads=frozenset({"sums", "i"}))


def _a_loop(body: Sequence[Node]) -> For:
    return For("size_t i = a_begin", "i < a_end", "++i", tuple(body))


def _row(stage: Stage, k: int) -> str:
    return f"sums[i * {len(stage.sums)} + {k}]"


def _tile(stage: Stage, g: Geometry, simd: bool) -> list[str]:
    """``NAME_PASS_tile``: A's sums over the pairs with each block B (with its shift).
    With several B for one A, particle i's candidates from all of them fill one
    buffer (emit/vector.py's, as the cell list's rows fill it) before its vector loop
    runs: per i, the cost of a buffer's flush is shared by every B."""
    fn, pair = stage.function, stage.loop.body
    assert isinstance(fn.loop, ParticleLoop)
    imaged = replace(g, periodic=(True,) * len(g.axes))  # (every axis: x_img - x_j)
    body = tuple(cprint.pair_body(pair, imaged, images=True))
    d = len(g.axes)
    block: list[Node] = [Stmt("const size_t b_begin = b_begins[kb], b_end = b_ends[kb];")]
    block += [
        Stmt(f"const double {a}_img = shifts ? {a}_i - shifts[kb * {d} + {k}] : {a}_i;")
        for k, a in enumerate(g.axes)
    ]
    if stage.loop.cutoff in ("gather", "symmetric"):
        block += _pruned(g)
    inner: list[Node]
    if simd:  # (B's candidates within reach buffered, as the cell list's: emit/vector.py)
        buffer = _ImageBuffer(pair.function, g)
        scan = buffer.scan_loop(counted("j", "b_begin", "b_end", body))
        moved = " || ".join(f"{a}_img != {a}_cur" for a in g.axes)
        switch = If(
            moved,
            (*buffer.flush(), *(Stmt(f"{a}_cur = {a}_img;") for a in g.axes)),
            comment="another image: the buffer's pairs are the last one's",
        )
        blocks = For("size_t kb = 0", "kb < nblocks", "++kb", (*block, switch, *scan))
        current = [Stmt(f"double {a}_cur = {a}_i;") for a in g.axes]
        body_b = (*buffer.declarations(), *current, blocks, *buffer.flush()[:-1])
        inner = [Block(body_b, "the pairs within reach")]
    else:
        pairs = counted("j", "b_begin", "b_end", body)
        inner = [For("size_t kb = 0", "kb < nblocks", "++kb", (*block, pairs))]
    stores = [Stmt(f"{_row(stage, k)} = {r.name};") for k, r in enumerate(stage.sums)]
    # what the pairs read of i: the pair function's arguments, x_i (x_img), the
    # positions at j, the cutoff's names; the stores read the sums
    pairs_read = {q.name for q in pair.function.params} | pair.cutoff_reads
    pairs_read |= {f"{a}_i" for a in g.axes} | {f"p_{a}" for a in g.axes} | {r.name for r in stage.sums}
    per_i = [*fn.loop.loads, *stage.prelude, *(_sum(stage, k, r) for k, r in enumerate(stage.sums))]
    kept, read = _live(per_i, frozenset(pairs_read))
    loop = _a_loop([*cprint.statements(kept, g), *inner, *stores])
    head = cprint.wrapped(
        f"static void {fn.name}_tile(",
        [
            f"const {fn.context} *ctx",
            "double *sums",
            "size_t a_begin",
            "size_t a_end",
            "size_t nblocks",
            "const size_t *b_begins",
            "const size_t *b_ends",
            "const double *shifts",
            "const double *boxes",
        ],
        ")",
    )
    # (the pair loop over the buffer: the pass's function where it is the same, else its own)
    printed = vector.pass_function(fn, g).pair_functions
    own = [line for f in vector.called(inner) if f not in printed for line in [*cprint.pair_function(f), ""]]
    return own + _function("\n".join(head), fn, [loop], [], read)


#: what a block's box holds: its particles' lower corner, upper corner and largest h
def box_width(d: int) -> int:
    return 2 * d + 1


def _pruned(g: Geometry) -> list[Node]:
    """Block B skipped for particle i where B's box is out of reach of i's image: at
    least a kernel reach of the larger of h_i and B's largest h, which bounds the
    cutoff of a gather (support h_i) and of a symmetric pass (support max(h_i, h_j)).
    Exact: in floating point too, every r2 of B is at least the box's gap2 (each
    |x_img - x_j| is at least the gap on its axis, rounding is monotonic), so no pair
    within the cutoff is skipped and the sums are those without the test."""
    d, w = len(g.axes), box_width(len(g.axes))
    out: list[Node] = [Stmt(f"const double *const box = boxes + kb * {w};"), Stmt("double gap2 = 0.0;")]
    for k, a in enumerate(g.axes):
        out += [
            Stmt(f"const double below_{a} = box[{k}] - {a}_img, above_{a} = {a}_img - box[{d + k}];"),
            Stmt(f"const double gap_{a} = below_{a} > 0.0 ? below_{a} : above_{a} > 0.0 ? above_{a} : 0.0;"),
            Stmt(f"gap2 += gap_{a} * gap_{a};"),
        ]
    out += [
        Stmt("const double h_tile = p->h[i] > box[{0}] ? p->h[i] : box[{0}];".format(2 * d)),
        Stmt(f"const double reach_tile = {g.support} * h_tile;"),
        If("gap2 >= reach_tile * reach_tile", (Stmt("continue;"),), comment="B out of reach of i"),
    ]
    return out


class _ImageBuffer(vector.Buffer):
    """emit/vector.py's buffer, the blocks' image x_cur in place of x_i: it holds the
    pairs of one image at a time (flushed when the image changes), so it keeps no
    separation, only j, and the pair loop recomputes them bit for bit as the scan
    did (x_img - x_j).  Its pair loop is the pass's where the pass keeps no
    separation either (no periodic axis): one function for both."""

    def __init__(self, fn: PairFunction, g: Geometry) -> None:
        super().__init__(fn, replace(g, periodic=(False,) * len(g.axes)))

    def origin(self, a: str) -> str:
        return f"{a}_cur"

    def sum_type(self, r: Reduction) -> str:
        return "double"  # (the tiles' sums, _sum: double at every precision)


def _finished(
    fn: PassFunction, body: Sequence[Statement], g: Geometry, code: str
) -> tuple[list[Node], frozenset[str]]:
    """for i in A: ``body`` (what it does not read pruned), the finite check of i; and
    what that loop reads."""
    assert isinstance(fn.loop, ParticleLoop)
    check = Stmt(f"if (!(finite_check == 0.0)) return l2c_fail(error_index, i, {code});")
    oi = Stmt("const size_t oi = i;", defines="oi", reads=frozenset({"i"}))
    kept, read = _live([oi, *fn.loop.loads, *body], frozenset({"finite_check", "error_index", "i"}))
    return [Stmt("finite_check = 0.0;"), _a_loop([*cprint.statements(kept, g), check])], read


def _finish(stage: Stage, g: Geometry, NAME: str) -> list[str]:
    """``NAME_PASS_finish``: A's results from its sums, then the per-particle passes."""
    fn, code = stage.function, f"{NAME}_ERR_NONFINITE_RESULT"
    sums = [_sum(stage, k, r, "const ") for k, r in enumerate(stage.sums)]
    loops, read = _finished(fn, [*stage.prelude, *sums, *stage.after], g, code)
    for then in stage.then:
        assert isinstance(then.loop, ParticleLoop)
        more, also = _finished(then, then.loop.body, g, code)
        loops, read = loops + more, read | also
    # (every pass's pointers: the per-particle passes' arrays too)
    merged = replace(fn, pointers=_union(fn, *stage.then), parameters=_params(fn, *stage.then))
    head = (
        f"static int {fn.name}_finish(const {fn.context} *ctx, const double *sums, size_t a_begin,\n"
        f"{' ' * (len(fn.name) + 19)}size_t a_end, size_t *error_index)"
    )
    return _function(head, merged, [Stmt("double finite_check;"), *loops], [Stmt(f"return {NAME}_OK;")], read)


def _union(*fns: PassFunction) -> tuple:
    seen: dict[str, object] = {}
    for fn in fns:
        for ptr in fn.pointers:
            if ptr.name not in seen or ptr.stored:
                seen[ptr.name] = ptr
    return tuple(seen.values())


def _params(*fns: PassFunction) -> tuple[str, ...]:
    return tuple(dict.fromkeys(k for fn in fns for k in fn.parameters))


# ------------------------------------------------------------ the public part
def declarations(name: str, dimension: int, staged: Sequence[Stage] | None) -> str:
    """The tile entry points of NAME.h (and of the cffi interface)."""
    N = name.upper()
    if not staged:
        return f"#define {N}_HAS_TILES 0 /* adaptive h or all pairs: no tiles (docs/embedding.md) */"
    which = ", ".join(f"{k}: {s.function.name.removeprefix(name + '_')}" for k, s in enumerate(staged))
    text = f"""/* Tiles for task-based hosts (docs/embedding.md, "Tiles for task-based hosts"): an
 * evaluation cut into {N}_TILE_STAGES stages ({which}).  Per evaluation:
 * {name}_tiles_begin (checks the inputs, zeroes every sum); then for each stage s in
 * order: {name}_tile(t, s, A, B, shift) for every ordered pair of blocks within reach
 * (A against itself too; B's positions plus shift[] are the periodic image taken),
 * which adds to A's sums alone, then {name}_tile_finish(t, s, A) for every block A
 * (its results, and what stage s + 1 reads at j); stage s + 1 starts once every block
 * has finished stage s.  A block is a range [begin, end) of indices into p.  Calls
 * with different A may run at once (one thread each); two with the same A may not.
 * Ranges out of [0, n], or a stage out of range: ERR_BAD_ACTIVE. */
#define {N}_HAS_TILES 1
#define {N}_TILE_STAGES {len(staged)}
typedef struct {name}_tiles {name}_tiles;
{name}_tiles *{name}_tiles_new(size_t n); /* for n particles; NULL if out of memory */
void {name}_tiles_free({name}_tiles *t); /* NULL is a no-op */
int {name}_tiles_begin({name}_tiles *t, const {name}_particles *p, const {name}_options *opt,
{" " * (len(name) + 17)}size_t *error_index);
int {name}_tile({name}_tiles *t, int stage, size_t a_begin, size_t a_end, size_t b_begin, size_t b_end,
{" " * (len(name) + 9)}const double *shift); /* shift: {dimension} entries, or NULL: none */
/* {name}_tile of A against nblocks blocks B[k] = [b_begins[k], b_ends[k]) at once
 * (shifts: {dimension} entries per block, or NULL): each particle of A gathers its
 * pairs from all of them into one buffer before its vector loop, so a host that
 * passes all of A's neighbour blocks in one call pays that loop's overhead once. */
int {name}_tile_blocks({name}_tiles *t, int stage, size_t a_begin, size_t a_end, size_t nblocks,
{" " * (len(name) + 16)}const size_t *b_begins, const size_t *b_ends, const double *shifts);
int {name}_tile_finish({name}_tiles *t, int stage, size_t a_begin, size_t a_end, size_t *error_index);"""
    return text


def _alloc(target: str, count: str) -> Stmt:
    return Stmt(f"{target} = (double *)malloc(rows * {count} * sizeof(double));")


def api(staged: Sequence[Stage] | None, d: Driver, simd: bool) -> str:
    """The tile functions of NAME.c: each stage's tile and finish, and the entry points."""
    if not staged:
        return ""
    g, name, N = d.geometry, d.name, d.NAME
    out: list[str] = []
    for s in staged:
        out += _tile(s, g, simd) + [""] + _finish(s, g, N) + [""]
    work = d.with_role("work")
    members = [f"    double *sums[{N}_TILE_STAGES]; /* stage s: n rows of its sums */"]
    out += [
        f"struct {name}_tiles {{",
        f"    {name}_context ctx; /* p: the host's arrays (given to begin); its work arrays */",
        "    size_t n;",
        *members,
        "};",
        "",
    ]
    held = [f"t->ctx.{a}" for a in work] + [f"t->sums[{k}]" for k in range(len(staged))]
    free_fn = [Stmt("if (!t) return;"), *(Stmt(f"free({h});") for h in held), Stmt("free(t);")]
    out += [f"void {name}_tiles_free({name}_tiles *t)", "{", *cprint.lines(free_fn, 1), "}", ""]
    new: list[Node] = [
        Stmt(f"{name}_tiles *t = ({name}_tiles *)calloc(1, sizeof *t);"),
        Stmt("if (!t) return NULL;"),
        Stmt("const size_t rows = n > 0 ? n : 1;"),
        Stmt("t->n = n;"),
        Stmt("t->ctx.num_threads = 1;"),
        *(_alloc(f"t->ctx.{a}", "1") for a in work),
        *(_alloc(f"t->sums[{k}]", str(len(s.sums))) for k, s in enumerate(staged)),
        If(" || ".join("!" + h for h in held), (Stmt(f"{name}_tiles_free(t);"), Stmt("return NULL;"))),
        Stmt("return t;"),
    ]
    out += [f"{name}_tiles *{name}_tiles_new(size_t n)", "{", *cprint.lines(new, 1), "}", ""]
    out += _begin(staged, d) + [""] + _dispatch(staged, d)
    return "\n".join(out)


def _begin(staged: Sequence[Stage], d: Driver) -> list[str]:
    name, N = d.name, d.NAME
    required = " || ".join(f"!p->{a.name}" for a in d.arrays if a.role != "work")
    reset: list[Node] = []
    for k, s in enumerate(staged):
        w = len(s.sums)
        reset += [Stmt(f"t->sums[{k}][i * {w} + {j}] = {r.init};") for j, r in enumerate(s.sums)]
    body: list[Node] = [
        Stmt(f"if (!t || !p) return {N}_ERR_NULL;"),
        Stmt(f"if (p->n != t->n) return {N}_ERR_BAD_ACTIVE;"),
        Stmt(f"if (p->n == 0) return {N}_OK;"),
        Stmt(f"if ({required})\n    return {N}_ERR_NULL;"),
        *cprint.validate(replace(driver._input_checks(d), threads="1")),  # (those of an evaluation)
        Stmt("t->ctx.p = p;"),
        Stmt("t->ctx.out = p;"),
        Stmt(
            f"t->ctx.parameters = opt && opt->parameters ? *opt->parameters : {name}_parameters_default();"
            if d.parameters
            else "(void)opt; /* (no run-time parameters) */"
        ),
        For("size_t i = 0", "i < p->n", "++i", tuple(reset)),
        Stmt(f"return {N}_OK;"),
    ]
    head = cprint.wrapped(
        f"int {name}_tiles_begin(",
        [
            f"{name}_tiles *t",
            f"const {name}_particles *p",
            f"const {name}_options *opt",
            "size_t *error_index",
        ],
        ")",
    )
    return [*head, "{", *cprint.lines(body, 1), "}"]


def _boxes(d: Driver) -> list[Node]:
    """Each block's box in ``boxes``: its particles' bounds on every axis and their
    largest h (an empty block's box is empty: lower HUGE_VAL, out of every reach)."""
    axes, dim = d.geometry.axes, len(d.geometry.axes)
    init = [Stmt(f"box[{k}] = HUGE_VAL;\nbox[{dim + k}] = -HUGE_VAL;") for k in range(dim)]
    grow = []
    for k, a in enumerate(axes):
        grow += [
            Stmt(f"box[{k}] = p->{a}[j] < box[{k}] ? p->{a}[j] : box[{k}];"),
            Stmt(f"box[{dim + k}] = p->{a}[j] > box[{dim + k}] ? p->{a}[j] : box[{dim + k}];"),
        ]
    grow.append(Stmt(f"box[{2 * dim}] = p->h[j] > box[{2 * dim}] ? p->h[j] : box[{2 * dim}];"))
    return [
        For(
            "size_t kb = 0",
            "kb < nk",
            "++kb",
            (
                Stmt(f"double *const box = boxes + kb * {box_width(dim)};"),
                *init,
                Stmt(f"box[{2 * dim}] = 0.0;"),
                For("size_t j = b_begins[k0 + kb]", "j < b_ends[k0 + kb]", "++j", tuple(grow)),
            ),
        )
    ]


def _dispatch(staged: Sequence[Stage], d: Driver) -> list[str]:
    name, N, dim = d.name, d.NAME, len(d.geometry.axes)
    tile: list[str] = []
    finish: list[str] = []
    for k, s in enumerate(staged):
        fn = s.function.name
        tile += [
            f"        case {k}:",
            f"            {fn}_tile(&t->ctx, t->sums[{k}], a_begin, a_end, nk, b_begins + k0,",
            f"            {' ' * (len(fn) + 6)}b_ends + k0, sh, boxes);",
            "            break;",
        ]
        finish += [
            f"    case {k}:",
            f"        return {fn}_finish(&t->ctx, t->sums[{k}], a_begin, a_end, error_index);",
        ]
    bad = f"    default:\n        return {N}_ERR_BAD_ACTIVE;\n    }}"
    ranges = "a_begin > a_end || a_end > t->n"
    chunk = f"{N}_TILE_CHUNK"
    return [
        "/* the blocks a tile call takes at a time (their boxes on the stack) */",
        f"#define {chunk} 32",
        "",
        *cprint.wrapped(
            f"int {name}_tile_blocks(",
            [
                f"{name}_tiles *t",
                "int stage",
                "size_t a_begin",
                "size_t a_end",
                "size_t nblocks",
                "const size_t *b_begins",
                "const size_t *b_ends",
                "const double *shifts",
            ],
            ")",
        ),
        "{",
        f"    if (!t || !t->ctx.p || (nblocks > 0 && (!b_begins || !b_ends))) return {N}_ERR_NULL;",
        f"    if ({ranges} || stage < 0 || stage >= {N}_TILE_STAGES) return {N}_ERR_BAD_ACTIVE;",
        "    for (size_t kb = 0; kb < nblocks; ++kb)",
        f"        if (b_begins[kb] > b_ends[kb] || b_ends[kb] > t->n) return {N}_ERR_BAD_ACTIVE;",
        f"    const {name}_particles *p = t->ctx.p;",
        f"    double boxes[{chunk} * {box_width(dim)}];",
        f"    for (size_t k0 = 0; k0 < nblocks; k0 += {chunk}) {{",
        f"        const size_t nk = nblocks - k0 < {chunk} ? nblocks - k0 : {chunk};",
        *cprint.lines(_boxes(d), 2),
        f"        const double *const sh = shifts ? shifts + k0 * {dim} : NULL;",
        "        switch (stage) {",
        *tile,
        "        default:",
        "            break;",
        "        }",
        "    }",
        f"    return {N}_OK;",
        "}",
        "",
        *cprint.wrapped(
            f"int {name}_tile(",
            [
                f"{name}_tiles *t",
                "int stage",
                "size_t a_begin",
                "size_t a_end",
                "size_t b_begin",
                "size_t b_end",
                "const double *shift",
            ],
            ")",
        ),
        "{",
        f"    return {name}_tile_blocks(t, stage, a_begin, a_end, 1, &b_begin, &b_end, shift);",
        "}",
        "",
        *cprint.wrapped(
            f"int {name}_tile_finish(",
            [f"{name}_tiles *t", "int stage", "size_t a_begin", "size_t a_end", "size_t *error_index"],
            ")",
        ),
        "{",
        f"    if (!t || !t->ctx.p) return {N}_ERR_NULL;",
        f"    if ({ranges}) return {N}_ERR_BAD_ACTIVE;",
        "    switch (stage) {",
        *finish,
        bad,
        "}",
    ]


def context(eqs: Equations, functions: Sequence[PassFunction], g: Geometry) -> dict[str, str]:
    """What the templates place: NAME.h's tile declarations, NAME.c's tile functions."""
    staged = stages(functions)
    d = Driver(eqs.name, g, eqs.arrays, (), (), (), 0, "", bool(eqs.runtime_parameters))
    return dict(
        tile_declarations=declarations(eqs.name, eqs.dimension, staged),
        tile_api=api(staged, d, eqs.vector),
    )
