"""Lowering and printing of the loop IR (:mod:`lagrange2c.emit.loopir`) as C99.

``candidate_loop`` lowers a :class:`~lagrange2c.emit.loopir.CandidateLoop` to C nodes
for the model's geometry (host lists, rows of cells with their periodic images,
layers of cells); ``lines`` prints C nodes; ``pair_function`` and ``pair_call``
print the one body of a pass and its calls.
"""

from __future__ import annotations

from lagrange2c.emit.loopir import (
    CONTINUE,
    Block,
    CandidateLoop,
    For,
    FusedPass,
    Geometry,
    If,
    Node,
    PairBody,
    PairFunction,
    Stmt,
)

INDENT = "    "


def lines(nodes: tuple[Node, ...] | list[Node], depth: int = 0) -> list[str]:
    """The C text of ``nodes``, one string per line, indented ``depth`` levels."""
    pad, out = INDENT * depth, []
    for node in nodes:
        if isinstance(node, Stmt):
            out += [pad + line for line in node.text.splitlines()]
        elif isinstance(node, If) and node.body == (CONTINUE,) and not node.orelse:
            out.append(f"{pad}if ({node.cond}) continue;")
        else:
            head = {Block: "{{", For: "for ({0.init}; {0.cond}; {0.step}) {{",
                    If: "if ({0.cond}) {{"}[type(node)].format(node)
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
    return (["/* One pair (i, j) within the cutoff: the body that every candidate loop of the pass calls. */"]
            + wrapped(f"L2C_PAIR_FUNCTION void {fn.name}(", params, ")")
            + ["{"] + [INDENT + line for line in fn.body] + ["}"])


def pair_call(fn: PairFunction) -> str:
    args = [("&" if p.reduction else "") + p.name for p in fn.params]
    return "\n".join(wrapped(f"{fn.name}(", args, ");"))


def _pair_body(body: PairBody, g: Geometry, images: bool) -> list[Node]:
    """Candidate j of particle i.  images: the cell list's loops know which image of
    the box each cell lies in (x_img is x_i less its shift), so a periodic axis needs
    no minimum image per pair; host lists and the all-pairs loop take it with a floor."""
    out: list[Node] = [If("j == i", (CONTINUE,))] if body.skip_self else []
    for a, periodic, size in zip(g.axes, g.periodic, g.box_size):
        if periodic and images:
            out.append(Stmt(f"const double d{a} = {a}_img - p_{a}[j];"))
        elif periodic:
            out += [Stmt(f"double d{a} = {a}_i - p_{a}[j];"),
                    Stmt(f"d{a} -= {size} * floor(d{a} / {size} + 0.5);")]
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


def _rows(loop: CandidateLoop, g: Geometry) -> list[Node]:
    """The rows of cells along x within the range, each one contiguous range of j (or
    one per image of the box it passes through, x periodic)."""
    pair = tuple(_pair_body(loop.body, g, images=True))
    if g.periodic[0]:
        inner: tuple[Node, ...] = (
            Stmt("size_t seg_begin[3], seg_end[3];"), Stmt("double seg_shift[3];"),
            Stmt("const int nseg = l2c_row_images(geometry, c, o, first[0], last[0], "
                 "seg_begin, seg_end, seg_shift);"),
            For("int s = 0", "s < nseg", "++s", (
                Stmt("const double x_img = x_i - seg_shift[s];"),
                For(f"size_t j = {_first_j('seg_begin[s]', loop.pair_once)}", "j < seg_end[s]",
                    "++j", pair))))
    else:
        inner = (Stmt("const size_t row = l2c_row_offset(geometry, c, o); "
                      "/* x open: the row is one range */"),
                 Stmt("const size_t row_begin = c->start[row + (size_t)first[0]], "
                      "row_end = c->start[row + (size_t)last[0] + 1];"),
                 For(f"size_t j = {_first_j('row_begin', loop.pair_once)}", "j < row_end", "++j", pair))
    for k in range(len(g.axes) - 1, 0, -1):
        inner = (For(f"o[{k}] = first[{k}]", f"o[{k}] <= last[{k}]", f"++o[{k}]",
                     tuple(_image(g, k)) + inner),)
    return [Stmt("o[0] = 0;"), *inner]


