"""The driver of an evaluation, ``NAME_evaluate_with``, as loop IR printed by cprint.

What it does is the same for every model and lives in the runtime (l2c_runtime.h:
the cell list, the subset's trip space, the h bounds, the list checks); what depends
on the model is built here: which arrays are checked, copied into cell order and
back, and which passes run in which stage, with what fused.  The template only
places the printed function (templates/model.c.j2).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from lagrange2c.emit import cprint, precision
from lagrange2c.emit.loopir import (
    Check,
    Geometry,
    If,
    Node,
    Particles,
    Stmt,
    Store,
    Sweep,
    Validate,
)
from lagrange2c.ir.equations import Array


@dataclass(frozen=True)
class PassCall:
    """How the driver runs one pass: its stage, its fusion and its variants."""

    name: str
    density: bool  # the first pass: the density stage; every later one: the force stage
    fused: str | None  # the per-particle pass that may run inside its loop
    fused_into: str | None  # the pass whose loop it may run inside
    once: bool  # it has a pair-once variant (the cell list, every particle active)
    iterate: bool  # it solves for h


@dataclass(frozen=True)
class Driver:
    """What the driver of one model needs to know of it."""

    name: str
    geometry: Geometry
    arrays: tuple[Array, ...]
    sorted_arrays: tuple[str, ...]  # the cell-ordered copies the passes read
    density_outputs: tuple[str, ...]  # what the density stage writes
    passes: tuple[PassCall, ...]
    once_sums: int  # sums a particle of the widest pair-once pass (0: none)
    h_tolerance: str
    parameters: bool = False  # it has run-time parameters (NAME_parameters)
    relative: bool = False  # the scan reads float32 copies (emit/precision.py, RELATIVE)
    staged_outputs: tuple[str, ...] = ()  # the outputs the passes store (staged in cell order)
    window: bool = False  # a subset's force-stage per-particle passes: its windows (subset_window)
    kept: bool = False  # the density pass keeps the force stage's candidates (emit/kept.py)
    #: the lists for a subset too (the float32 tiles': both pair passes visit the same
    #: active particles, so that a subset's results are the full evaluation's bit for bit)
    kept_active: bool = False

    @property
    def NAME(self) -> str:
        return self.name.upper()

    def with_role(self, *roles: str) -> list[str]:
        return [a.name for a in self.arrays if a.role in roles]


def _finite(names: Sequence[str], holder: str = "p->") -> str:
    return " && ".join(f"isfinite({holder}{a}[i])" for a in names)


def _input_checks(d: Driver) -> Validate:
    """The inputs, in one vectorised pass: 0 * (the inputs) is 0 only if all are
    finite; only if a particle fails (or a sum overflows, which only costs that look)
    is the culprit looked for, in order.  The flags are ints: a reduction of doubles
    (a sum, a max) is not vectorised by clang without -ffast-math, and its ``omp
    simd`` would then fail (-Wpass-failed)."""
    inputs = d.with_role("input", "inout")
    total = " + ".join(f"p->{a}[i]" for a in inputs)
    return Validate(
        Particles(),
        (
            Check(f"!({_finite(inputs)})", f"{d.NAME}_ERR_NONFINITE_INPUT"),
            Check("!(p->m[i] > 0.0)", f"{d.NAME}_ERR_BAD_MASS"),
            Check("!(p->h[i] > 0.0)", f"{d.NAME}_ERR_BAD_SMOOTHING_LENGTH"),
        ),
        screen=f"(({total}) * 0.0 == 0.0) & (p->h[i] > 0.0) & (p->m[i] > 0.0)",
    )


def _copies_in(d: Driver) -> list[Node]:
    """The arrays the passes read, copied into cell order (the neighbours of a row of
    cells are then contiguous in memory); the density stage's results from the host
    where that stage does not run or runs for a subset alone."""
    g, N = d.geometry, d.NAME
    order = Particles("p->n", "order")
    out: list[Node] = [Stmt("const size_t *order = nb ? NULL : ctx.cells.index;")]
    # One array a loop (l2c_gather): at N = 1e6 one loop gathering every array (8 of
    # 8 MB read at random) took 2.5x as long, each load a TLB and cache miss; one
    # array's pages at a time mostly hit (docs/vectorisation.md, "Session 14").
    for a in d.with_role("input", "inout"):
        if a in g.axes and g.periodic[g.axes.index(a)]:
            # (host lists: as given, their pairs take the minimum image; not where the
            # host opened the axis: given unwrapped)
            k = g.axes.index(a)
            value = f"order && geometry.periodic[{k}] ? l2c_wrap(&geometry, p->{a}[i], {k}) : p->{a}[i]"
            wrap = (Store(f"sorted_{a}", "k", value),)
            out += cprint.sweep(Sweep(order, wrap, "ctx.num_threads", "periodic axis: into the box"), g)
        else:
            out.append(Stmt(f"l2c_gather(sorted_{a}, p->{a}, order, p->n, ctx.num_threads);"))
    host = [Store(f"sorted_{a}", "k", f"p->{a}[i]") for a in d.with_role("output") if a in d.density_outputs]
    if host:
        out.append(
            If(
                f"!(stages & {N}_STAGE_DENSITY) || active",
                tuple(cprint.sweep(Sweep(order, tuple(host)), g)),
                comment="the density stage's results, from the host",
            )
        )
    return [If(f"status == {N}_OK && copies", tuple(out))]


def _relative_copies(d: Driver) -> list[Node]:
    """The float32 copies a float build's scan reads (emit/precision.py, RELATIVE), in
    cell order, from the double ones: x as k g + the rest, g a power of two of about the
    cell's width (k g is exact in float32: k < 2^24, refused otherwise by the Python
    runtime, run/precision.py), y and z less their cell's lower edge (the scan takes
    the same edge from particle i's y once per row), so that each is at most a cell
    wide and float32 holds it to 2^-24 of that."""
    N = d.NAME
    n, pad = len(precision.RELATIVE), precision.RELATIVE_PAD
    body: list[Node] = [
        Stmt(f"const size_t rel_n = p->n + {pad}; /* (padded: the scan reads whole blocks) */"),
        Stmt(f"float *const rel = (float *)l2c_scratch(&pool, {n} * rel_n * sizeof(float));"),
        Stmt(f"if (!rel) status = {N}_ERR_NOMEM;"),
    ]
    fill = [
        Stmt("const l2c_cells *c = &ctx.cells;"),
        Stmt("int grid_exp = 0;"),
        Stmt("(void)frexp(c->width[0], &grid_exp);"),
        Stmt("const double grid = ldexp(1.0, grid_exp - 1); /* a power of two, in (width / 2, width] */"),
        *(Stmt(f"float *const {r} = rel + {k} * rel_n;") for k, r in enumerate(precision.RELATIVE)),
        Stmt(
            "\n".join(
                [
                    "for (size_t k = 0; k < p->n; ++k) {",
                    "    const size_t row = c->cell[k] / (size_t)c->n[0];",
                    "    const double cy = (double)(row % (size_t)c->n[1]);",
                    "    const double cz = (double)(row / (size_t)c->n[1]);",
                    "    const double tx = sorted_x[k] - c->lo[0];",
                    "    const double kx = floor(tx / grid);",
                    "    rel_x_hi[k] = (float)(kx * grid);",
                    "    rel_x_lo[k] = (float)(tx - kx * grid);",
                    "    rel_y[k] = (float)(sorted_y[k] - (c->lo[1] + cy * c->width[1]));",
                    "    rel_z[k] = (float)(sorted_z[k] - (c->lo[2] + cz * c->width[2]));",
                    "    rel_h[k] = (float)sorted_h[k];",
                    "}",
                ]
            )
        ),
        Stmt(
            "for (size_t k = p->n; k < rel_n; ++k)\n    "
            + " = ".join(f"{r}[k]" for r in precision.RELATIVE)
            + " = 0.0F;"
        ),
        *(Stmt(f"ctx.{r} = {r};") for r in precision.RELATIVE),
    ]
    body.append(If("rel", tuple(fill)))
    body += _tiles(d)
    return [
        If(
            f"status == {N}_OK && !nb",
            tuple(body),
            comment="float32 copies for the scan of the cells (docs/precision.md)",
        )
    ]


def _tiles(d: Driver) -> list[Node]:
    """One tile a thread (emit/vector_tiles.py): its header, then its float arrays at a
    64-byte offset.  A subset's particles use them too (in cell order, those of a group
    share its tile): its results are then the full evaluation's bit for bit."""
    N, name = d.NAME, d.name
    size = f"(size_t){N}_TILE_FIELDS * {N}_TILE_STRIDE * sizeof(float)"
    head = f"((size_t)num_threads * sizeof({name}_cell_tile) + 63) / 64 * 64"
    fill = [
        Stmt(f"float *const tile_f = (float *)(void *)((char *)ctx.tiles + {head});"),
        Stmt(
            "for (int t = 0; t < num_threads; ++t)\n"
            f"    ctx.tiles[t].f = tile_f + (size_t)t * {N}_TILE_FIELDS * {N}_TILE_STRIDE;"
        ),
    ]
    return [
        If(
            f"status == {N}_OK",
            (
                Stmt(
                    f"ctx.tiles = ({name}_cell_tile *)l2c_scratch(&pool,\n"
                    f"    {head} + (size_t)num_threads * {size});"
                ),
                Stmt(f"if (!ctx.tiles) status = {N}_ERR_NOMEM;"),
                If("ctx.tiles", tuple(fill)),
            ),
        )
    ]


