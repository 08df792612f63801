"""The pair vocabulary every stage shares: per-particle symbols ``<name>_i`` / ``<name>_j``,
the separation ``d<axis>``, the distance ``r`` and its inverse, the abstract kernel shape
f(q) with its derivatives, and the exchange of i and j."""

from __future__ import annotations

import sympy as sp
from sympy.printing.printer import Printer

from lagrange2c.ir.kinds import Side


class KernelF(sp.Function):
    """Kernel shape function f(q); its derivatives are KernelDF, KernelD2F."""

    nargs = 1

    def fdiff(self, argindex: int = 1) -> sp.Expr:
        return KernelDF(self.args[0])

    def _latex(self, printer: Printer) -> str:
        return rf"f\left({printer._print(self.args[0])}\right)"


class KernelDF(sp.Function):
    nargs = 1

    def fdiff(self, argindex: int = 1) -> sp.Expr:
        return KernelD2F(self.args[0])

    def _latex(self, printer: Printer) -> str:
        return rf"f'\left({printer._print(self.args[0])}\right)"


class KernelD2F(sp.Function):
    nargs = 1

    def _latex(self, printer: Printer) -> str:
        return rf"f''\left({printer._print(self.args[0])}\right)"


class KernelDFQ(sp.Function):
    """f'(q) / q, for a kernel whose f' vanishes at q = 0 on every piece (Wendland's):
    a polynomial, so that (1/r) f'(r/h) is (1/h) KernelDFQ(r/h), with no division
    (optimise/gradient_over_r.py)."""

    nargs = 1

    def _latex(self, printer: Printer) -> str:
        return rf"\frac{{f'\left({printer._print(self.args[0])}\right)}}{{{printer._print(self.args[0])}}}"


class PairDistance(sp.Function):
    """|r_i - r_j| as a function of the separation components (dx, dy, dz)."""

    is_positive = True

    def fdiff(self, argindex: int = 1) -> sp.Expr:
        return self.args[argindex - 1] / self

    def _latex(self, printer: Printer) -> str:
        return r"\left|\mathbf{r}_i - \mathbf{r}_j\right|"


POSITIVE = {"rho", "m", "h"}


def particle(name: str, side: Side) -> sp.Symbol:
    """The symbol of per-particle quantity ``name`` at particle ``side`` ('i' or 'j')."""
    if name in POSITIVE:
        return sp.Symbol(f"{name}_{side}", positive=True)
    return sp.Symbol(f"{name}_{side}", real=True)


#: Pair-level symbols used by the generated pair loops.
R = sp.Symbol("r", positive=True)


RINV = sp.Symbol("rinv", nonnegative=True)  # 1/r, and 0 for coincident particles


#: In 1D, dx/r is the sign of dx (0 for coincident particles): no sqrt, no division.
SIGN_DX = sp.Symbol("sign_dx", real=True)


def separation(axis: str) -> sp.Symbol:
    return sp.Symbol("d" + axis, real=True)


def swap_particles(expr: sp.Expr) -> sp.Expr:
    """Exchange the roles of particles i and j in an expression."""
    names = {s.name.rsplit("_", 1)[0] for s in expr.free_symbols if s.name.endswith(("_i", "_j"))}
    mapping = {}
    for n in names:
        mapping[particle(n, "i")] = particle(n, "j")
        mapping[particle(n, "j")] = particle(n, "i")
    return expr.xreplace(mapping)


def self_term(expr: sp.Expr) -> sp.Expr:
    """A pair-form expression at j = i, as the C evaluates it: j's values are i's, zero
    separation, r = 0 and rinv = 0."""
    same = {s: particle(s.name[:-2], "i") for s in expr.free_symbols if s.name.endswith("_j")}
    zero = {separation(a): 0 for a in "xyz"} | {R: 0, RINV: 0}
    return expr.xreplace(same).xreplace(zero)
