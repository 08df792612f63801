"""The adaptive-h Newton iteration's candidates, kept from one iteration to the next
(the scalar lowering, ``[codegen] vector = false``: the default in 1D and 2D).

The same idea as emit/vector_newton.py without the vector buffer: the first iteration
scans the cells (or host lists) out to ``scan_radius``, a little more than the reach
of the current h_i, and keeps each candidate within it (j, its separation as the scan
computed it, r2) in a small local array, while it sums the pairs within the reach as
before; a later iteration whose reach is still within ``scan_radius`` loops over the
kept candidates alone, with no cell ranges, rows or images to compute and few
candidates out of reach.  The kept candidates are in the order of the scan and their
separations are the scan's, so the pairs within the reach and the order they are
added in are those of a scan at the current reach: every sum is the same bit for bit.
A reach beyond ``scan_radius``, or more candidates than the array holds, scans again.
"""

from __future__ import annotations

from dataclasses import replace

from lagrange2c.emit import cprint
from lagrange2c.emit.loopir import (
    CONTINUE,
    Block,
    Geometry,
    If,
    NewtonIteration,
    Node,
    PassFunction,
    Statement,
    Stmt,
    counted,
)
from lagrange2c.emit.vector_newton import MARGIN, kept_or_scan, lowered, radius_loop

#: the candidates one particle keeps: in 2D with cells a third of the reach, ~1.6x the
#: neighbours are within MARGIN reaches (a lattice at h = 1.3 dx: ~22 of them)
KEPT = 128


def _kept_names(g: Geometry) -> list[str]:
    return [f"d{a}" for a in g.axes] + ["r2"]


def cached(it: NewtonIteration, g: Geometry) -> NewtonIteration | None:
    """The iteration with its candidates kept between iterations, or None where it does
    not apply (not one loop over candidates with a cutoff of the radius alone)."""
    loop = radius_loop(it)
    if loop is None or loop.pair_once or loop.sources == ("all_pairs",):
        return None
    body = loop.body
    names = _kept_names(g)
    store = " ".join(f"kept_{v}[nkept] = {v};" for v in names)
    keep = (
        "if (r2 < scan_radius * scan_radius) { /* kept for the later iterations */\n"
        f"{cprint.INDENT}if (nkept < {KEPT}) {{ kept_j[nkept] = j; {store} ++nkept; }}\n"
        f"{cprint.INDENT}else kept = 0;\n"
        "}"
    )
    wide = replace(loop, radius="scan_radius", body=replace(body, cutoff_lines=(keep,)))
    again: list[Node] = [
        Stmt("const size_t j = kept_j[kk];"),
        *(Stmt(f"const double {v} = kept_{v}[kk];") for v in names),
        If(f"r2 >= {body.cutoff2}", (CONTINUE,)),
        Stmt(cprint.pair_call(body.function)),
    ]
    rescan: list[Node] = [
        Stmt(f"scan_radius = {MARGIN} * {loop.radius};"),
        Stmt("nkept = 0;"),
        Stmt("kept = 1;"),
        *cprint.candidate_loop(wide, g),
    ]
    node = kept_or_scan(loop, (counted("kk", "0", "nkept", tuple(again)),), tuple(rescan))
    prelude: list[Statement] = [
        Stmt(f"size_t kept_j[{KEPT}], nkept = 0; /* the candidates within scan_radius, in scan order */"),
        Stmt(f"double {', '.join(f'kept_{v}[{KEPT}]' for v in names)};"),
        Stmt("double scan_radius = 0.0; /* the reach the kept candidates were scanned to */"),
        Stmt("int kept = 0; /* the arrays hold them all */"),
    ]
    new_body: list[Statement] = [
        Block((node,), "the candidates within reach") if n is loop else n for n in it.body
    ]
    return replace(it, body=tuple(new_body), prelude=tuple(prelude))


def pass_function(fn: PassFunction, g: Geometry) -> PassFunction:
    """The pass with its Newton iteration's candidate loop lowered as above, where it
    applies."""
    return lowered(fn, g, cached)