def _scratch(d: Driver) -> list[Node]:
    """The copies in cell order and the work arrays, from the workspace's slots."""
    N = d.NAME
    out: list[Node] = [
        Stmt(
            "/* Work on copies in cell order: the neighbours of a row of cells are then\n"
            " * contiguous in memory.  Outputs are stored in cell order and copied back (the\n"
            " * cell list, every particle active), else straight into p (at each particle's\n"
            " * input index); a copy in cell order is kept only of those a later pass reads.\n"
            " * A subset evaluation with host lists works on copies too (in p's order), so that\n"
            " * what it computes for every particle is stored in them, not in p. */"
        ),
        Stmt("const int copies = !nb || active;"),
        Stmt(f"{d.name}_particles sorted;"),
        Stmt("memset(&sorted, 0, sizeof sorted);"),
        Stmt("sorted.n = p->n;"),
        *(Stmt(f"double *sorted_{a} = NULL;") for a in d.sorted_arrays),
    ]
    grab = [
        Stmt(f"sorted.{a} = sorted_{a} = (double *)l2c_scratch(&pool, p->n * sizeof(double));")
        for a in d.sorted_arrays
    ]
    missing = " || ".join(f"!sorted_{a}" for a in d.sorted_arrays)
    out.append(If(f"status == {N}_OK && copies", (*grab, Stmt(f"if ({missing}) status = {N}_ERR_NOMEM;"))))
    return out


