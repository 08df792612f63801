"""What the emitted code costs: floating-point operations per interaction and lines.

Counted from the optimised expressions (after CSE), the way the C evaluates them:
each +, -, *, / is one flop; sqrt, pow and the like count as one call each (listed
separately); a kernel call adds the operations of its costliest piece.
"""

from __future__ import annotations

import sympy as sp

from lagrange2c.emit.codegen import EmittedSource
from lagrange2c.ir import symbols as S
from lagrange2c.ir.equations import Equations
from lagrange2c.ir.pairs import KernelDF, KernelDFQ
from lagrange2c.optimise.fold import fold_constants
from lagrange2c.optimise.gradient_over_r import SHAPES, shape

KERNEL_CLASSES = tuple(cls for cls, _ in SHAPES)  # f, f', f'', f'/q


def _ops(expr: sp.Expr) -> tuple[int, int]:
    """(flops, calls) of one expression, kernel calls excluded."""
    expr = fold_constants(expr)
    counts = sp.count_ops(expr, visual=True)
    flops, calls = 0, 0
    for term in sp.Add.make_args(counts):
        coeff, sym = term.as_coeff_Mul()
        name = str(sym)
        n = int(coeff)
        if name in ("ADD", "SUB", "MUL", "DIV", "NEG"):
            flops += n
        elif name == "POW":
            flops += n  # integer powers print as multiplications
        elif name in {c.__name__.upper() for c in KERNEL_CLASSES}:
            continue
        elif name not in ("0",):
            calls += n
    return flops, calls


def kernel_flops(eqs: Equations, order: int) -> int:
    """Flops of the costliest piece of shape function ``KERNEL_CLASSES[order]``; f'/q as
    f' less its factor q (the C prints both factored, f'/q without the q: counting it
    from its expanded polynomial would count more than f', the other way round)."""
    if KERNEL_CLASSES[order] is KernelDFQ:
        return kernel_flops(eqs, KERNEL_CLASSES.index(KernelDF)) - 1
    worst = 0
    for expr, _ in eqs.kernel_pieces:
        worst = max(worst, _ops(shape(KERNEL_CLASSES[order], expr))[0] + 1)  # + the range test
    return worst


def interaction_cost(eqs: Equations) -> tuple[dict[str, tuple[int, int]], tuple[int, int]]:
    """{pass name: (flops, calls)} per neighbour interaction, and their total."""
    d = eqs.dimension
    out: dict[str, tuple[int, int]] = {}
    for ps in eqs.passes:
        if not ps.neighbours:
            continue
        flops = 2 * d  # separation and r^2: d subtractions, d multiplications (+ d - 1 adds)
        flops += d - 1 + 1  # the cut-off test
        calls = 0
        used = set()
        for a in ps.pair + ps.sums + ps.maxima:
            f, c = _ops(a.expr)
            flops, calls = flops + f, calls + c
            used |= a.expr.atoms(*KERNEL_CLASSES)
        flops += len(ps.sums) + len(ps.maxima)  # the accumulations
        if d > 1 and any(s.name in ("r", "rinv") for a in ps.pair + ps.sums for s in a.expr.free_symbols):
            calls += 1  # sqrt(r2) (in 1D, r = |dx|)
        for k in used:
            flops += kernel_flops(eqs, KERNEL_CLASSES.index(type(k)))
        out[ps.name] = (flops, calls)
    total = (sum(f for f, _ in out.values()), sum(c for _, c in out.values()))
    return out, total


def c_lines(source: EmittedSource) -> int:
    """Non-blank lines of the emitted .c and .h."""
    return sum(1 for text in (source.source, source.header) for line in text.splitlines() if line.strip())


__all__ = ["interaction_cost", "c_lines", "kernel_flops", "S"]
