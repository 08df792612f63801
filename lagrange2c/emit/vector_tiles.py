"""Cell tiles for the 3D float32 vector build (docs/precision.md, "Cell tiles").

A float32 build's scan of the cell list (emit/vector.py, relative_scan) decides per
particle i, row by row, which candidates are within reach, and its pair loop loads
every value at j from the double copies in cell order.  Here, instead, a *tile* is
made once per group of TILE_CELLS consecutive cells along x (they share most of their
candidates): the candidates of the group's 3 x 3 rows are copied column by column
(each column of cells along x, its cells of the 9 rows) into contiguous float32 arrays
per thread, the positions
relative to the group's centre (SWIFT's layout), every other value the pair function
reads at j narrowed, those it reads only in differences with i's value (``vx_i -
vx_j``) relative to one particle of the tile (so a bulk flow costs no digits).  Then
for each i of the group: the reach test over its window of the tile (the columns
within a reach of its own: one range of the tile) in blocks of 16 (8 float lanes, no
row set-up), the compaction into a small buffer of 32-bit tile indices, and
the pair loop over it, whose loads are from the cache-resident tile, by a variant of
the pair function that reads the float arrays (``NAME_PASS_tile_pair``).

A pair's separation is then float32 of offsets from the tile's centre, as in SWIFT.
The C checks per group that float32 holds them (TILE_TOL); a group that fails, or
whose tile would exceed NAME_TILE_CAP candidates, scans per particle as before (its
separations formed in double), and so do host lists.  Subsets use the tiles (their
results are then the full evaluation's bit for bit).  Each pair loop sums its (at
most NAME_PAIR_CHUNK) pairs in float32 and adds that into the sums of the precision
(double in mixed): widening every term cost as much as the pair's arithmetic.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

from lagrange2c.emit import cprint
from lagrange2c.emit.loopir import Block, For, Geometry, If, Node, PairFunction, PairsCall, Param, Stmt
from lagrange2c.emit.precision import c_tokens as _tokens

#: consecutive cells along x (an eighth of the reach each) whose particles share a tile, at
#: most: a long group, since each particle scans only its own window of the tile
#: (Tile.window), so the tile's length costs copies alone (with the window, groups of 4
#: cells took ~1.4x the time of 32 at N = 1e4, hand-edited; 64 ~0.97x, but 32 keeps
#: TILE_TOL's margin for h varying ~2.8x in a tile).  Fewer where the tile would not
#: fit (NAME_tile_cells)
TILE_CELLS = 32
#: the share of NAME_TILE_CAP a tile holds at the mean density (NAME_tile_cells)
TILE_FILL = 0.75
#: a reach in cells along x at most (the cells are at least an eighth of it: ir/layout.py)
REACH_COLUMNS = 8
#: the candidates a tile holds at most (more: the group's particles scan as before)
TILE_CAP = 2048
#: the blocks of the tile's scan (as emit/vector.py's SCAN)
BLOCK = 16
#: the largest error float32 may make on a separation in a tile, relative to the smallest
#: reach among its candidates: 2^-24 of each of two offsets from the group's centre, at
#: most the tile's half-width.  A group whose tile would lose more (h varying by more
#: than ~5 within a reach, or cells stretched far wider than the reach: far-flung
#: particles) scans per particle, its separations formed in double (docs/precision.md)
TILE_TOL = 1e-6


@dataclass(frozen=True)
class TileKeep:
    """A tile's part in the kept lists of a float32 build (emit/kept.py, "tiles"): the
    density tile ``records`` (its scan tests the union of its cutoff and the force
    pass's, ``lines`` and ``conds``, as the force tile's scan prints them), the force
    tile reads."""

    records: bool
    lines: tuple[str, ...] = ()
    conds: tuple[str, ...] = ()


@dataclass(frozen=True)
class TileArray:
    """A pointer parameter of the pair function (an array read at j) and, where the
    pair only reads it in differences with particle i's value (``vx_i - vx_j``), the
    name of that i-value (the tile holds it relative to a reference particle)."""

    pointer: str
    load: str  # the local of its value at j (``vx_j``)
    relative_to: str | None

    @property
    def copy(self) -> str:
        return f"tile_{self.pointer}"


def tile_arrays(fn: PairFunction) -> list[TileArray] | None:
    """The arrays at j of the pair function, each loaded once by a line ``const
    double X_j = P[j];`` (None if one is read otherwise: no tile)."""
    names = {p.name for p in fn.params}
    out = []
    for p in fn.params:
        if p.reduction or "*" not in p.ctype:
            continue
        load = [ln for ln in fn.body if ln.startswith("const double ") and ln.endswith(f"= {p.name}[j];")]
        uses = sum(_tokens(line).count(p.name) for line in fn.body)
        if len(load) != 1 or uses != 1:
            return None
        local = load[0][len("const double ") :].split(" ")[0]
        other = [line for line in fn.body if line is not load[0]]
        counted = sum(_tokens(line).count(local) for line in other)
        mine = local[:-2] + "_i" if local.endswith("_j") else ""
        pairs = sum(line.count(f"({mine} - {local})") for line in other) if mine in names else 0
        alone = sum(_tokens(line).count(mine) for line in other) if mine in names else 0
        # (relative only where both values appear in those differences alone)
        out.append(TileArray(p.name, local, mine if counted and pairs == counted == alone else None))
    return out


def tile_function(fn: PairFunction, arrays: Sequence[TileArray]) -> PairFunction:
    """The pair function reading the tile: its arrays float, the i-values of relative
    arrays float (relative too), its sums float; j is a tile index."""
    pointers = {a.pointer for a in arrays}
    relative = {a.relative_to for a in arrays if a.relative_to}
    params = []
    for p in fn.params:
        if p.reduction:  # (float: the pair loop's partial sums, Tile.partial)
            params.append(replace(p, ctype="float *const"))
        elif p.name in pointers:
            params.append(Param("const float *const", p.name))
        elif p.name in relative:
            params.append(Param("const float", p.name))
        elif p.name == "j":
            params.append(Param("const unsigned int", "j"))
        else:
            params.append(p)
    loads = {f"const double {a.load} = {a.pointer}[j];" for a in arrays}
    body = tuple("const float " + line[len("const double ") :] if line in loads else line for line in fn.body)
    name = fn.name[: -len("_pair")] if fn.name.endswith("_pair") else fn.name
    return replace(fn, name=f"{name}_tile_pair", params=tuple(params), body=body)


def fields(arrays: Sequence[TileArray], with_h: bool) -> list[str]:
    """The tile's float arrays, in order: the positions, h (the symmetric cutoff), the arrays."""
    return ["tile_x", "tile_y", "tile_z", *(["tile_h"] if with_h else []), *(a.copy for a in arrays)]