def _work_arrays(d: Driver, names: Sequence[str]) -> list[Node]:
    """The context's work arrays ``names``, from the pool (NOMEM where one is missing)."""
    out: list[Node] = []
    for a in names:
        out += [
            Stmt(f"ctx.{a} = (double *)l2c_scratch(&pool, p->n * sizeof(double));"),
            Stmt(f"if (status == {d.NAME}_OK && !ctx.{a}) status = {d.NAME}_ERR_NOMEM;"),
        ]
    return out


def _staged_outputs(d: Driver) -> list[Node]:
    """With the cell list and every particle active, the passes store their outputs in
    cell order (into the cell-ordered copy where one is kept, else into a buffer of the
    workspace), and after the passes they are copied to the input indices, one array at
    a time (l2c_scatter).  A store at each particle's input index inside a pass was a
    random store per output and particle among the pair loops: 10-15 % of a shuffled
    evaluation at N = 1e6 (docs/vectorisation.md, "Session 13")."""
    N = d.NAME
    grab = [
        Stmt(
            f"staged_out.{a} = "
            + (
                f"sorted_{a};"
                if a in d.sorted_arrays
                else "(double *)l2c_scratch(&pool, p->n * sizeof(double));"
            )
        )
        for a in d.staged_outputs
    ]
    missing = " || ".join(f"!staged_out.{a}" for a in d.staged_outputs if a not in d.sorted_arrays)
    if missing:
        grab.append(Stmt(f"if ({missing}) status = {N}_ERR_NOMEM;"))
    return [
        Stmt(cprint.comment_block(_staged_outputs.__doc__)),
        Stmt("const int staged = !nb && !active;"),
        Stmt(f"{d.name}_particles staged_out = *p;"),
        If(f"status == {N}_OK && staged", (*grab, Stmt("ctx.out = &staged_out;"))),
    ]


