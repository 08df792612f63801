"""C99 printing of expressions: SymPy's C99CodePrinter with the choices SPH loops need.

* integer powers as multiplications (``x*x*x``, ``1.0/(x*x)``), not ``pow``;
* ``pi``/``E`` and other exact constants as 17-digit literals (``M_PI`` is not C99);
* the kernel functions as calls of the model's own static inline functions.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from typing import Any

import sympy as sp
from sympy.printing.c import C99CodePrinter
from sympy.printing.precedence import precedence

from lagrange2c.errors import SpecError
from lagrange2c.optimise.fold import fold_constants

MAX_EXPANDED_POWER = 8


class SPHCodePrinter(C99CodePrinter):
    """Prints one model's expressions; ``prefix`` names its kernel functions."""

    #: the spellings of the type this printer computes in (emit.precision: float32's)
    ONE, SQRT, KERNEL = "1.0", "sqrt", ""

    def __init__(self, prefix: str, settings: dict[str, Any] | None = None) -> None:
        super().__init__(settings or {})
        self.prefix = prefix
        self.aliases: dict[sp.Symbol, str] = {}  # {Symbol: the name printed for it}, set by `aliased`

    @contextmanager
    def aliased(self, aliases: dict[sp.Symbol, str]) -> Iterator[SPHCodePrinter]:
        """Print the symbols of ``aliases`` under other names.  The symbols stay in
        the expressions, so the order of the printed operands (sorted by the
        symbols' names) and with it every rounding is what it was."""
        saved, self.aliases = self.aliases, aliases
        try:
            yield self
        finally:
            self.aliases = saved

    def _print_Symbol(self, expr: sp.Symbol) -> str:
        alias = self.aliases.get(expr)
        return alias if alias is not None else super()._print_Symbol(expr)

    def _print_KernelF(self, expr: sp.Expr) -> str:
        return f"{self.prefix}_kernel_f{self.KERNEL}({self._print(expr.args[0])})"

    def _print_KernelDF(self, expr: sp.Expr) -> str:
        return f"{self.prefix}_kernel_dfdq{self.KERNEL}({self._print(expr.args[0])})"

    def _print_KernelDFQ(self, expr: sp.Expr) -> str:
        return f"{self.prefix}_kernel_dfdq_q{self.KERNEL}({self._print(expr.args[0])})"

    def _print_KernelD2F(self, expr: sp.Expr) -> str:
        return f"{self.prefix}_kernel_d2fdq2{self.KERNEL}({self._print(expr.args[0])})"

    def _print_Integer(self, expr: sp.Integer) -> str:
        # beyond 2^53 an integer is not exact in a double anyway, and beyond
        # 2^63 it is not even a valid C literal
        if abs(int(expr)) > 2**53:
            return self._print(sp.Float(expr, 17))
        return super()._print_Integer(expr)

    def _print_Rational(self, expr: sp.Rational) -> str:
        if abs(expr.p) > 2**53 or expr.q > 2**53:
            return self._print(sp.Float(expr, 17))
        return super()._print_Rational(expr)

    def _print_Float(self, expr: sp.Float) -> str:
        # a value beyond the doubles (K*K with K = 1e300) would print as 1e+600: inf in C
        if not math.isfinite(float(expr)):
            raise SpecError(
                f"a constant of the model is not a finite double ({sp.sstr(expr)[:40]})"
                ": use parameters of smaller magnitude"
            )
        return super()._print_Float(expr)

    def _print_NumberSymbol(self, expr: sp.Expr) -> str:
        return self._print(sp.Float(expr, 17))

    def _print_Exp1(self, expr: sp.Expr) -> str:
        return self._print(sp.Float(sp.E, 17))

    def _print_Pi(self, expr: sp.Expr) -> str:
        return self._print(sp.Float(sp.pi, 17))

    def _print_Pow(self, expr: sp.Pow) -> str:
        base, exp = expr.base, expr.exp
        prec = precedence(expr)
        if exp.is_Integer and 1 < abs(exp) <= MAX_EXPANDED_POWER:
            b = self.parenthesize(base, prec)
            chain = "*".join([b] * int(abs(exp)))
            return f"({chain})" if exp > 0 else f"({self.ONE}/({chain}))"
        if exp == sp.Rational(-1, 2):
            return f"({self.ONE}/{self.SQRT}({self._print(base)}))"
        if exp.is_Rational and exp.q == 2 and abs(exp.p) <= 2 * MAX_EXPANDED_POWER + 1 and abs(exp) > 1:
            # x**(5/2) = x*x*sqrt(x): one sqrt instead of a pow
            whole = sp.Pow(base, sp.Integer(int(abs(exp)) * (1 if exp > 0 else -1)), evaluate=False)
            half = sp.Pow(base, sp.Rational(1, 2) * (1 if exp > 0 else -1), evaluate=False)
            return f"({self._print(whole)}*{self._print(half)})"
        return super()._print_Pow(expr)


def c_expression(expr: sp.Expr, prefix: str) -> str:
    return SPHCodePrinter(prefix).doprint(fold_constants(expr))


def power_bases_to_temporaries(
    exprs: Iterable[sp.Expr], symbols: Iterator[sp.Symbol]
) -> tuple[list[tuple[sp.Symbol, sp.Expr]], list[sp.Expr]]:
    """Give every compound base of an expanded integer power its own temporary.

    ``(1 - q/2)**6`` is printed as a product of six factors; naming the base first
    keeps the C short and the arithmetic at one evaluation of the base.
    Returns ([(symbol, base)], new expressions).
    """
    temps: list[tuple[sp.Symbol, sp.Expr]] = []
    seen: dict[sp.Expr, sp.Symbol] = {}

    def visit(e: sp.Expr) -> sp.Expr:
        if e.is_Atom:
            return e
        args = [visit(a) for a in e.args]
        e = e.func(*args) if args != list(e.args) else e
        if e.is_Pow and e.exp.is_Integer and 1 < abs(e.exp) <= MAX_EXPANDED_POWER and not e.base.is_Atom:
            if e.base not in seen:
                seen[e.base] = next(symbols)
                temps.append((seen[e.base], e.base))
            return sp.Pow(seen[e.base], e.exp)
        return e

    return temps, [visit(e) for e in exprs]
