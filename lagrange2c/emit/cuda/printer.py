"""The CUDA target's view of a model: the C target's printed passes, relowered.

What is read from the C target is :func:`lagrange2c.emit.codegen.render_context` (its
passes' printed lines: loads, ``before``/``after``, the Newton iteration, the fused
pass, the pair function as a :class:`~lagrange2c.emit.loopir.PairFunction`, the
cutoff); the arithmetic is therefore the C target's, printed once.  What is new
here is the control flow: one thread per particle, the candidate loops over the
device cell list (:mod:`lagrange2c.emit.cuda.lower`), and the kernels around them.
"""

from __future__ import annotations

from dataclasses import dataclass

from lagrange2c.emit import codegen, cprint
from lagrange2c.emit.csafe import c_double
from lagrange2c.emit.cuda import lower
from lagrange2c.emit.loopir import CandidateLoop, Geometry, PairBody
from lagrange2c.ir import symbols as S
from lagrange2c.ir.equations import Equations

#: the threads of every block of every launch (the kernels' __launch_bounds__)
THREADS_PER_BLOCK = 128
#: doubles per thread of a chunked reduction (NAME_PARTIAL_WIDTH)
PARTIAL_WIDTH = 8

#: (bit, label, meaning) of the device status word
STATUS_BITS = (
    (1, "NONFINITE_RESULT", "a result is not finite (NaN or infinity)"),
    (2, "H_NOT_CONVERGED", "the smoothing-length iteration did not converge"),
    (4, "BOX_TOO_SMALL", "a periodic box side is shorter than twice the kernel reach"),
    (8, "TIMESTEP_COLLAPSE", "the time step collapsed below dt_min"),
    (16, "BAD_EXTENT", "the particles' extent is not finite (positions too far apart)"),
)


@dataclass(frozen=True)
class Kernel:
    """A kernel of the .cu file and its thread space: ``particles`` (one thread per
    particle), ``cells`` (per allocated cell), ``partials`` (the chunked reductions'
    threads) or ``one``."""

    name: str
    space: str


def _geometry(eqs: Equations) -> Geometry:
    d = eqs.dimension
    return Geometry(eqs.name, S.axes(d), tuple(bool(p) for p in (eqs.periodic or (False,) * d)),
                    tuple(c_double(v) for v in (eqs.box_size or (0.0,) * d)), eqs.adaptive)


def _pass(ps: dict, geometry: Geometry) -> dict:
    """One pass of the C target's context as a kernel: its candidate loop lowered for
    the device, its pair function printed as a device function."""
    out = dict(name=ps["name"], doc=ps["doc"], pointers=ps["pointers"], loads_i=ps["loads_i"],
               before=ps["before"], after=ps["after"], iterate=ps["iterate"],
               accumulators=ps["accumulators"], stores_out=ps["stores_out"],
               fused=ps["fused"]["lines"] if ps["fused"] else [],
               fused_name=ps["fused"]["name"] if ps["fused"] else None,
               loop=[], pair_function=[], layered=False)
    if ps["pair"] is not None:
        kind = ps["neighbours"]
        radius = lower.SYMMETRIC_RADIUS if kind == "symmetric" else ps["radius"]
        layered = kind == "symmetric" and geometry.adaptive  # (h varies: skip cells no kernel reaches)
        sources = (("all_pairs",) if kind == "all" else
                   ("cell_rows", "cell_layers") if layered else ("cell_rows",))
        loop = CandidateLoop(sources, kind, radius,
                             PairBody(ps["pair"], ps["skip_self"], tuple(ps["cutoff"]), ps["cutoff2"]))
        out["loop"] = cprint.lines(lower.candidate_loop(loop, geometry))
        out["layered"] = layered
        out["pair_function"] = cprint.pair_function(ps["pair"])
    return out


def kernels(eqs: Equations, passes: list[dict]) -> tuple[Kernel, ...]:
    """Every kernel of the .cu file, in the order of the file."""
    cells = [Kernel("bounds_partial", "partials"), Kernel("grid_setup", "one"),
             Kernel("cell_clear", "cells"), Kernel("cell_count", "particles"),
             Kernel("scan_partial", "partials"), Kernel("scan_top", "one"),
             Kernel("scan_final", "partials"), Kernel("cell_scatter", "particles"),
             Kernel("cell_sort", "cells"), Kernel("reorder", "particles")]
    work = [Kernel(ps["name"], "particles") for ps in passes]
    if eqs.adaptive:
        work += [Kernel("hmax_partial", "partials"), Kernel("hmax_top", "one"), Kernel("cell_hmax", "cells")]
    if eqs.arrays_with_role("inout"):
        work.append(Kernel("scatter_inout", "particles"))
    step = [Kernel("dt_partial", "partials"), Kernel("dt_top", "one"), Kernel("kick_drift", "particles"),
            Kernel("kick", "particles"), Kernel("clock_advance", "one")]
    return tuple(cells + work + step)


def evaluation(eqs: Equations, passes: list[dict]) -> tuple[str, ...]:
    """The kernels of one evaluation, in launch order."""
    order = ["bounds_partial", "grid_setup", "cell_clear", "cell_count", "scan_partial", "scan_top",
             "scan_final", "cell_scatter", "cell_sort", "reorder"]
    for ps in passes:
        order.append(ps["name"])
        if ps["iterate"]:
            order += ["hmax_partial", "hmax_top", "cell_hmax"]
    if eqs.arrays_with_role("inout"):
        order.append("scatter_inout")
    return tuple(order)


def context(eqs: Equations) -> dict:
    """The templates' context of the CUDA target."""
    base = codegen.render_context(eqs)
    geometry = _geometry(eqs)
    # a pass fused into the one before it runs inside that one's kernel (its flag is set)
    passes = [_pass(ps, geometry) for ps in base["passes"] if not ps["fused_into"]]
    fields = [a.name for a in eqs.arrays if a.role != "work"]
    sim = base["simulation"]
    ctx = dict(base, passes=passes, fields=fields,
               work_arrays=[a.name for a in eqs.arrays_with_role("work")],
               fused=[ps["fused_name"] for ps in passes if ps["fused_name"]],
               copied=[a.name for a in eqs.arrays if a.role in ("input", "inout")],
               inout=[a.name for a in eqs.arrays_with_role("inout")],
               status_bits=STATUS_BITS, threads_per_block=THREADS_PER_BLOCK, partial_width=PARTIAL_WIDTH,
               layered=any(ps["layered"] for ps in passes),
               walls=sim and base["walls"], evolved=base["evolved"] if sim else [])
    ctx["kernels"] = kernels(eqs, passes)
    ctx["evaluation"] = evaluation(eqs, passes)
    return ctx