def _copies_back(d: Driver) -> list[Node]:
    """The staged outputs of the stages that ran, stored at the input indices."""
    N = d.NAME
    out: list[Node] = []
    for stage, names in (
        ("DENSITY", [a for a in d.staged_outputs if a in d.density_outputs]),
        ("FORCES", [a for a in d.staged_outputs if a not in d.density_outputs]),
    ):
        if names:
            calls = [
                Stmt(f"l2c_scatter(p->{a}, staged_out.{a}, ctx.order, p->n, num_threads);") for a in names
            ]
            out.append(If(f"status == {N}_OK && staged && (stages & {N}_STAGE_{stage})", tuple(calls)))
    return out


def _geometry(d: Driver) -> str:
    """The cells' geometry in NAME_evaluate_with: the model's, less the host's open axes."""
    return "&geometry" if any(d.geometry.periodic) else f"&{d.name}_geometry"


def subset_window(passes: Sequence[tuple[str | None, bool]], relative: bool) -> bool:
    """Whether a subset evaluation runs the force stage's per-particle passes over the
    particles of the active ones' windows (l2c_subset_window: every candidate of their
    cell walks) instead of every particle: where each pass after the first that has a
    pair loop walks the cells within l2c_reach_at (a symmetric or gather pass) for the
    active particles alone (no force-stage pair pass runs for every particle, whose
    pairs would read the per-particle results beyond those windows), and the scan is
    not the float32 tiles' (they span the largest reach).  ``passes``: (neighbours,
    runs for every particle of a subset) of each pass, in order.  Why: that pass over
    every particle was most of a small subset's fixed cost (docs/block_steps.md)."""
    force = passes[1:]
    return (
        not relative
        and any(not nb for nb, _ in force)
        and all(nb in ("gather", "symmetric") and not every for nb, every in force if nb)
    )


def _window(d: Driver) -> list[Node]:
    """The subset's window (l2c_subset_window), before the force stage's first
    per-particle pass: after the h solve and the search blocks, whose reaches it reads."""
    N = d.NAME
    return [
        Stmt("/* a subset: the per-particle passes run for the active particles' windows alone */"),
        Stmt(
            f"if (status == {N}_OK && active && !nb && (stages & {N}_STAGE_FORCES))\n"
            f"    l2c_subset_window({_geometry(d)}, &ctx.cells, ctx.active, ctx.nactive, p->n, &pool, "
            "&needed, &ctx.nneeded);"
        ),
        Stmt("ctx.needed = needed;"),
    ]


def _kept_lists(d: Driver) -> list[Node]:
    """The kept lists' buffers (emit/kept.py), where the density pass can keep them: the
    cell list, every particle (or a subset, ``kept_active``), both stages in this call,
    j in a uint32."""
    N = d.NAME
    both = f"(stages & {N}_STAGE_DENSITY) && (stages & {N}_STAGE_FORCES)"
    alloc = f"status = l2c_kept_alloc(&ctx.kept, p->n, {N}_KEPT_PER, ctx.num_threads, &pool);"
    every = "" if d.kept_active else "!active && "
    return [
        Stmt("/* the force stage's candidates, kept by the density pass (else the force pass scans) */"),
        If(
            f"status == {N}_OK && !nb && {every}{both} && p->n < L2C_KEPT_NONE",
            (Stmt(alloc), Stmt(f"ctx.kept.on = status == {N}_OK;")),
        ),
    ]


