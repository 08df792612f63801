"""``[codegen] precision``: the pair arithmetic in float32 (docs/precision.md).

* "double" (the default): everything in double; the C is what it always was.
* "mixed": each pair's contribution in float32, the sums over pairs in double (in the
  3D cell tiles, emit/vector_tiles.py: float32 over one pair loop, then double).
* "single": the pair's contribution and the sums over pairs in float32.

What stays double in both: the particles struct (the ABI: hosts and the Python side
are unchanged), the copies in cell order, everything per particle (loads of i, the
finish after the sums, the integrator), and every *difference* a pair forms of two
double values.  The separation dx = x_i - x_j is formed in double and then narrowed
(no origin, cell-relative or global, can lose digits of it: SWIFT's reason to subtract
the cell centre), and so is every difference of a field between i and j that the pair
expressions hold (v_i - v_j: a bulk flow does not cost the velocity differences their
digits; Galilean invariance is kept to float32's 6e-8 of the difference).  Everything
else a pair reads is narrowed where it is used (``(float)m_j``).

In 3D (vector = true, open axes) the scan of the candidates, which only decides which
are within reach, reads float32 copies relative to the cells instead (RELATIVE,
relative_copies; emit/driver.py makes them, emit/vector.py scans them): 8 lanes on
20 bytes a candidate; the pairs it keeps are computed as above.

What float32 cannot hold is refused: at spec load (front/spec.py) adaptive h (its
Newton iteration converges h to 1e-10 on sums float32 holds to 6e-8) and "single"
without ``vector = true`` (the scalar loops add into double sums by pointer); at run
time (lagrange2c.run) a state whose values leave the range where float32 keeps its 24
bits, or whose positions the float32 scan cannot place (lagrange2c/run/precision.py).
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import groupby
from typing import Any

import sympy as sp
from sympy.codegen.ast import float32, real

from lagrange2c.emit.printer import SPHCodePrinter
from lagrange2c.errors import SpecError
from lagrange2c.ir.kinds import Precision

#: the largest float32
FLT_MAX = 3.4028234663852886e38

#: The float32 copies the scan of a relative-copies build reads (docs/precision.md,
#: "The float32 scan"), members of the context: x as a multiple of a power of two
#: (exact in float32) plus the rest, y and z relative to their cell's lower edge, h.
RELATIVE = ("rel_x_hi", "rel_x_lo", "rel_y", "rel_z", "rel_h")
#: the zeros after the n values of each copy: the scan reads whole blocks (vector.SCAN)
RELATIVE_PAD = 16


def relative_copies(
    narrowed_pairs: bool, dimension: int, periodic: Sequence[bool], adaptive: bool, vector: bool
) -> bool:
    """Whether the scan of the candidates runs on float32 copies (RELATIVE) in cell
    order: a float32 build's blocked vector scan (3D, vector = true) over open axes.
    Elsewhere (1D, 2D, scalar loops, periodic axes, host lists) it reads the double
    copies as before.  (Adaptive h is refused in float32 altogether.)"""
    return narrowed_pairs and vector and dimension == 3 and not any(periodic) and not adaptive


def contract_pragma(precision: Precision) -> str:
    """The C lines that let the compiler fuse a float32 build's multiply-adds (FMA), or ""
    for double (its C unchanged).  Under -std=c99, gcc contracts nothing
    (-ffp-contract=off, ISO C's rounding of each operation), which doubles the pair
    arithmetic's multiplies and adds; a fused one rounds once instead of twice, well
    within a float32 build's bound (docs/precision.md).  File-wide and first, so that the
    kernel's float helpers inline into the pair loops (gcc does not inline across
    different fp-contract settings)."""
    if not narrowed(precision):
        return ""
    return (
        "/* float32 build: multiply-adds fused (FMA), a pair's terms rounded once (emit/precision.py) */\n"
        "#if defined(__clang__)\n#pragma clang fp contract(fast)\n"
        '#elif defined(__GNUC__)\n#pragma GCC optimize("fp-contract=fast")\n#endif'
    )


def pack_table(name: str) -> str:
    """``NAME_PACK``, ``NAME_BIT``: for each 8-bit mask of a float scan's candidates, the positions
    of its set bits (then zeros) and their count: the compaction writes 8 entries of
    the buffer at once (independent stores) and advances by the count, instead of one
    store and one dependent add per candidate (emit/vector.py, relative_scan)."""
    rows = []
    for bits in range(256):
        at = [k for k in range(8) if bits >> k & 1]
        rows.append("{" + ", ".join(map(str, at + [0] * (8 - len(at)) + [len(at)])) + "}")
    lines = [", ".join(rows[k : k + 4]) for k in range(0, 256, 4)]
    bit = ", ".join(f"{1 << k}u" for k in range(32))
    pack = ",\n    ".join(lines)
    return (
        f"static const unsigned char {name.upper()}_PACK[256][9] = {{\n    {pack}\n}};\n"
        "/* bit k of a mask: a load, not a shift by a lane's k (SSE2 has no per-lane shift) */\n"
        f"static const unsigned int {name.upper()}_BIT[32] = {{{bit}}};"
    )


def c_tokens(text: str) -> list[str]:
    """A line of C as its runs of identifier characters and of the others, in order
    (``"".join`` gives it back).  (Token by token: emit uses no regex.)"""
    return ["".join(run) for _, run in groupby(text, key=lambda ch: ch.isalnum() or ch == "_")]


def float_cutoff_line(line: str) -> str | None:
    """A line of the scan's cutoff (codegen's symmetric cutoff: ``const double h_j_cut =
    p_h[j];`` ...) in float32, reading the float32 copy of h: None if it reads any
    other array (the scan then stays double)."""
    out = []
    for token in c_tokens(line):
        if not (token[0].isalnum() or token[0] == "_"):
            out.append(token)
        elif token.startswith("p_"):
            if token != "p_h":
                return None
            out.append("rel_h")
        elif token.endswith("_i") or token.endswith("_KERNEL_SUPPORT"):
            out.append(f"((float){token})")
        else:
            out.append("float" if token == "double" else token)
    return "".join(out)


def narrowed(precision: Precision) -> bool:
    """Whether a pair's arithmetic is float32."""
    return precision != "double"


