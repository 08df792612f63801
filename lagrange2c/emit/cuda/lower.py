"""Lowering of the loop IR for the CUDA target: one thread per particle i.

The C target (:mod:`lagrange2c.emit.cprint`) walks rows of cells with their periodic
images and, for adaptive h, layers of cells.  On the device one thread gathers for
one particle i: it visits the cells within the loop's radius of particle i (the
grid of the device cell list, ``NAME_dgrid``), each cell's particles j in order,
and takes the minimum image per pair on a periodic axis (as the C target's host
lists do), so a thread needs no per-image bookkeeping.  The pair body is the same
:class:`~lagrange2c.emit.loopir.PairFunction` the C target prints.

``device_statements`` puts these loops in place of the loop IR's candidate loops
(also inside a Newton iteration and a fused pass); the other nodes of a pass are
lowered by the C target's :func:`~lagrange2c.emit.cprint.statements`, and
``pass_body`` is the whole body of a pass's kernel.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Union

from lagrange2c.emit import cprint
from lagrange2c.emit.loopir import (
    CONTINUE,
    PASSIVE,
    Block,
    CandidateLoop,
    For,
    FusedPass,
    Geometry,
    If,
    NewtonIteration,
    Node,
    ParticleLoop,
    PassFunction,
    Statement,
    Stmt,
    Store,
)

#: the search radius of a symmetric pass on the device: the larger of the two kernels
#: (support * max(h_i, h_j)) is at most support * max(h_i, the largest h)
SYMMETRIC_RADIUS = "l2c_reach"

#: the C nodes of a thread's code (no preprocessor lines: a thread has no pragmas)
DeviceNode = Union[Stmt, Block, For, If]


def pair_body(loop: CandidateLoop, g: Geometry) -> list[Node]:
    """Candidate j of particle i: the C target's (a periodic axis by the minimum image:
    the device's cell walk does not track which image of the box a cell lies in)."""
    return cprint.pair_body(loop.body, g, images=False)


def _cells(loop: CandidateLoop, g: Geometry) -> list[DeviceNode]:
    """The cells within ``loop.radius`` of particle i, outermost axis first (x, the
    fastest index of a cell, innermost: the j of a row are close in memory).  Layered
    (adaptive h, symmetric passes): a cell is visited only if some kernel of a pair can
    reach it, from the largest h in it; the distance to a cell is a sum over axes, so a
    layer already out of the search radius is skipped whole (as the C target's layers)."""
    d = len(g.axes)
    layered = "cell_layers" in loop.sources
    pair: tuple[Node, ...] = (
        For("size_t j = d->start[cell]", "j < d->start[cell + 1]", "++j", tuple(pair_body(loop, g))),
    )
    if layered:
        pair = (
            Stmt("const double h_cell = d->cell_hmax[cell] > h_i ? d->cell_hmax[cell] : h_i;"),
            Stmt(f"const double reach_cell = {g.support} * h_cell;"),
            If("gap2_0 >= reach_cell * reach_cell", (CONTINUE,)),
        ) + pair
    inner: tuple[Node, ...] = (
        Stmt(
            "const long long cell = "
            + " + ".join(
                ["c0"] + [f"c{k} * {' * '.join(f'grid->ncell[{m}]' for m in range(k))}" for k in range(1, d)]
            )
            + ";"
        ),
    ) + pair
    for k in range(d):
        wrap = f"{g.name}_wrap_cell(o{k}, grid->ncell[{k}])" if g.periodic[k] else f"o{k}"
        gap: tuple[Node, ...] = ()
        if layered:
            outer = f"gap2_{k + 1} + " if k < d - 1 else ""
            box = g.box_size[k] if g.periodic[k] else "0.0"
            gap = (
                Stmt(
                    f"const double gap2_{k} = {outer}{g.name}_cell_gap2(grid, {k}, {box}, "
                    f"{g.axes[k]}_i, o{k});"
                ),
                If(f"gap2_{k} >= {loop.radius} * {loop.radius}", (CONTINUE,)),
            )
        inner = (
            For(
                f"long long o{k} = first{k}",
                f"o{k} <= last{k}",
                f"++o{k}",
                gap + (Stmt(f"const long long c{k} = {wrap};"),) + inner,
            ),
        )
    spans = [Stmt(f"long long first{k}, last{k};") for k in range(d)]
    spans += [
        Stmt(
            f"{g.name}_cell_span(grid, {k}, {int(g.periodic[k])}, {a}_i, {loop.radius}, &first{k}, &last{k});"
        )
        for k, a in enumerate(g.axes)
    ]
    (outermost,) = inner  # (the loop over the last axis: d >= 1)
    assert isinstance(outermost, For)
    return [*spans, outermost]


