"""The force stage's candidates kept by the density pass (``[codegen] vector``, 3D, fixed h).

Both pair passes of a fixed-h 3D vector build scan the same rows of cells for each
particle (~280 candidates, a vector reach test 16 at a time and a scalar compaction)
to keep ~75.  Here the density pass, while it scans, also tests every candidate
against the force pass's cutoff (``j != i``, ``r < support * max(h_i, h_j)``: with
fixed h, h_j is an input) and appends those within it to a list (uint32 indices,
l2c_runtime.h's ``l2c_kept``); the force pass, and every later pass with the same
cutoff, loops over the list instead of scanning.  The list is split into chunks where
the force pass's own scan would have emptied its buffer (``l2c_keep_block``): each
chunk is copied into the pass's local buffer and handed to the same pair loop, so the
sums see the same pairs in the same calls and order: bit-identical to the scan.

Only where the runtime says so (``ctx->kept.on``: the cell list, every particle,
both stages, N < 2^32), and per particle only where its force cells are its density
cells (uniform h; else the force pass scans for it) and the list fits its thread's
region (``KEPT_PER`` entries a particle on average; else it scans too).  Not for
periodic builds (their buffer holds each candidate's image separation) or adaptive h.

**Float32 builds** (``tiles``: the 3D cell tiles of emit/vector_tiles.py, session 17)
keep tile indices instead, in one chunk: the density tile's scan tests each candidate
against the union of its cutoff and the force pass's (one mask, one compaction, i
itself first), its pair loop runs over the list with each pair weighed by its own
cutoff, and the force tile's (the same group: the same tile, the same indices) over
the list less i, weighed by the force cutoff.  Not the scan's pairs in its order, so
not bit-identical to the scan: the same pairs (within each pass's own float32 cutoff,
as its scan decides it) summed in another order, within float32's round-off.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Sequence

from lagrange2c.emit import cprint, precision, vector_tiles
from lagrange2c.emit.loopir import (
    CandidateLoop,
    For,
    Geometry,
    If,
    Node,
    PairBody,
    PairOnce,
    ParticleLoop,
    PassFunction,
    Stmt,
)

#: the entries of the kept lists a particle on average (uint32: 4 bytes each); the
#: regions are allocated, not touched, beyond what the lists use
KEPT_PER = 160
#: the workspace's slots l2c_kept_alloc takes
SLOTS = 4


@dataclass(frozen=True)
class Kept:
    """Which pass keeps the candidates (``density``), against which cutoff (``force``,
    the force pass's pair body, its loop's ``radius``), and which passes read them."""

    density: str
    force: PairBody
    radius: str
    users: frozenset[str]
    #: a float32 build: the cell tiles keep tile indices (vector_tiles.TileKeep)
    tiles: bool = False


@dataclass(frozen=True)
class Role:
    """One pass's part in the kept lists: it records them, reads them, or neither."""

    plan: Kept
    pass_name: str

    def records(self, loop: CandidateLoop) -> bool:
        return self.pass_name == self.plan.density and "cell_rows" in loop.sources

    def reads(self, loop: CandidateLoop) -> bool:
        plan = self.plan
        return self.pass_name in plan.users and loop.body == plan.force and loop.radius == plan.radius


def _loops(fn: PassFunction) -> list[CandidateLoop]:
    if not isinstance(fn.loop, ParticleLoop):
        return []
    return [n for n in fn.loop.body if isinstance(n, CandidateLoop)]


def _declared(lines: Sequence[str]) -> set[str]:
    """The locals the cutoff lines declare (each ``const TYPE NAME = ...;``)."""
    return {line.split("=")[0].split()[-1] for line in lines if "=" in line}


def plan(functions: Sequence[PassFunction], g: Geometry, narrowed: bool) -> Kept | None:
    """The kept lists of a vector build's passes, or None where they do not apply."""
    if len(g.axes) != 3 or g.adaptive or any(g.periodic) or not functions:
        return None
    density = _loops(functions[0])
    if len(density) != 1 or density[0].cutoff != "gather" or density[0].pair_once:
        return None
    force = [(fn, lp) for fn in functions[1:] for lp in _loops(fn) if lp.cutoff == "symmetric"]
    if not force or force[0][1].pair_once or not force[0][1].body.cutoff2:
        return None
    body, radius = force[0][1].body, force[0][1].radius
    if radius is None or _declared(body.cutoff_lines) & _declared(density[0].body.cutoff_lines):
        return None
    loads = (
        {ld.target for ld in functions[0].loop.loads}
        if isinstance(functions[0].loop, ParticleLoop)
        else set()
    )
    pointers = {p.name for p in functions[0].pointers}
    if not body.cutoff_reads <= loads | pointers | {"c"}:
        return None  # (the density pass must hold what the force cutoff reads)
    once = {fn.name for fn in functions if isinstance(fn.loop, PairOnce)}  # (NAME_PASS_once: the cell list's)
    users = frozenset(
        fn.name
        for fn, lp in force
        if lp.body == body and lp.radius == radius and not lp.pair_once and fn.name + "_once" not in once
    )
    if narrowed and not _tiled(density[0].body, body):
        return None
    return Kept(functions[0].name, body, radius, users, narrowed) if users else None


def _tiled(density: PairBody, force: PairBody) -> bool:
    """Whether both passes' candidate loops run by float32 cell tiles that can share a
    list: i in the density pass's set and not in the force pass's (it goes first in the
    list), sums only (a pair beyond a pass's cutoff is weighed 0), every value at j read
    from the tile, the cutoffs in float32."""
    for body in (density, force):
        fn = body.function
        if vector_tiles.tile_arrays(fn) is None or not {"dx", "dy", "dz"} & {p.name for p in fn.params}:
            return False
        if any(precision.float_cutoff_line(line) is None for line in body.cutoff_lines):
            return False
        if any(r.op != "sum" for r in fn.reductions) or not body.cutoff2:
            return False
    return not density.skip_self and force.skip_self


