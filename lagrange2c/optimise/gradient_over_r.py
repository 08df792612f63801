"""The kernel gradient's 1/r without a division, in vector builds.

Every SPH gradient term carries (1/r) f'(r/h) times a separation: the unit vector
dx/r and the kernel's slope.  For a kernel whose f'(q) is q times a polynomial on
every piece (the Wendland kernels; not the cubic spline, whose outer piece is not),
(1/r) f'(r/h) = (1/h) g(r/h) with g(q) = f'(q)/q a polynomial (``KernelDFQ``): the
pair loop then needs no ``1/r`` (a vector division, ~a tenth of the 3D fixed-h
evaluation's samples in the profile of docs/vectorisation.md, "Session 17"), and
1/h is a per-particle factor, hoisted out of the pair sums with the others.

At r = 0 the C's rinv is 0, so the old term was 0; the new one is (1/h) g(0) times
the rest, so a product is rewritten only where the rest vanishes with the
separation (it has a factor dx, or dx.v: every gradient does), and g(0) is finite.
Only the rounding changes (one division and multiplication fewer, one
multiplication by 1/h more): the scalar build (``vector = false``) keeps the
original form and is the vector build's oracle (tests/test_vectorise_equivalence.py:
1e-13; measured ~4e-16 relative on polytrope_3d).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import replace

import sympy as sp

from lagrange2c.ir.equations import Assignment, Equations, Pass
from lagrange2c.ir.pairs import RINV, KernelD2F, KernelDF, KernelDFQ, KernelF, R, separation
from lagrange2c.ir.symbols import Q


def over_q(piece: sp.Expr) -> sp.Expr | None:
    """f'(q)/q of one polynomial piece f, or None where it is not a polynomial."""
    g = sp.cancel(sp.diff(piece, Q) / Q)
    return g if g.is_polynomial(Q) else None


#: the kernel's shape functions the passes call, with the suffix of their C names
SHAPES: tuple[tuple[type[sp.Function], str], ...] = (
    (KernelF, "f"),
    (KernelDF, "dfdq"),
    (KernelD2F, "d2fdq2"),
    (KernelDFQ, "dfdq_q"),
)


def shape(cls: type[sp.Function], piece: sp.Expr) -> sp.Expr:
    """The function ``cls`` of one piece f(q) of the kernel: f, f', f'' or f'/q."""
    if cls is KernelDFQ:
        g = over_q(piece)
        assert g is not None  # (used only where applies())
        return g
    return sp.diff(piece, Q, [KernelF, KernelDF, KernelD2F].index(cls))


def applies(eqs: Equations) -> bool:
    """Whether the rewrite is made: a vector build in 2D or 3D (1D writes dx/r as the
    sign of dx, optimise.sign_of_separation), every kernel piece's f'/q a polynomial."""
    return (
        eqs.vector
        and eqs.dimension > 1
        and bool(eqs.kernel_pieces)
        and all(over_q(piece) is not None for piece, _ in eqs.kernel_pieces)
    )


def _rewrite_product(e: sp.Mul, blocked: frozenset[sp.Expr] = frozenset()) -> sp.Expr:
    """rinv * f'(c r) * rest -> c * g(c r) * rest, where rest vanishes at zero separation
    (and f'(c r) is not ``blocked``: computed for another term anyway)."""
    slopes = [a for a in e.args if isinstance(a, KernelDF)]
    if RINV not in e.args or len(slopes) != 1 or slopes[0].args[0] in blocked:
        return e
    (slope,) = slopes
    c, rest_r = slope.args[0].as_independent(R, as_Add=False)
    if rest_r != R or c.has(R, RINV):
        return e
    rest = sp.Mul(*[a for a in e.args if a is not slope and a != RINV])
    if rest.has(RINV, KernelDF) or rest.xreplace({separation(a): 0 for a in "xyz"}) != 0:
        return e
    return rest * c * KernelDFQ(slope.args[0])


def rewrite_expr(expr: sp.Expr, blocked: frozenset[sp.Expr] = frozenset()) -> sp.Expr:
    """Every product of ``expr`` that qualifies (see _rewrite_product), rewritten."""
    return expr.replace(lambda e: e.is_Mul and RINV in e.args, lambda e: _rewrite_product(e, blocked))


def rewrite_pass(p: Pass) -> Pass:
    """The pass's pair expressions rewritten, except where f'(c r) stays for another term
    (adaptive h's dh sums, r f'(r/h)): a second kernel polynomial would replace the
    division there, not remove work."""
    if p.gather_variant is not None:
        p = replace(p, gather_variant=rewrite_pass(p.gather_variant))
    groups = (p.pair, p.sums, p.sums_j, p.maxima)

    def sub(items: Iterable[Assignment], blocked: frozenset[sp.Expr]) -> tuple[Assignment, ...]:
        return tuple(Assignment(a.target, rewrite_expr(a.expr, blocked)) for a in items)

    first = [sub(g, frozenset()) for g in groups]
    blocked = frozenset(f.args[0] for g in first for a in g for f in a.expr.atoms(KernelDF))
    pair, sums, sums_j, maxima = (sub(g, blocked) for g in groups) if blocked else first
    return replace(p, pair=pair, sums=sums, sums_j=sums_j, maxima=maxima)


def gradient_over_r(eqs: Equations) -> Equations:
    """The passes with (1/r) f'(r/h) written (1/h) g(r/h) where :func:`applies`."""
    if not applies(eqs):
        return eqs
    return replace(eqs, passes=tuple(rewrite_pass(p) for p in eqs.passes))