def _run_passes(d: Driver) -> list[Node]:
    N, g = d.NAME, d.geometry
    out: list[Node] = []
    if d.window:
        out.append(Stmt("size_t *needed = NULL;"))
    windowed = not d.window
    for ps in d.passes:
        if not windowed and not ps.density:  # (the force stage's first pass)
            out += _window(d)
            windowed = True
        stage = f"(stages & {N}_STAGE_{'DENSITY' if ps.density else 'FORCES'})"
        if ps.fused:
            out += [
                Stmt(
                    "/* (a subset: the per-particle pass runs for "
                    + ("the active particles' windows" if d.window else "every particle")
                    + ", the loop it would join only for the active) */"
                ),
                Stmt(f"ctx.fuse_{ps.fused} = {stage} && (stages & {N}_STAGE_FORCES) && !active;"),
            ]
        if d.relative:
            out.append(
                Stmt(
                    "if (ctx.tiles) /* (each pass fills its own tiles) */\n"
                    "    for (int t = 0; t < num_threads; ++t) ctx.tiles[t].group = (size_t)-1;"
                )
            )
        call = f"{d.name}_{ps.name}(&ctx)"
        if ps.once:
            call = f"nb || active ? {call} : {d.name}_{ps.name}_once(&ctx)"
        skip = f" && !ctx.fuse_{ps.name}" if ps.fused_into else ""
        out.append(Stmt(f"if (status == {N}_OK && {stage}{skip})\n    finite_check += {call};"))
        if ps.iterate:
            out += [
                Stmt(
                    f"if (status == {N}_OK && (stages & {N}_STAGE_DENSITY)\n"
                    f"    && l2c_first_flagged(ctx.unconverged, p->n, ctx.order, &bad))\n"
                    f"    status = {N}_ERR_H_NOT_CONVERGED;"
                ),
                Stmt(
                    f"if (status == {N}_OK) /* h has changed: the reach grows */\n"
                    f"    status = l2c_grow_reach({_geometry(d)}, &ctx.cells, ctx.p->h, p->n, "
                    "ctx.num_threads);"
                ),
                Stmt("/* each cell's largest h lets the symmetric passes skip cells no kernel reaches */"),
                Stmt(
                    f"if (status == {N}_OK && !nb && (stages & {N}_STAGE_FORCES))\n"
                    f"    l2c_search_blocks({_geometry(d)}, &ctx.cells, ctx.p->h, ctx.active, ctx.nactive, "
                    "&pool, ctx.num_threads);"
                ),
            ]
    for a in d.with_role("inout"):  # (on failure the caller's h is left as it was)
        back = Sweep(
            Particles("p->n", "ctx.order"), (Store(f"p->{a}", "i", f"sorted.{a}[k]"),), "num_threads"
        )
        out.append(
            If(f"status == {N}_OK && copies && (stages & {N}_STAGE_DENSITY)", tuple(cprint.sweep(back, g)))
        )
    return out


def _result_checks(d: Driver) -> list[Node]:
    """The passes summed 0 * (each result): the culprit is looked for only if that
    is NaN, or if one stage ran alone (the other stage's arrays came from the host)."""
    N = d.NAME
    density = [
        a.name for a in d.arrays if a.role == "inout" or (a.role == "output" and a.name in d.density_outputs)
    ]
    forces = [a.name for a in d.arrays if a.role == "output" and a.name not in d.density_outputs]
    checks = [Check(f"!({_finite(density)})", f"{N}_ERR_NONFINITE_RESULT")] if density else []
    checks += (
        [
            Check(
                f"(stages & {N}_STAGE_FORCES)\n{cprint.INDENT}&& !({_finite(forces)})",
                f"{N}_ERR_NONFINITE_RESULT",
            )
        ]
        if forces
        else []
    )
    return [
        Stmt(cprint.comment_block(_result_checks.__doc__)),
        Stmt(f"const int both = (stages & {N}_STAGE_DENSITY) && (stages & {N}_STAGE_FORCES);"),
        Stmt(f"if (both && finite_check == 0.0) return {N}_OK;"),
        *cprint.validate(Validate(Particles("(active ? nactive : p->n)", "active"), tuple(checks))),
        Stmt(f"return {N}_OK;"),
    ]