def tile_keep(role: Role | None, loop: CandidateLoop) -> vector_tiles.TileKeep | None:
    """A float32 build's tile's part in the kept lists (None: it keeps none, scans)."""
    if role is None or not role.plan.tiles:
        return None
    if role.records(loop):
        force = role.plan.force
        lines = tuple(line for line in map(precision.float_cutoff_line, force.cutoff_lines) if line)
        conds = (("j == i",) if force.skip_self else ()) + (f"r2 >= {force.cutoff2}",)
        return vector_tiles.TileKeep(True, lines, conds)
    return vector_tiles.TileKeep(False) if role.reads(loop) else None


def force_mask(kept: Kept, g: Geometry) -> tuple[list[Node], str]:
    """The force cutoff's lines and its mask (1: out of the force set), as the force
    pass's scan computes them, for a candidate j of the density pass's scan."""
    nodes = cprint.pair_body(kept.force, g, images=True)
    conds = [n.cond for n in nodes if isinstance(n, If)]
    lines: list[Node] = [Stmt(line) for line in kept.force.cutoff_lines]
    return lines, " | ".join(f"({c})" for c in conds)


def record_block(
    kept: Kept, g: Geometry, chunk: str, block: int, loop_body: list[Node], compact: For
) -> tuple[list[Node], list[Node], list[Node]]:
    """What a block (of at most ``block`` candidates, into a buffer of ``chunk``) of
    the density scan becomes: before its vector loop (a new chunk, the bound), its
    vector loop's body (``loop_body`` and the force mask into scan_kf), and its
    compaction (``compact``, the density's; while keeping, with the kept candidates
    appended in the same loop: two independent chains, measured 0.93x the time of two
    loops at N = 1e4 and 1e5)."""
    lines, mask = force_mask(kept, g)
    begin = Stmt(f"l2c_keep_block(&ctx->kept, &keeping, {chunk}, {block});")
    before: list[Node] = [If("keeping.on", (begin,))]
    inside = [*lines, Stmt(f"scan_kf[ks] = !({mask}); /* in the force pass's set */")]
    append = (
        Stmt("kept_j[kept_pos] = (uint32_t)(scan_0 + ks);"),
        Stmt("kept_pos += scan_kf[ks];"),
    )  # (rows: j ranges)
    both = (
        Stmt("uint32_t *const kept_j = ctx->kept.j;"),
        Stmt("size_t kept_pos = keeping.pos;"),
        replace(compact, body=compact.body + append),
        Stmt("keeping.pos = kept_pos;"),
    )
    return before, [*loop_body, *inside], [If("keeping.on", both, (compact,))]


def recording(kept: Kept, nodes: Sequence[Node]) -> list[Node]:
    """The density pass's candidate loop (its C nodes after the buffer's declarations):
    particle i's list begun in the cells' branch, once its cells are known."""

    def begin(cells: list[Node]) -> list[Node]:
        out: list[Node] = []
        for n in cells:
            out.append(n)
            if isinstance(n, Stmt) and n.text.startswith("l2c_cell_range("):
                same = f"l2c_same_range(geometry, c, i, {kept.radius}, first, last)"
                out.append(If("ctx->kept.on", (Stmt(f"l2c_keep_begin(&ctx->kept, &keeping, {same});"),)))
        return out

    declare = Stmt("l2c_keeping keeping = { 0, 0, 0, 0, 0, 0 }; /* i's force candidates, kept (ctx->kept) */")
    if kept.tiles:  # (the density tile begins the list: vector_tiles.Tile)
        return [declare, *nodes]
    return [declare, *cprint.cells_branch(nodes, begin)]


def recorded() -> list[Node]:
    """After the density pass's scan of particle i: its list recorded (or marked scanned)."""
    return [If("ctx->kept.on", (Stmt("l2c_keep_end(&ctx->kept, &keeping, i);"),))]


def reading(kept: Kept, nodes: Sequence[Node], flush: Sequence[Node]) -> list[Node]:
    """The force pass's candidate loop: in the cells' branch, particle i's kept list
    where there is one (each chunk copied into the buffer and its pair loop run, the
    buffer's ``flush``, where the scan would have run it), else the scan.  (A float32
    build's force tile reads its list itself: vector_tiles.Tile.)"""
    if kept.tiles:
        return list(nodes)
    copy = For("size_t kh = 0", "kh < held", "++kh", (Stmt("held_j[kh] = kept_j[kept_k + 1 + kh];"),))
    chunks = For(
        "size_t kept_k = 0",
        "kept_k < kept_n",
        "kept_k += 1 + held",
        (If("held", tuple(flush)), Stmt("held = kept_j[kept_k];"), copy),
        "each chunk, as the scan would have filled the buffer",
    )
    listed = (
        Stmt("const uint32_t *const kept_j = ctx->kept.j + ctx->kept.at[i];"),
        Stmt("const size_t kept_n = ctx->kept.n[i];"),
        chunks,
    )

    def use(cells: list[Node]) -> list[Node]:
        cond = "ctx->kept.on && ctx->kept.n[i] != L2C_KEPT_NONE"
        return [If(cond, listed, tuple(cells), "kept by the density pass (emit/kept.py)")]

    return cprint.cells_branch(nodes, use)