def _pack32(N: str) -> str:
    """``NAME_TILE_PACK``: for each 8-bit mask, the positions of its set bits (then
    zeros) as 32-bit values, so that the compaction stores 8 tile indices with one vector
    add and store (emit/precision.py's NAME_PACK, bytes, gives the count)."""
    rows = []
    for bits in range(256):
        at = [k for k in range(8) if bits >> k & 1]
        rows.append("{" + ", ".join(f"{k}u" for k in at + [0] * (8 - len(at))) + "}")
    lines = ",\n    ".join(", ".join(rows[k : k + 4]) for k in range(0, 256, 4))
    return f"static const unsigned int {N}_TILE_PACK[256][8] = {{\n    {lines}\n}};"


def tile_defs(name: str, nfields: int) -> str:
    """The tile type, its sizes, and NAME_tile_rows (the model's C, float32 3D builds)."""
    N = name.upper()
    return (
        _pack32(N)
        + "\n"
        + f"""\
/* Tiles (emit/vector_tiles.py): the candidates of a group of NAME_TILE_CELLS cells along
 * x, copied once into float32 arrays relative to the group's centre, for all its particles. */
#ifndef {N}_TILE_CELLS
#define {N}_TILE_CELLS {TILE_CELLS}
#endif
#define {N}_TILE_CAP {TILE_CAP} /* candidates; more: that group scans per particle */
#define {N}_TILE_COLS ({N}_TILE_CELLS + {2 * REACH_COLUMNS}) /* columns of cells (x) a tile holds at most */
#define {N}_TILE_FIELDS {nfields}
#define {N}_TILE_STRIDE ({N}_TILE_CAP + {BLOCK}) /* (padded: the scan reads whole blocks) */
#ifndef {N}_TILE_TOL /* (emit/vector_tiles.py, TILE_TOL; 0: no tiles, the per-particle scan) */
#define {N}_TILE_TOL {TILE_TOL!r}
#endif
#if defined(__GNUC__) && !defined(__clang__) && (defined(_OPENMP) || defined(L2C_OPENMP_SIMD))
#define {N}_GCC_SIMD(directive) _Pragma(directive) /* (loops clang 14 leaves scalar: Tile) */
#else
#define {N}_GCC_SIMD(directive)
#endif
#ifdef __GNUC__ /* (a popcount: no table load between a block's mask and the next block's stores) */
#define {N}_COUNT8(m8) ((size_t)__builtin_popcount(m8))
#else
#define {N}_COUNT8(m8) ((size_t){N}_PACK[m8][8])
#endif
#ifdef __clang__ /* (clang 14 unrolled the density scan's 16 lanes whole, and vectorised only part) */
#define {N}_NO_UNROLL _Pragma("clang loop unroll(disable)")
#else
#define {N}_NO_UNROLL
#endif
typedef struct {{
    size_t group; /* the first cell of the group it holds (SIZE_MAX: none yet) */
    long n;       /* its candidates (-1: too many, the per-particle scan) */
    long cells;   /* the group's cells along x in this pass ({name}_tile_cells) */
    long x0, span, cols; /* its first column of cells along x, a reach in columns, its columns */
    size_t col[{N}_TILE_COLS + 1]; /* the first candidate of each column, then the end */
    long shift[{N}_TILE_COLS]; /* in the group's columns of its own row: particle i is candidate i - shift */
    double centre[3]; /* the group's centre: the positions are relative to it */
    double ref[{N}_TILE_FIELDS]; /* the reference of each relative array */
    float *f;     /* {N}_TILE_FIELDS arrays of {N}_TILE_STRIDE floats */
}} {name}_cell_tile;

/* The cells along x of a group in this evaluation: at most NAME_TILE_CELLS, as many as
 * make a tile (the group's columns of cells and a reach's each side, of 3 x 3 rows) of
 * {TILE_FILL!r} NAME_TILE_CAP candidates at the mean density of the cells, at least 1: a
 * tile that would hold more than NAME_TILE_CAP scans per particle (h of many spacings). */
static long {name}_tile_cells(const l2c_cells *c)
{{
    const size_t cells = (size_t)c->n[0] * (size_t)c->n[1] * (size_t)c->n[2];
    const double column = 9.0 * (double)c->start[cells] / (double)cells; /* (candidates a column) */
    const double reach = (double)l2c_cell_span(c, 0, c->reach);
    const double fit = {TILE_FILL!r} * {N}_TILE_CAP / (column > 1.0 ? column : 1.0) - 2.0 * reach;
    return fit >= (double){N}_TILE_CELLS ? {N}_TILE_CELLS : fit >= 1.0 ? (long)fit : 1;
}}

/* The rows of the tile of the group that holds cell `cell`: for each row of cells
 * (y, z) within the reach, the cells along x within the reach of the group, one range
 * [begin[r], end[r]) of the cell order, the row's first cell row[r]; *self: the group's
 * own row; columns: the first and last cell along x, a reach in cells.  The group's
 * centre into centre, the largest offset from it of the tile's cells into *offset.
 * Returns the number of rows, -1 if more than 9. */
static int {name}_cell_tile_rows(const l2c_cells *c, size_t cell, long cells, double *centre, size_t *begin,
{" " * (len(name) + 26)}size_t *end, size_t *row, long *columns, int *self, double *offset)
{{
    long ci[3], span[3];
    ci[0] = (long)(cell % (size_t)c->n[0]);
    ci[1] = (long)(cell / (size_t)c->n[0] % (size_t)c->n[1]);
    ci[2] = (long)(cell / (size_t)c->n[0] / (size_t)c->n[1]);
    ci[0] -= ci[0] % cells;
    for (int a = 0; a < 3; ++a) span[a] = l2c_cell_span(c, a, c->reach); /* (as l2c_cell_range) */
    const long last = ci[0] + cells - 1 < c->n[0] - 1 ? ci[0] + cells - 1 : c->n[0] - 1;
    const long x0 = ci[0] - span[0] > 0 ? ci[0] - span[0] : 0;
    const long x1 = last + span[0] < c->n[0] - 1 ? last + span[0] : c->n[0] - 1;
    centre[0] = c->lo[0] + 0.5 * (double)(ci[0] + last + 1) * c->width[0];
    centre[1] = c->lo[1] + ((double)ci[1] + 0.5) * c->width[1];
    centre[2] = c->lo[2] + ((double)ci[2] + 0.5) * c->width[2];
    const double across = ((double)span[1] + 0.5) * c->width[1] > ((double)span[2] + 0.5) * c->width[2]
                              ? ((double)span[1] + 0.5) * c->width[1] : ((double)span[2] + 0.5) * c->width[2];
    const double below = centre[0] - (c->lo[0] + (double)x0 * c->width[0]);
    const double above = c->lo[0] + (double)(x1 + 1) * c->width[0] - centre[0];
    const double along = below > above ? below : above;
    *offset = across > along ? across : along;
    columns[0] = x0;
    columns[1] = x1;
    columns[2] = span[0];
    int rows = 0;
    const long y0 = ci[1] - span[1] > 0 ? ci[1] - span[1] : 0, z0 = ci[2] - span[2] > 0 ? ci[2] - span[2] : 0;
    for (long oy = y0; oy <= ci[1] + span[1] && oy < c->n[1]; ++oy)
        for (long oz = z0; oz <= ci[2] + span[2] && oz < c->n[2]; ++oz) {{
            if (rows == 9) return -1;
            const size_t base = ((size_t)oz * (size_t)c->n[1] + (size_t)oy) * (size_t)c->n[0];
            row[rows] = base;
            begin[rows] = c->start[base + (size_t)x0];
            end[rows] = c->start[base + (size_t)x1 + 1];
            if (oy == ci[1] && oz == ci[2]) *self = rows;
            ++rows;
        }}
    return rows;
}}"""
    )