def evaluate_with(d: Driver) -> str:
    """``NAME_evaluate_with``: the stages (density: the first pass; forces: every
    later one, reading the density stage's results from p) for every particle or the
    active ones (the density stage's results of the others read from p)."""
    N, name, g = d.NAME, d.name, d.geometry
    adaptive = g.adaptive
    required = " || ".join(f"!p->{a.name}" for a in d.arrays if a.role != "work")
    positions = ", ".join(f"p->{a}" for a in g.axes)
    body: list[Node] = [
        Stmt(f"if (!p) return {N}_ERR_NULL;"),
        Stmt(f"if (p->n == 0) return {N}_OK;"),
        Stmt(f"if ({required})\n    return {N}_ERR_NULL;"),
        Stmt("const int num_threads = l2c_threads(opt ? opt->num_threads : 0);"),
        Stmt(cprint.comment_block(_input_checks.__doc__)),
        *cprint.validate(_input_checks(d)),
        Stmt("const double h_max = l2c_h_max(p->h, p->n, num_threads);"),
    ]
    if adaptive:
        body.append(
            Stmt(
                "const double h_sum = l2c_h_sum(p->h, p->n); /* in order: the cells do not "
                "depend on the threads */"
            )
        )
    body += [
        Stmt(f"{name}_context ctx;"),
        Stmt("memset(&ctx, 0, sizeof ctx);"),
        Stmt("ctx.nb = nb;"),
        Stmt("ctx.out = p;"),
        Stmt("ctx.num_threads = num_threads;"),
    ]
    if any(g.periodic):  # (the host's open axes: its particles unwrapped there, cells over their extent)
        body += [
            Stmt("ctx.open_axes = opt ? opt->open_axes : 0;"),
            Stmt(f"const l2c_geometry geometry = l2c_opened(&{name}_geometry, ctx.open_axes);"),
        ]
    if adaptive:
        body.append(
            Stmt(f"ctx.h_tolerance = opt && opt->h_tolerance > 0.0 ? opt->h_tolerance : {d.h_tolerance};")
        )
    if d.parameters:
        body.append(
            Stmt(f"ctx.parameters = opt && opt->parameters ? *opt->parameters : {name}_parameters_default();")
        )
    body += [
        Stmt("/* the host's workspace, or one for this call alone */"),
        Stmt(f"{name}_workspace local;"),
        Stmt("memset(&local, 0, sizeof local);"),
        Stmt(f"{name}_workspace *ws = opt && opt->workspace ? opt->workspace : &local;"),
        Stmt(f"l2c_pool pool = {{ ws->slot, {N}_SCRATCH_SLOTS, 0 }};"),
    ]
    if adaptive:
        body.append(Stmt("ctx.unconverged = (unsigned char *)l2c_scratch(&pool, p->n);"))
    body += [
        Stmt(f"const double *const pos[{len(g.axes)}] = {{ {positions} }};"),
        Stmt(
            f"int status = nb ? {N}_OK : l2c_cells_for({_geometry(d)}, &ctx.cells, pos, p->n, h_max, "
            f"{'h_sum' if adaptive else '0.0'}, &pool);"
        ),
        Stmt("size_t bad = 0;"),
        Stmt("double finite_check = 0.0; /* NaN if some result is not */"),
        *_scratch(d),
        *(_staged_outputs(d) if d.staged_outputs else []),
        *_copies_in(d),
        *(_relative_copies(d) if d.relative else []),
        Stmt("ctx.p = copies ? &sorted : p;"),
        Stmt("ctx.order = nb ? NULL : ctx.cells.index;"),
        Stmt("ctx.out_order = " + ("staged ? NULL : ctx.order;" if d.staged_outputs else "ctx.order;")),
        Stmt("ctx.nactive = active ? nactive : p->n;"),
        Stmt("size_t *trip = NULL;"),
        Stmt("unsigned char *passive = NULL;"),
        Stmt(
            f"if (status == {N}_OK && active)\n"
            f"    status = l2c_subset(p->n, ctx.order, active, nactive, &trip, &passive, &pool);"
        ),
        Stmt("ctx.active = trip;"),
        Stmt("ctx.passive = passive;"),
    ]
    body += _work_arrays(d, d.with_role("work"))
    if adaptive:
        body += [
            Stmt(f"if (status == {N}_OK && !ctx.unconverged) status = {N}_ERR_NOMEM;"),
            Stmt(
                f"if (status == {N}_OK && active) memset(ctx.unconverged, 0, p->n); "
                "/* (the passive are not solved) */"
            ),
        ]
    if d.once_sums:
        body += [
            Stmt(
                "ctx.once_sums = nb ? NULL : (double *)l2c_scratch(&pool, (size_t)ctx.num_threads * "
                f"{d.once_sums} "
                "* p->n * sizeof(double));"
            ),
            Stmt(f"if (status == {N}_OK && !nb && !ctx.once_sums) status = {N}_ERR_NOMEM;"),
        ]
    body += _kept_lists(d) if d.kept else []
    body += _run_passes(d)
    body += _copies_back(d)
    body += [
        Stmt(f"if (ws == &local) l2c_release(local.slot, {N}_SCRATCH_SLOTS);"),
        Stmt(f"if (status == {N}_ERR_H_NOT_CONVERGED) return l2c_fail(error_index, bad, status);"),
        Stmt(
            "/* lists complete only to nb->reach: every kernel"
            + (" (with the converged h)" if adaptive else "")
            + " must end within it */"
        ),
        Stmt(
            f"if (status == {N}_OK && nb)\n"
            f"    status = l2c_check_list_reach(p->h, p->n, {g.support}, nb->reach, error_index);"
        ),
        Stmt("if (status != " + f"{N}_OK) return status;"),
        *_result_checks(d),
    ]
    params = [
        f"const {name}_particles *p",
        f"const {name}_neighbours *nb",
        f"const {name}_options *opt",
        "int stages",
        "const size_t *active",
        "size_t nactive",
        "size_t *error_index",
    ]
    doc = [
        f"stages: the density stage (first pass: rho, drho_dt{', h, omega' if adaptive else ''}), the force",
        "stage (every later pass; it reads the density stage's results from p).  active: NULL,",
        "or the nactive particles whose results are computed (the density stage's results",
        "of the others are read from p, as the force stage alone reads them).",
    ]
    head = cprint.wrapped(f"static int {name}_evaluate_with(", params, ")")
    return "\n".join(cprint.comment(doc) + head + ["{"] + cprint.lines(body, 1) + ["}"])