def pair_type(precision: Precision) -> str:
    """The C type of a pair's arithmetic."""
    return "float" if narrowed(precision) else "double"


def sum_type(precision: Precision) -> str:
    """The C type of the sums over pairs (the pass's accumulators)."""
    return "float" if precision == "single" else "double"


def literal(value: str, precision: Precision) -> str:
    """A double literal of the generated C (``2.0``, ``0.0``) in the pair's type."""
    return value + "F" if narrowed(precision) and value[-1].isdigit() else value


class FloatPrinter(SPHCodePrinter):
    """Prints a pair's expressions in float32: ``sqrtf``, ``2.0F/5.0F``, the kernel's
    float versions (``NAME_kernel_f_float``).  ``wide``: the names that hold doubles
    (particle i's values, the loads at j, run-time parameters): each is narrowed
    where it is used, and a difference of two of them (``vx_i - vx_j``) is formed in
    double first (one rounding of the difference, not of each term)."""

    ONE, SQRT, KERNEL = "1.0F", "sqrtf", "_float"

    def __init__(self, prefix: str, wide: frozenset[str] = frozenset()) -> None:
        super().__init__(prefix, {"type_aliases": {real: float32}})
        self.wide = wide

    def _wide(self, e: sp.Expr) -> bool:
        return isinstance(e, sp.Symbol) and (self.aliases.get(e) or e.name) in self.wide

    def _print_Symbol(self, expr: sp.Symbol) -> str:
        name = super()._print_Symbol(expr)
        return f"((float){name})" if self._wide(expr) else name

    def _print_Add(self, expr: sp.Add, order: Any = None) -> str:
        terms = expr.as_ordered_terms()
        if len(terms) == 2 and self._wide(terms[0]):
            neg = -terms[1]
            if self._wide(neg):
                a, b = (SPHCodePrinter._print_Symbol(self, s) for s in (terms[0], neg))
                return f"((float)({a} - {b}))"
        return super()._print_Add(expr, order)

    def _print_Pow(self, expr: sp.Pow) -> str:
        # x**4 .. x**8 of a name by squaring, ((x*x)*(x*x))*x: 3 multiplies for x**5
        # and x**6 (the kernel's (2 - q)**5, **6) instead of a chain of 4 or 5; the
        # compiler forms the repeated x*x once (no reassociation: ISO C allows that).
        # Rounded differently from the chain, by a few float32 ulps: float builds only.
        n = int(expr.exp) if expr.exp.is_Integer else 0
        if not (4 <= n <= 8 and expr.base.is_Symbol):
            return super()._print_Pow(expr)
        x = self._print(expr.base)
        square = f"({x}*{x})"
        fourth = f"({square}*{square})"
        rest = {4: "", 5: f"*{x}", 6: f"*{square}", 7: f"*{square}*{x}", 8: f"*{fourth}"}[n]
        return f"({fourth}{rest})"

    def _print_Float(self, expr: sp.Float) -> str:
        if not abs(float(expr)) <= FLT_MAX:  # (the literal would be inf in float32)
            raise SpecError(
                f"a constant of the model ({sp.sstr(expr)[:40]}) is beyond float32's range"
                ': use [codegen] precision = "double", or parameters of smaller magnitude'
            )
        return super()._print_Float(expr)