def candidate_loop(loop: CandidateLoop, g: Geometry) -> list[DeviceNode]:
    """The CUDA C nodes of a candidate loop, in the scope of particle i's thread: a
    symmetric cutoff searches the device's largest reach (``SYMMETRIC_RADIUS``), the
    others their own radius; the host lists are no source on the device."""
    if loop.pair_once:  # (each thread adds to its own sums only: no j > i loop)
        raise ValueError("the device gathers: a pair-once candidate loop has no CUDA lowering")
    if loop.cutoff == "symmetric":
        loop = dataclasses.replace(loop, radius=SYMMETRIC_RADIUS)
    if loop.sources == ("all_pairs",):
        return [For("size_t j = 0", "j < d->n", "++j", tuple(pair_body(loop, g)))]
    head: list[DeviceNode] = []
    if loop.radius == SYMMETRIC_RADIUS:
        head.append(
            Stmt(f"const double {SYMMETRIC_RADIUS} = {g.support} * (h_i > grid->h_max ? h_i : grid->h_max);")
        )
    return [Block(tuple(head + _cells(loop, g)), "the candidates: the device cells within the radius")]


def device_statements(nodes: Sequence[Statement], g: Geometry) -> list[Statement]:
    """The statements of a pass's loop body with what the device does its own way
    lowered here: the candidate loops (over the device cells), and inside the Newton
    iteration and the fused pass; the rest (loads, stores, reductions, the iteration's
    control flow) is the C target's lowering (cprint.statements) of the same nodes.

    The device evaluates every particle (no subset evaluation): a store skipped for
    the passive particles of a subset (``Store.unless`` = ``loopir.PASSIVE``) is
    unconditional here."""
    out: list[Statement] = []
    for node in nodes:
        if isinstance(node, CandidateLoop):
            out += candidate_loop(node, g)
        elif isinstance(node, NewtonIteration):
            out.append(
                dataclasses.replace(
                    node,
                    body=tuple(device_statements(node.body, g)),
                    inside=tuple(device_statements(node.inside, g)),
                    stores=tuple(device_statements(node.stores, g)),
                )
            )
        elif isinstance(node, FusedPass):
            out.append(dataclasses.replace(node, nodes=tuple(device_statements(node.nodes, g))))
        elif isinstance(node, Store) and node.unless == PASSIVE:
            out.append(dataclasses.replace(node, unless=None))
        else:
            out.append(node)
    return out


def pass_body(fn: PassFunction, g: Geometry) -> list[Node]:
    """The body of a pass's kernel after its thread prologue (i, p, ctx, grid): the
    pointer copies, the finite check, the caller's index oi, the loads of particle i
    and the loop body, lowered for the device.  The loop's trip space is the
    kernel's threads (every particle, in cell order)."""
    loop = fn.loop
    if not isinstance(loop, ParticleLoop):  # (pair-once: its gather variant serves the device)
        raise ValueError(
            f"{fn.name}: the device lowers one loop over the particles, not {type(loop).__name__}"
        )
    body: list[Node] = [*map(cprint.pointer, fn.pointers), Stmt("double finite_check = 0.0;")]
    if loop.output_index:
        body.append(Stmt("const size_t oi = ctx->order[i];"))
    body += [cprint.load(node) for node in loop.loads]
    return body + cprint.statements(device_statements(loop.body, g), g)