@dataclass(frozen=True)
class Outputs:
    """The per-particle pass ``NAME_evaluate_outputs`` runs alone, and what it writes."""

    pass_name: str
    exact: tuple[str, ...]  # outputs of the arrays it is given: a full evaluation's there
    from_rates: tuple[str, ...]  # outputs that read a density-stage rate (drho_dt) as p has it
    work: tuple[str, ...]  # work arrays it stores (for the pair passes; allocated, not read)


def outputs_pass(passes: Sequence, arrays: Sequence[Array], density_outputs: Sequence[str]) -> Outputs | None:
    """The per-particle pass that ``NAME_evaluate_outputs`` runs alone, or None where it
    would not give the energies of a full evaluation (then the function is not emitted).

    It is the first pass of the force stage, without a pair loop, when it reads only the
    inputs and the density stage's results (no work array another pass fills, no force
    stage output) and writes every energy output (``energy`` and each ``*_energy``, what
    the total energy sums), none of them from a density-stage rate: drho_dt is a pair
    sum of the velocities, so an output that reads it (a polytrope's du_dt) is the rate
    of the velocities p's drho_dt was summed at, not those given now (``from_rates``).
    The others (``exact``), at the positions and h of the last full evaluation and from
    the arrays as they are (another v, another heat field), are a full evaluation's there
    bit for bit.  A model whose energy needs a pair sum (a gravity pass's
    ``gravity_energy``) has none."""
    if len(passes) < 2 or passes[1].neighbours is not None:
        return None
    ps = passes[1]
    role = {a.name: a.role for a in arrays}
    readable = {a for a, r in role.items() if r in ("input", "inout")} | set(density_outputs)
    rates = {a for a in density_outputs if a.endswith("_dt")}
    reads: dict[str, set[str]] = {}  # each target's array loads, through the pass's temporaries
    for a in ps.before + ps.after:
        deps: set[str] = set()
        for sym in a.expr.free_symbols:
            if sym.name in reads:
                deps |= reads[sym.name]
            elif sym.name.endswith("_i") and sym.name[:-2] in role:
                deps.add(sym.name[:-2])
        reads[a.target.name] = deps
    loads = set().union(*reads.values()) if reads else set()
    written = {t[:-2]: deps for t, deps in reads.items() if t.endswith("_i") and t[:-2] in role}
    energies = [a for a, r in role.items() if r == "output" and (a == "energy" or a.endswith("_energy"))]
    if not loads <= readable or any(e not in written or written[e] & rates for e in energies):
        return None
    outs = [a.name for a in arrays if a.role == "output" and a.name in written]
    return Outputs(
        str(ps.name),
        tuple(a for a in outs if not written[a] & rates),
        tuple(a for a in outs if written[a] & rates),
        tuple(a.name for a in arrays if a.role == "work" and a.name in written),
    )


