"""Constant folding: symbol-free irrational subexpressions become 20-digit Floats."""

from __future__ import annotations

import sympy as sp


def fold_constants(expr: sp.Expr) -> sp.Expr:
    """Replace symbol-free irrational subexpressions (pi, exp(9), erf(3)...) by Floats.

    Rationals stay exact (printed as ``3.0/4.0``), and exponents are left alone so
    integer and half-integer powers are still recognised.
    """
    if expr.is_Atom:
        return sp.Float(expr, 20) if expr.is_NumberSymbol else expr
    if (
        not expr.free_symbols
        and not expr.is_Rational
        and expr.is_number
        and not isinstance(expr, sp.logic.boolalg.Boolean)
    ):
        value = sp.N(expr, 20)
        if value.is_Float:
            return value
    if expr.is_Pow:
        return sp.Pow(fold_constants(expr.base), expr.exp)
    return expr.func(*[fold_constants(a) for a in expr.args])