#: emit/vector.py's call of a pair function adding into per-pair locals, then into the sums
Accumulated = Callable[[PairFunction, Sequence[str], "str | None", "str | None"], list[Node]]


class Tile:
    """The tile branch of one candidate loop (its pair function ``fn``, the float
    scan's cutoff ``lines`` and skip conditions ``conds``; ``accumulated`` and the
    reductions' ``clause`` as emit/vector.py prints them)."""

    def __init__(
        self,
        fn: PairFunction,
        g: Geometry,
        arrays: Sequence[TileArray],
        lines: Sequence[str],
        conds: Sequence[str],
        accumulated: Accumulated,
        clause: str,
        keep: TileKeep | None = None,
    ) -> None:
        self.fn, self.g, self.arrays = fn, g, list(arrays)
        self.accumulated, self.clause = accumulated, clause
        self.keep = keep
        self.N = g.name.upper()
        force = list(keep.lines) if keep else []
        self.with_h = any("rel_h" in _tokens(line) for line in [*lines, *force])
        self.lines = [_swap(line) for line in lines]
        self.force_lines = [_swap(line) for line in force]
        self.conds = list(conds)
        self.variant = tile_function(fn, arrays)
        self.fields = fields(arrays, self.with_h)
        #: the tile's size in arrays of NAME_TILE_STRIDE floats
        self.size = len(self.fields)

    def _views(self, const: bool) -> list[Node]:
        q = "const float *const" if const else "float *const"
        return [Stmt(f"{q} {f} = tile->f + {k} * {self.N}_TILE_STRIDE;") for k, f in enumerate(self.fields)]

    def build(self) -> list[Node]:
        """The tile of particle i's group, when the thread's tile holds another."""
        N, axes = self.N, self.g.axes
        copy = [Stmt("const size_t u = t + (j - b);")]
        copy += [Stmt(f"tile_{a}[u] = (float)(p_{a}[j] - centre_{a});") for a in axes]
        if self.with_h:
            copy.append(Stmt("tile_h[u] = (float)p_h[j];"))
        refs: list[Node] = []
        for k, a in enumerate(self.arrays):
            if a.relative_to:
                first = f"{a.pointer}[tile_begin[tile_self]]"
                refs.append(Stmt(f"const double ref_{k} = tile->ref[{k}] = {first};"))
                copy.append(Stmt(f"{a.copy}[u] = (float)({a.pointer}[j] - ref_{k});"))
            else:
                copy.append(Stmt(f"{a.copy}[u] = (float){a.pointer}[j];"))
        pad = " = ".join(f"{f}[u]" for f in self.fields)
        # (column by column, each column's cells of the 9 rows: a particle's window of
        # columns, Tile.window, is then one range of the tile)
        column = (
            Stmt("const size_t at = (size_t)cx + tile_row[r];"),
            Stmt("const size_t b = ctx->cells.start[at], e = ctx->cells.start[at + 1];"),
            Stmt("if (r == tile_self) tile->shift[cx - tile_columns[0]] = (long)b - (long)t;"),
            Stmt(f'{N}_SIMD("omp simd")'),
            For("size_t j = b", "j < e", "++j", tuple(copy)),
            Stmt("t += e - b;"),
        )
        fill: list[Node] = [
            *self._views(False),
            *(Stmt(f"const double centre_{a} = tile->centre[{k}];") for k, a in enumerate(axes)),
            *refs,
            Stmt("size_t t = 0;"),
            Stmt("tile->x0 = tile_columns[0];"),
            Stmt("tile->span = tile_columns[2];"),
            Stmt("tile->cols = tile_columns[1] - tile_columns[0] + 1;"),
            For(
                "long cx = tile_columns[0]",
                "cx <= tile_columns[1]",
                "++cx",
                (
                    Stmt("tile->col[cx - tile_columns[0]] = t;"),
                    For("int r = 0", "r < tile_rows", "++r", column),
                ),
            ),
            Stmt("tile->col[tile->cols] = t;"),
            Stmt(f"for (size_t u = t; u < t + {BLOCK}; ++u)\n{cprint.INDENT}{pad} = 0.0F;"),
        ]
        return [
            Stmt("size_t tile_begin[9], tile_end[9], tile_row[9], tile_n = 0;"),
            Stmt("long tile_columns[3] = { 0, -1, 0 };"),
            Stmt("int tile_self = 0;"),
            Stmt("double tile_offset = 0.0, tile_hmin = HUGE_VAL;"),
            Stmt(
                f"const int tile_rows = {self.g.name}_cell_tile_rows(&ctx->cells, tile_cell, tile->cells, "
                "tile->centre, tile_begin, tile_end, tile_row, tile_columns, &tile_self, &tile_offset);"
            ),
            For(
                "int r = 0",
                "r < tile_rows",
                "++r",
                (
                    Stmt("tile_n += tile_end[r] - tile_begin[r];"),
                    # (gcc: a vector min, as the reach test's; clang 14 vectorises no min of doubles)
                    Stmt(f'{N}_GCC_SIMD("omp simd reduction(min:tile_hmin)")'),
                    For(
                        "size_t j = tile_begin[r]",
                        "j < tile_end[r]",
                        "++j",
                        (Stmt("tile_hmin = p_h[j] < tile_hmin ? p_h[j] : tile_hmin;"),),
                    ),
                ),
            ),
            Stmt("tile->group = tile_group;"),
            Stmt("/* 2^-24 of two offsets from the centre, against the smallest reach (TILE_TOL) */"),
            Stmt(
                f"const int tile_holds = 0x1p-23 * tile_offset\n{cprint.INDENT}"
                f"<= {N}_TILE_TOL * {N}_KERNEL_SUPPORT * tile_hmin;"
            ),
            Stmt(
                f"tile->n = tile_rows < 0 || tile_n > {N}_TILE_CAP || !tile_holds\n{cprint.INDENT}"
                f"|| tile_columns[1] - tile_columns[0] >= {N}_TILE_COLS ? -1 : (long)tile_n;"
            ),
            If("tile->n >= 0", tuple(fill)),
        ]

    def _flush(self, buffer: str = "tile_j") -> list[Node]:
        """The call of the tile's pair loop (:meth:`function`) over ``buffer``, emptied."""
        pairs = self.function()
        names = {"tile_j": buffer}
        args = [
            f"&{p.name[len('total_') :]}" if p.reduction else names.get(p.name, p.name) for p in pairs.params
        ]
        call = PairsCall(cprint.pair_call(pairs, args), function=pairs)
        return [call, Stmt("tile_held = 0;")]

    def _args(self) -> list[tuple[Param, str]]:
        """The tile pair function's parameters, each with the name the pair loop passes:
        its own for a pair's (j, r2, dx: the loop's _k), a copy in the tile for an array,
        ``X_tile`` for a relative i-value, the name itself otherwise."""
        local = {"j", "r2", *(f"d{a}" for a in self.g.axes)}
        copies = {a.pointer: a.copy for a in self.arrays}
        relative = {a.relative_to for a in self.arrays if a.relative_to}
        out = []
        for p in self.variant.params:
            if p.name in local:
                out.append((p, f"{p.name}_k"))
            elif p.name in copies:
                out.append((Param("const float *const", copies[p.name]), copies[p.name]))
            elif p.name in relative:
                out.append((Param("const float", f"{p.name}_tile"), f"{p.name}_tile"))
            else:
                out.append((p, p.name))
        return out

    def function(self) -> PairFunction:
        """``NAME_PASS_tile_pairs``: the pair loop over the tile's buffer, the sums read
        from their pointers and written back around it (inlined: the additions those of
        the loop printed in place), printed once per pass.  In a build with kept lists
        (``self.keep``) it also runs over them, each pair weighed by the pass's own
        cutoff (:meth:`_weight`: 1 for every pair of the tile's buffer, whose scan
        decided that cutoff on the same float32 r2; a product by 1.0 changes no sum)."""
        kept = self.keep is not None
        axes = self.g.axes
        params = [Param("const size_t", "tile_held"), Param("const uint32_t *const", "tile_j")]
        params += [Param("const float", f"tile_{a}_i") for a in axes]
        params += [Param("const float *const", f"tile_{a}") for a in axes]
        if kept:
            params += self._weight()[1]
        params += [p for p, arg in self._args() if not p.reduction and arg == p.name]
        sums = [(r, self.fn.value_type(r.name)) for r in self.fn.reductions]
        params += [Param(f"{t} *const", f"total_{r.name}", True) for r, t in sums]
        unique = list({p.name: p for p in params}.values())
        body = cprint.through_pointers([(r.name, t) for r, t in sums], cprint.lines(self._loop(kept)))
        what = (
            "The pairs in the tile's buffer (tile_held of them): the float32 vector loop over\n"
            "them, called where the tile's scan fills the buffer and after it."
        )
        if kept:
            what += (
                "\nAnd over each chunk of a kept list (emit/kept.py), each pair weighed 1 or 0 by\n"
                "the pass's own cutoff (the list holds both passes' pairs)."
            )
        return PairFunction(self.variant.name + "s", tuple(unique), tuple(body), self.fn.reductions, what)

    def _weight(self) -> tuple[list[Node], list[Param]]:
        """The pass's own cutoff for pair kh of a kept list (the union of both passes'
        cutoffs, less i itself): the cutoff lines and ``pair_w``, 1.0F within it, 0.0F
        beyond, as the tile's scan decides it (the same float32 r2 and lines); and the
        parameters they read (the tile's h, particle i's values).  A product, not a
        select: gcc 12 left the loop scalar with a select; the pairs beyond one cutoff
        are within the other, where each pair term is finite (the kernel clamped)."""
        swap = {"j": "j_k", "r2": "r2_k"}
        lines = [_rename(line, swap) for line in self.lines]
        outs = [f"(r2_k >= (float)({c[6:]}))" for c in self.conds if c != "j == i"]
        nodes: list[Node] = [Stmt(line) for line in lines]
        nodes.append(Stmt(f"const float pair_w = {' | '.join(outs) or '0'} ? 0.0F : 1.0F;"))
        names = [t for line in [*lines, *outs] for t in _tokens(line) if t.endswith("_i") or t == "tile_h"]
        params = [
            Param("const float *const" if t == "tile_h" else "const double", t) for t in dict.fromkeys(names)
        ]
        return nodes, params

    def _loop(self, kept: bool) -> list[Node]:
        body: list[Node] = [Stmt("const uint32_t j_k = tile_j[kh];")]
        names = {p.name for p in self.fn.params}
        for a in self.g.axes:
            body.append(Stmt(f"const float d{a}_k = tile_{a}_i - tile_{a}[j_k];"))
        if "r2" in names:
            body.append(Stmt(f"const float r2_k = {' + '.join(f'd{a}_k * d{a}_k' for a in self.g.axes)};"))
        args = [arg for _, arg in self._args()]
        weight = None
        if kept:
            body += self._weight()[0]
            weight = "pair_w"
        # (padded to whole vectors, the padding masked, it measured no faster: gcc then
        # also reported the loop's unconverted copy "couldn't vectorize")
        body += [self._partial(n) for n in self.accumulated(self.variant, args, None, weight)]
        partial: list[Node] = []
        after: list[Node] = []
        for r in self.fn.reductions:
            mine = self._partial(r.name)
            partial.append(Stmt(f"float {mine} = {'0.0F' if r.op == 'sum' else '-HUGE_VALF'};"))
            after.append(
                Stmt(f"{r.name} += {mine};")
                if r.op == "sum"
                else Stmt(f"{r.name} = {mine} > {r.name} ? {mine} : {r.name};")
            )
        loop = [
            *partial,
            Stmt(f'{self.N}_SIMD("omp simd {self._partial(self.clause)}")'),
            For("size_t kh = 0", "kh < tile_held", "++kh", tuple(body)),
            *after,
        ]
        return [Block(tuple(loop), "float partial sums (at most NAME_PAIR_CHUNK pairs), then the sums")]

    def _partial(self, item: Any) -> Any:
        """A line (or a node) with each sum of the pass renamed to the pair loop's float
        partial sum of it: the pair terms are float32, and widening each of them into the
        double sums cost a conversion and a double add (two vectors) per term and lane;
        a float sum over at most NAME_PAIR_CHUNK pairs (spread over the lanes) loses
        ~sqrt(its terms per lane) x 2^-24 of them, far within docs/precision.md's bound."""
        if isinstance(item, Stmt):
            return Stmt(self._partial(item.text))
        if not isinstance(item, str):
            return item
        names = {r.name for r in self.fn.reductions}
        return "".join(f"{t}_tile" if t in names else t for t in _tokens(item))

    def _test(self, mask: str, lines: Sequence[str]) -> list[Node]:
        """The vector loop of a block of the tile's scan: bit ks of scan_mask set where
        candidate scan_0 + ks is not ``mask`` (out of reach, a C expression of r2 and
        the cutoff ``lines``)."""
        N, axes = self.N, self.g.axes
        test = [
            Stmt("const size_t j = scan_0 + (size_t)ks;"),
            *(Stmt(f"const float d{a} = tile_{a}_i - tile_{a}[j];") for a in axes),
            Stmt(f"const float r2 = {' + '.join(f'd{a} * d{a}' for a in axes)};"),
            *map(Stmt, lines),
            Stmt(f"scan_mask |= -(unsigned int)!({mask}) & {N}_BIT[ks];"),
        ]
        return [
            Stmt(f'{N}_SIMD("omp simd reduction(|:scan_mask)")'),
            Stmt(f"{N}_NO_UNROLL"),
            For("int ks = 0", f"ks < {BLOCK}", "++ks", tuple(test)),
        ]

    def _compact(self, into: str, at: str) -> For:
        """The candidates of scan_mask appended to ``into`` at ``at``, 8 at a time."""
        N = self.N
        store = f"{into}[{at} + (size_t)q] = base + pack[q];"
        compact = (  # (32-bit positions: the 8 stores one vector; 0.94 of the time of bytes)
            Stmt("const unsigned int m8 = (scan_mask >> k8) & 255u;"),
            Stmt(f"const unsigned int *const pack = {N}_TILE_PACK[m8];"),
            Stmt("const unsigned int base = (unsigned int)scan_0 + (unsigned int)k8;"),
            # (omp simd for gcc: without it gcc 12 stored the first 8 of each block one by
            # one, the second 8 as a vector; 0.92 of the mixed build's time with it.  clang
            # 14 reports such a loop not vectorised, and needs no pragma: NAME_GCC_SIMD)
            Stmt(f'{N}_GCC_SIMD("omp simd")'),
            For("int q = 0", "q < 8", "++q", (Stmt(store),)),
            Stmt(f"{at} += {N}_COUNT8(m8);"),
        )
        return For("int k8 = 0", f"k8 < {BLOCK}", "k8 += 8", compact)

    def _block_head(self, self_too: bool, keeping: bool = False) -> list[Node]:
        head: list[Node] = [
            Stmt(f"const int scan_n = (int)(tile_hi - scan_0 < {BLOCK} ? tile_hi - scan_0 : {BLOCK});"),
        ]
        if keeping:  # (i is the list's first; a particle that does not keep has its own in its set)
            head.append(Stmt("const int scan_self = tile_keeps ? (int)(tile_i - (long)scan_0) : -1;"))
        elif self_too:
            # (no condition: one on scan_0 let gcc split the loop at i's block, the copy unvectorised;
            # |tile_i - scan_0| < 2 NAME_TILE_CAP)
            head.append(Stmt("const int scan_self = (int)(tile_i - (long)scan_0);"))
        return head + [
            Stmt("unsigned int scan_mask = 0; /* bit ks: candidate scan_0 + ks is within reach */")
        ]

    @staticmethod
    def _outs(conds: Sequence[str]) -> list[str]:
        return ["ks == scan_self" if c == "j == i" else f"r2 >= (float)({c[6:]})" for c in conds]

    def _prelude(self) -> list[Node]:
        """Particle i's values relative to its tile (and the tile's views)."""
        axes = self.g.axes
        out: list[Node] = [
            *self._views(True),
            *(
                Stmt(f"const float tile_{a}_i = (float)({a}_i - tile->centre[{k}]);")
                for k, a in enumerate(axes)
            ),
        ]
        for k, a in enumerate(self.arrays):
            if a.relative_to:
                mine = a.relative_to
                out.append(Stmt(f"const float {mine}_tile = (float)({mine} - tile->ref[{k}]);"))
        return out + self.window("j == i" in self.conds or self.keep is not None)

    @staticmethod
    def window(self_too: bool) -> list[Node]:
        """Particle i's window of the tile, [tile_lo, tile_hi): the columns of cells
        within a reach of its own, every candidate within its reach (the tile's rows
        are those of its group, whose columns reach as far): ~2 reaches and an eighth
        along x, of the tile's ~2 + TILE_CELLS / 8.  And, where the scan skips i, i's
        candidate in the tile (``self_too``)."""
        out: list[Node] = [
            Stmt(
                "const long tile_c = (long)(tile_cell % (size_t)ctx->cells.n[0]) - tile->x0; /* i's column */"
            ),
            Stmt("const long tile_c0 = tile_c - tile->span, tile_c1 = tile_c + tile->span + 1;"),
            Stmt("const size_t tile_lo = tile->col[tile_c0 > 0 ? tile_c0 : 0];"),
            Stmt("const size_t tile_hi = tile->col[tile_c1 < tile->cols ? tile_c1 : tile->cols];"),
        ]
        if self_too:
            out.append(
                Stmt("const long tile_i = (long)i - tile->shift[tile_c]; /* i's candidate in the tile */")
            )
        return out

    def scan(self, keeping: bool = False) -> list[Node]:
        """For particle i: every candidate of its window tested in blocks, those within
        reach compacted into tile_j (8 at a time), the pair loop over them.
        ``keeping``: the density tile of a build with kept lists (emit/kept.py), where
        particle i's list has room (``tile_keeps``): i itself first, then each candidate
        within the union of its cutoff and the force pass's, and each buffer appended to
        i's list before its pair loop runs (weighed by its own cutoff: :meth:`_weight`)."""
        N = self.N
        outs = ["ks >= scan_n", *self._outs(self.conds)]
        mask = " | ".join(f"({m})" for m in outs)
        lines = self.lines
        flush: list[Node] = self._flush()
        declare: list[Node] = []
        if keeping:
            assert self.keep
            mine = " | ".join(f"({m})" for m in self._outs(self.conds))
            conds = [c for c in self.keep.conds if c != "j == i"]
            force = " | ".join(f"(r2 >= tile_open * (float)({c[6:]}))" for c in conds)
            # (one loop, its mask the particle's: the union where it keeps, else its own: the
            # force cutoff's part then r2 >= 0, all out, and no candidate is i; a loop more
            # would be a vector loop more per pass; terms of tile_keeps measured slower)
            mask = f"(ks >= scan_n) | (ks == scan_self) | (({mine}) & ({force}))"
            lines = [*self.lines, *self.force_lines]
            flush = [*self._flush("tile_to")[:-1], If("tile_keeps", tuple(self._advance())), flush[-1]]
            declare = [
                If("ctx->kept.on", (Stmt("l2c_keep_begin(&ctx->kept, &keeping, 1);"),)),
                Stmt("/* (room for i, its window and a block's padding: no half-made list) */"),
                Stmt(
                    "const int tile_keeps = keeping.on\n"
                    f"{cprint.INDENT}&& keeping.end - keeping.pos >= tile_hi - tile_lo + 1 + {BLOCK};"
                ),
                Stmt("keeping.on = tile_keeps;"),
                Stmt(
                    "const float tile_open = tile_keeps ? 1.0F : 0.0F; /* (0: the force cutoff left out) */"
                ),
            ]
        block: list[Node] = [
            *self._block_head("j == i" in self.conds, keeping),
            If(f"tile_held > {N}_PAIR_CHUNK - {BLOCK}", tuple(flush)),
            *self._test(mask, lines),
            self._compact("tile_to" if keeping else "tile_j", "tile_held"),
        ]
        first: list[Node] = [
            # (a keeping particle's buffer is its list: the pair loop reads the chunks in place)
            Stmt("uint32_t *tile_to = tile_keeps ? ctx->kept.j + keeping.pos : tile_j;"),
            If("tile_keeps", (Stmt("tile_to[tile_held++] = (uint32_t)tile_i; /* (i: not a force pair) */"),)),
        ]
        return [
            *declare,
            Stmt("size_t tile_held = 0; /* (size_t: under -fwrapv, the JIT's flags, int indices cost) */"),
            # (unsigned: gcc 12's znver3 tuning gathers signed 32-bit indices with vgatherdps,
            # measured 10 % slower than its scalar loads; 64-bit ones slower still)
            Stmt(f"uint32_t tile_j[{N}_PAIR_CHUNK]; /* the candidates within reach */"),
            *(first if keeping else []),
            # (the tile's own indices: a loop over the window's, from 0, took 1.04x the time at N = 1e4)
            For(
                "size_t scan_0 = tile_lo",
                "scan_0 < tile_hi",
                f"scan_0 += {BLOCK}",
                tuple(block),
                "i's window",
            ),
            *flush[:-1],
        ]

    @staticmethod
    def _advance() -> list[Node]:
        """Past the chunk of particle i's kept list its pair loop has run over."""
        return [Stmt("keeping.pos += tile_held;"), Stmt("tile_to = ctx->kept.j + keeping.pos;")]

    def _kept_pairs(self, list_at: str, count: str) -> list[Node]:
        """The pair loop over a kept list (``count`` tile indices at ``list_at``), in place,
        NAME_PAIR_CHUNK at a time (the float partial sums' bound)."""
        N = self.N
        pairs = self.function()
        names = {"tile_held": "kept_held", "tile_j": f"{list_at} + kept_k"}
        left = f"{count} - kept_k"
        args = [
            f"&{p.name[len('total_') :]}" if p.reduction else names.get(p.name, p.name) for p in pairs.params
        ]
        chunk = (
            Stmt(f"const size_t kept_held = {left} < {N}_PAIR_CHUNK ? {left} : {N}_PAIR_CHUNK;"),
            PairsCall(cprint.pair_call(pairs, args), function=pairs),
        )
        return [For("size_t kept_k = 0", f"kept_k < {count}", f"kept_k += {N}_PAIR_CHUNK", chunk)]

    def _kept_read(self) -> list[Node]:
        """The force tile: particle i's kept list where it has one (less its count and i
        itself), else the scan."""
        listed = (
            Stmt("const uint32_t *const kept_list = ctx->kept.j + ctx->kept.at[i] + 2; /* (its count, i) */"),
            Stmt("const size_t kept_n = ctx->kept.n[i] - 2;"),
            *self._kept_pairs("kept_list", "kept_n"),
        )
        cond = "ctx->kept.on && ctx->kept.n[i] != L2C_KEPT_NONE"
        return [If(cond, listed, tuple(self.scan()), "kept by the density tile (emit/kept.py)")]

    def branch(self, per_particle: Sequence[Node]) -> list[Node]:
        """The cell list's candidate loop: the tile where the thread has one, else ``per_particle``."""
        return [
            Stmt(
                f"{self.g.name}_cell_tile *const tile = ctx->tiles ? ctx->tiles + l2c_thread_rank() : NULL;"
            ),
            Stmt("const size_t tile_cell = ctx->cells.cell[i];"),
            # (each pass starts with no group in its tiles: the groups' length, once a pass)
            If(
                "tile && tile->group == (size_t)-1",
                (Stmt(f"tile->cells = {self.g.name}_tile_cells(&ctx->cells);"),),
            ),
            Stmt(
                "const size_t tile_group = tile_cell - tile_cell % (size_t)ctx->cells.n[0] "
                "% (size_t)(tile ? tile->cells : 1); /* its first cell */"
            ),
            If("tile && tile->group != tile_group", tuple(self.build()), comment="a new group: its tile"),
            If("tile && tile->n >= 0", tuple(self._prelude() + self._particle()), tuple(per_particle)),
        ]

    def _particle(self) -> list[Node]:
        if self.keep is None:
            return self.scan()
        return self.scan(keeping=True) if self.keep.records else self._kept_read()


def _swap(line: str) -> str:
    """A line of the float scan's cutoff reading the tile's h instead of rel_h."""
    return _rename(line, {"rel_h": "tile_h"})


def _rename(line: str, names: dict[str, str]) -> str:
    return "".join(names.get(t, t) for t in _tokens(line))