def _layers(loop: CandidateLoop, g: Geometry) -> list[Node]:
    """Cells visited layer by layer, a layer out of reach skipped whole."""
    d = len(g.axes)
    begin = "c->start[cell]"
    inner: tuple[Node, ...] = (
        Stmt("const size_t cell = l2c_cell_at(geometry, c, o);"),
        Stmt("const double h_cell = c->hmax[cell] > h_i ? c->hmax[cell] : h_i;"),
        Stmt(f"const double reach_cell = {g.support} * h_cell;"),
        If("d2_0 >= reach_cell * reach_cell", (CONTINUE,)),
        For(f"size_t j = {_first_j(begin, loop.pair_once)}", "j < c->start[cell + 1]", "++j",
            tuple(_pair_body(loop.body, g, images=True))))
    for k in range(d):
        outer = f"d2_{k + 1} + " if k < d - 1 else ""
        inner = (For(f"o[{k}] = first[{k}]", f"o[{k}] <= last[{k}]", f"++o[{k}]", (
            Stmt(f"const double d2_{k} = {outer}l2c_layer_distance2(geometry, c, {k}, pos_i[{k}], o[{k}]);"),
            If(f"d2_{k} >= bound2", (CONTINUE,)), *_image(g, k), *inner)),)
    return [Stmt("/* h varies strongly: visit only cells that some kernel of the pair can reach.\n"
                 " * The distance to a cell is a sum over axes, so each layer's share is added\n"
                 " * once, and a layer already out of reach is skipped whole. */"),
            Stmt("const double bound2 = reach_i * reach_i;"), *inner]


def _cells(loop: CandidateLoop, g: Geometry) -> list[Node]:
    d = len(g.axes)
    out: list[Node] = [Stmt("const l2c_cells *c = &ctx->cells;"),
                       Stmt(f"const l2c_geometry *geometry = &{g.name}_geometry;")]
    layered = "cell_layers" in loop.sources
    if layered:
        out += [Stmt(f"const double pos_i[{d}] = {{ {', '.join(a + '_i' for a in g.axes)} }};"),
                Stmt("const double reach_i = l2c_reach_at(geometry, c, i);")]
    out += [Stmt(f"long first[{d}], last[{d}], o[{d}];"),
            Stmt(f"l2c_cell_range(geometry, c, i, {loop.radius}, first, last);")]
    if layered:
        return out + [If(f"c->hmax && reach_i > 2.0 * {g.support} * h_i", tuple(_layers(loop, g)),
                         tuple(_rows(loop, g)))]
    return out + _rows(loop, g)


def candidate_loop(loop: CandidateLoop, g: Geometry) -> list[Node]:
    """The C of a candidate loop, in the scope of particle i's loop body."""
    if loop.sources == ("all_pairs",):
        return [For("size_t j = 0", "j < p->n", "++j", tuple(_pair_body(loop.body, g, images=False)))]
    cells = tuple(_cells(loop, g))
    if "host_lists" not in loop.sources:
        return [Block(cells, "the cell list only: host lists need not be symmetric "
                             "(the gather variant serves them)")]
    host = For("size_t kj = ctx->nb->offsets[i]", "kj < ctx->nb->offsets[i + 1]", "++kj",
               (Stmt("const size_t j = ctx->nb->indices[kj];"),
                *_pair_body(loop.body, g, images=False)))
    return [If("ctx->nb", (host,), cells, comment="neighbour candidates given by the host")]


def fused_pass(fused: FusedPass) -> list[Node]:
    return [If(f"ctx->fuse_{fused.name}", tuple(Stmt(line) for line in fused.body),
               comment=f"{fused.name} for particle i, here: one loop less")]