def evaluate_outputs(d: Driver, outputs: Outputs | None) -> str:
    """``NAME_evaluate_outputs``: the per-particle pass of ``outputs`` (``outputs_pass``)
    alone over p as it is, in its order (no cell list, no neighbour search), its work
    arrays its own; "" where the model has no such pass."""
    if outputs is None:
        return ""
    pass_name, written, work = outputs.pass_name, outputs.exact + outputs.from_rates, outputs.work
    N, name = d.NAME, d.name
    required = " || ".join(f"!p->{a.name}" for a in d.arrays if a.role != "work")
    body: list[Node] = [
        Stmt(f"if (!p) return {N}_ERR_NULL;"),
        Stmt(f"if (p->n == 0) return {N}_OK;"),
        Stmt(f"if ({required})\n    return {N}_ERR_NULL;"),
        Stmt("const int num_threads = l2c_threads(opt ? opt->num_threads : 0);"),
        *cprint.validate(_input_checks(d)),
        Stmt(f"{name}_context ctx;"),
        Stmt("memset(&ctx, 0, sizeof ctx); /* (order, active, passive NULL: all, in p's order) */"),
        Stmt("ctx.p = p;"),
        Stmt("ctx.out = p;"),
        Stmt("ctx.nactive = p->n;"),
        Stmt("ctx.num_threads = num_threads;"),
    ]
    if d.parameters:
        body.append(
            Stmt(f"ctx.parameters = opt && opt->parameters ? *opt->parameters : {name}_parameters_default();")
        )
    body += [
        Stmt(
            "/* its own scratch memory, not the host's workspace: what an evaluation keeps\n"
            " * there between calls stays as it is */"
        ),
        Stmt(f"{name}_workspace local;"),
        Stmt("memset(&local, 0, sizeof local);"),
        Stmt(f"l2c_pool pool = {{ local.slot, {N}_SCRATCH_SLOTS, 0 }};"),
        Stmt(f"int status = {N}_OK;"),
    ]
    body += _work_arrays(d, work)  # (the pass stores its factors for the pair passes: written, not read)
    body += [
        Stmt("double finite_check = 0.0; /* NaN if some result is not */"),
        Stmt(f"if (status == {N}_OK) finite_check = {name}_{pass_name}(&ctx);"),
        Stmt(f"l2c_release(local.slot, {N}_SCRATCH_SLOTS);"),
        Stmt(f"if (status != {N}_OK || finite_check == 0.0) return status;"),
    ]
    check = Check(f"!({_finite(written)})", f"{N}_ERR_NONFINITE_RESULT")
    body += [*cprint.validate(Validate(Particles(), (check,))), Stmt(f"return {N}_OK;")]
    params = [f"const {name}_particles *p", f"const {name}_options *opt", "size_t *error_index"]
    head = cprint.wrapped(f"int {name}_evaluate_outputs(", params, ")")
    doc = [
        f"The outputs of {pass_name} alone (see {name}.h), from p's arrays as they are.",
    ]
    return "\n".join(cprint.comment(doc) + head + ["{"] + cprint.lines(body, 1) + ["}"])
