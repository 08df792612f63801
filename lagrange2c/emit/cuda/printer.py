"""The CUDA target's view of a model: the C target's loop IR, lowered for the device.

What is read from the C target is :func:`lagrange2c.emit.codegen.render_context`:
its skeleton's values and ``pass_ir``, the :class:`~lagrange2c.emit.loopir.PassFunction`
of every pass (the nodes the C target prints, with the arithmetic printed once).
Each pass not fused into the one before it becomes a kernel, one thread per
particle; :mod:`lagrange2c.emit.cuda.lower` lowers its nodes (the candidate loops
over the device cell list, the rest through the C target's lowering), and the pair
functions are the C target's, printed as device functions.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from lagrange2c.emit import codegen, cprint
from lagrange2c.emit.cuda import lower
from lagrange2c.emit.loopir import (
    CandidateLoop,
    FusedPass,
    Geometry,
    NewtonIteration,
    ParticleLoop,
    PassFunction,
    Statement,
)
from lagrange2c.errors import NotSupportedError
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


@dataclass(frozen=True)
class PassKernel:
    """One pass as a kernel: its pair functions, its comment and its body's lines
    (after the thread prologue of the template), what launching it entails."""

    name: str  # the pass's
    comment: tuple[str, ...]  # the lines of its C comment
    pair_functions: tuple[str, ...]  # their lines
    body: tuple[str, ...]  # indented one level
    iterates: bool  # it solves for h (the kernels of the largest h follow it)
    layered: bool  # its candidate loop skips cells no kernel of a pair reaches
    fused: str | None  # the pass run inside it


def pass_kernel(name: str, fn: PassFunction, g: Geometry) -> PassKernel:
    """The kernel of pass ``name`` from its function's nodes."""
    body = lower.pass_body(fn, g)  # (first: it refuses a loop it cannot lower, in one line)
    loop = fn.loop
    assert isinstance(loop, ParticleLoop)
    fused = next((node.name for node in loop.body if isinstance(node, FusedPass)), None)
    pairs: list[str] = []
    for pair in fn.pair_functions:
        pairs += ["", *cprint.pair_function(pair), ""]
    # (the C comment's first line names the pass; its second is about the C function's return)
    doc = fn.comment[0] + (f" (with {fused} run inside it)" if fused else "")
    return PassKernel(
        name,
        tuple(cprint.comment((doc,))),
        tuple(pairs),
        tuple(cprint.lines(body, 1)),
        any(isinstance(node, NewtonIteration) for node in loop.body),
        any("cell_layers" in c.sources for c in _candidate_loops(loop.body)),
        fused,
    )


def _candidate_loops(nodes: Sequence[Statement]) -> Iterator[CandidateLoop]:
    """The candidate loops of a loop body, those of its Newton iteration included."""
    for node in nodes:
        if isinstance(node, CandidateLoop):
            yield node
        elif isinstance(node, NewtonIteration):
            yield from _candidate_loops(node.body)


#: the kernels of the device cell list, in launch order
CELL_LIST = (
    Kernel("bounds_partial", "partials"),
    Kernel("grid_setup", "one"),
    Kernel("cell_clear", "cells"),
    Kernel("cell_count", "particles"),
    Kernel("scan_partial", "partials"),
    Kernel("scan_top", "one"),
    Kernel("scan_final", "partials"),
    Kernel("cell_scatter", "particles"),
    Kernel("cell_sort", "cells"),
    Kernel("reorder", "particles"),
)


def kernels(eqs: Equations, passes: list[PassKernel]) -> tuple[Kernel, ...]:
    """Every kernel of the .cu file, in the order of the file."""
    work = [Kernel(ps.name, "particles") for ps in passes]
    if eqs.adaptive:
        work += [Kernel("hmax_partial", "partials"), Kernel("hmax_top", "one"), Kernel("cell_hmax", "cells")]
    if eqs.arrays_with_role("inout"):
        work.append(Kernel("scatter_inout", "particles"))
    step = [
        Kernel("dt_partial", "partials"),
        Kernel("dt_top", "one"),
        Kernel("kick_drift", "particles"),
        Kernel("kick", "particles"),
        Kernel("clock_advance", "one"),
    ]
    return (*CELL_LIST, *work, *step)


def evaluation(eqs: Equations, passes: list[PassKernel]) -> tuple[str, ...]:
    """The kernels of one evaluation, in launch order."""
    order = [k.name for k in CELL_LIST]
    for ps in passes:
        order.append(ps.name)
        if ps.iterates:
            order += ["hmax_partial", "hmax_top", "cell_hmax"]
    if eqs.arrays_with_role("inout"):
        order.append("scatter_inout")
    return tuple(order)


def context(eqs: Equations) -> dict[str, Any]:
    """The templates' context of the CUDA target."""
    if eqs.runtime_parameters:  # (the kernels would need them as arguments)
        raise NotSupportedError(
            "the CUDA target does not take run-time parameters yet: fold them "
            "(drop [codegen] runtime_parameters)",
            key="[codegen] runtime_parameters",
        )
    if eqs.precision != "double":  # (its templates print the kernels and sums in double)
        raise NotSupportedError(
            f'the CUDA target is double only: [codegen] precision = "{eqs.precision}" is for the C target',
            key="[codegen] precision",
        )
    base = codegen.render_context(eqs)
    geometry: Geometry = base["geometry"]
    functions = {fn.name: fn for fn in base["pass_ir"]}
    # a pass fused into the one before it runs inside that one's kernel (its flag is set)
    passes = [
        pass_kernel(ps["name"], functions[f"{eqs.name}_{ps['name']}"], geometry)
        for ps in base["passes"]
        if not ps["fused_into"]
    ]
    sim = base["simulation"]
    ctx = dict(
        base,
        passes=passes,
        fields=[a.name for a in eqs.arrays if a.role != "work"],
        work_arrays=[a.name for a in eqs.arrays_with_role("work")],
        fused=[ps.fused for ps in passes if ps.fused],
        copied=[a.name for a in eqs.arrays if a.role in ("input", "inout")],
        inout=[a.name for a in eqs.arrays_with_role("inout")],
        status_bits=STATUS_BITS,
        threads_per_block=THREADS_PER_BLOCK,
        partial_width=PARTIAL_WIDTH,
        layered=any(ps.layered for ps in passes),
        walls=sim and base["walls"],
        evolved=base["evolved"] if sim else [],
    )
    ctx["kernels"] = kernels(eqs, passes)
    ctx["evaluation"] = evaluation(eqs, passes)
    return ctx
