"""Forward mode on the pass IR: every assignment t = e gains a companion per direction,

    dt = sum_s (de/ds) ds,

over the symbols s of e that carry a tangent: the pass's own temporaries and
accumulators (their companions, defined just before), loads of arrays an earlier
pass stored (their tangent arrays), loads of input arrays the direction seeds
(``<array>_dot``), the separation d<axis> = x_i - x_j and r, 1/r through it, and
the direction's parameter (ds = 1).  The companions sit beside the primal
assignments in the same pass, so CSE shares their subexpressions and the one model
is printed by the existing code generator.

An iterated pass (adaptive h: h_i solves R(h_i) = 0 by Newton) is left as it is and
followed by a pass at the converged h_i: the tangents at fixed h_i first, then the
implicit derivative dh_i = -dR|_(h fixed) / (dR/dh), then every accumulator's
tangent completed by its h-derivative sum times dh_i.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field, replace

import sympy as sp

from lagrange2c.errors import NotSupportedError
from lagrange2c.ir import symbols as S
from lagrange2c.ir.equations import Array, Assignment, Equations, Pass
from lagrange2c.ir.kinds import ArrayRole, Side
from lagrange2c.ir.pairs import RINV, SIGN_DX, R, particle, separation


@dataclass(frozen=True)
class Direction:
    """One tangent direction: d/d(parameter), or the inputs' tangent arrays (J v)."""

    name: str  # "gamma" -> drho_dgamma; "dot" -> rho_dot
    parameter: sp.Symbol | None = None  # seeded with d(parameter) = 1
    inputs: tuple[str, ...] = ()  # input arrays whose tangents are input arrays

    def tangent_name(self, base: str) -> str:
        return f"d{base}_d{self.name}" if self.parameter is not None else f"{base}_{self.name}"


def _step(x: sp.Expr, at_zero: sp.Expr = sp.S.Half) -> sp.Expr:
    return sp.Piecewise((1, x > 0), (0, x < 0), (at_zero, True))


def explicit_kinks(expr: sp.Expr) -> sp.Expr:
    """SymPy's derivatives of Max, Min and Abs (Heaviside, sign) as Piecewise, which the
    C printer prints; the value at the kink is SymPy's: Heaviside(0) = 1/2 and sign(0) = 0,
    the mean of the two one-sided derivatives (docs/sensitivities.md, Kinks)."""
    if expr.has(RootAbs, FlooredInverse):
        expr = expr.replace(RootAbs, lambda x, e: sp.Abs(x) ** e)
        expr = expr.replace(FlooredInverse, lambda y, c: 1 / sp.Max(c, y))
    if not expr.has(sp.Heaviside, sp.sign):
        return expr
    expr = expr.replace(sp.Heaviside, lambda x, *h0: _step(x, h0[0] if h0 else sp.S.Half))
    return expr.replace(sp.sign, lambda x: _step(x, sp.Integer(0)) - _step(-x, sp.Integer(0)))


_KINKS = (sp.Max, sp.Min, sp.Abs)


class RootAbs(sp.Function):
    """|x|^e for 0 < e < 1 (the conductivity's sqrt|P_i - P_j|), whose derivative
    e |x|^(e-1) sign(x) is infinite at x = 0: there it is taken as 0, the value of the
    central difference (|x|^e is even), so that no 0 * inf reaches the C."""

    def fdiff(self, argindex=1):
        x, e = self.args
        return sp.Piecewise((e * sp.Abs(x) ** (e - 1) * sp.sign(x), sp.Ne(x, 0)), (0, True))


class FlooredInverse(sp.Function):
    """1 / max(c, y) for a tiny floor c (the limiter's 1e-300, against 0/0): its derivative
    -1/y^2 where y > c, else 0.  Written out, the chain rule's -N dy / max(c, y)^2 is
    0 * inf where the floor holds (c^2 underflows to 0): this keeps that 0."""

    def fdiff(self, argindex=1):
        y, c = self.args
        return sp.Piecewise((-1 / y**2, y > c), (0, True))


def _floored_inverse(e: sp.Expr) -> sp.Expr | None:
    """y of 1 / Max(c, y) with a constant 0 < c < 1e-100, else None."""
    if not (e.is_Pow and e.exp == -1 and isinstance(e.base, sp.Max) and len(e.base.args) == 2):
        return None
    c, y = sorted(e.base.args, key=lambda a: not a.is_Number)
    return y if c.is_Number and 0 < c < sp.Float(1e-100) and not y.is_Number else None


def _root_abs(e: sp.Expr) -> bool:
    return (e.is_Pow and isinstance(e.base, sp.Abs) and e.exp.is_Rational and 0 < e.exp < 1)


def name_kinks(p: Pass) -> Pass:
    """``p`` with every argument of a Max, Min or Abs in its pair terms and sums, and every
    such kink inside a larger expression, a pair temporary of its own (``kink<k>``).

    The values are unchanged; the derivatives shrink: the chain rule then runs through
    small assignments (d kink = step(a - b) da + ...) instead of differentiating a
    limiter's nested maxima as one expression once per symbol in it."""
    if not any(a.expr.has(*_KINKS) for a in p.pair + p.sums):
        return p
    pair: list[Assignment] = []

    def temp(e: sp.Expr) -> sp.Expr:
        if e.is_Atom:
            return e
        sym = sp.Symbol(f"kink{len(pair)}", real=True)
        pair.append(Assignment(sym, e))
        return sym

    def walk(e: sp.Expr, top: bool) -> sp.Expr:
        if e.is_Atom:
            return e
        if _root_abs(e):
            node = RootAbs(temp(walk(e.base.args[0], False)), e.exp)
            return node if top else temp(node)
        floored = _floored_inverse(e)
        if floored is not None:
            c = next(a for a in e.base.args if a.is_Number)
            node = FlooredInverse(temp(walk(floored, False)), c)
            return node if top else temp(node)
        args = [walk(a, False) for a in e.args]
        if isinstance(e, _KINKS):
            node = e.func(*[temp(a) for a in args])
            return node if top else temp(node)
        return e.func(*args)

    for a in p.pair:
        pair.append(Assignment(a.target, walk(a.expr, True)))
    sums = tuple(Assignment(a.target, walk(a.expr, False)) for a in p.sums)
    return replace(p, pair=tuple(pair), sums=sums)


def split(sym: sp.Symbol) -> tuple[str, Side | None]:
    """(base, side) of ``<base>_i`` / ``<base>_j``; (name, None) for any other symbol."""
    name = sym.name
    if len(name) > 2 and name[-2] == "_" and name[-1] in "ij":
        return name[:-2], "i" if name[-1] == "i" else "j"
    return name, None


@dataclass
class _Tangents:
    """The tangents known so far in one direction, through the passes in order."""

    direction: Direction
    eqs: Equations
    stored: dict[str, str] = field(default_factory=dict)  # primal array -> tangent array
    local: dict[sp.Symbol, sp.Expr] = field(default_factory=dict)  # this pass's temporaries
    no_tangent: set[sp.Symbol] = field(default_factory=set)  # maxima: not differentiated
    zero: set[str] = field(default_factory=set)  # tangent arrays stored as 0 (not loaded)

    def is_store(self, sym: sp.Symbol) -> bool:
        base, side = split(sym)
        return side == "i" and any(a.name == base for a in self.eqs.arrays)

    def of(self, s: sp.Symbol) -> sp.Expr:
        d = self.direction
        if s in self.local:
            return self.local[s]
        if s in self.no_tangent:
            raise NotSupportedError(f"{s} is a maximum over the neighbours (the time step's "
                                    "signal speed), which is not differentiated")
        if s == d.parameter:
            return sp.Integer(1)
        base, side = split(s)
        arrays = {a.name: a for a in self.eqs.arrays}
        if side is not None and base in arrays:
            if base in self.zero:
                return sp.Integer(0)
            if base in self.stored:
                return particle(self.stored[base], side)
            if arrays[base].role in ("input", "inout"):  # (inout: the switch's alpha)
                return particle(d.tangent_name(base), side) if base in d.inputs else sp.Integer(0)
            raise NotSupportedError(f"the derivative of '{base}' is read before any pass gives it")
        seps = [separation(a) for a in S.axes(self.eqs.dimension)]
        if s in seps:
            return self.of(particle(s.name[1:], "i")) - self.of(particle(s.name[1:], "j"))
        if s in (R, RINV):
            dr2 = sum(sep * self.of(sep) for sep in seps)  # d(r^2)/2
            return dr2 * RINV if s == R else -dr2 * RINV**3
        return sp.Integer(0)  # constants, other parameters, sign_dx (piecewise constant)

    def derivative(self, expr: sp.Expr) -> sp.Expr:
        terms = []
        for s in sorted(expr.free_symbols - {SIGN_DX}, key=str):
            t = self.of(s)
            if t != 0:
                terms.append(sp.diff(expr, s) * t)
        return sp.Add(*terms)

    def companion(self, a: Assignment, suffix: str = "", local: bool = False) -> Assignment | None:
        """The tangent assignment of ``a`` (None for a temporary whose tangent is 0);
        ``local``: the tangent of a store kept in a temporary (a partial tangent)."""
        return self.assign(a.target, self.derivative(a.expr), suffix, local)

    def assign(self, target: sp.Symbol, de: sp.Expr, suffix: str = "",
               local: bool = False) -> Assignment | None:
        """Give ``target`` the tangent ``de``: an assignment to its tangent's symbol."""
        base, side = split(target)
        name = self.direction.tangent_name(base) + suffix
        if self.is_store(target) and not local:
            self.stored[base] = name
            sym = particle(name, "i")
            if de == 0:  # stored (an output), but read as 0
                self.zero.add(base)
                self.local[target] = sp.Integer(0)
                return Assignment(sym, de)
        elif de == 0:
            self.local[target] = sp.Integer(0)
            return None
        else:
            sym = sp.Symbol(name + (f"_{side}" if side else ""), real=True)
        self.local[target] = sym
        return Assignment(sym, de)


def _with_companions(group: Iterable[Assignment], contexts: list[_Tangents],
                     keep_stores: bool = True) -> tuple[Assignment, ...]:
    out: list[Assignment] = []
    for a in group:
        if keep_stores or not contexts[0].is_store(a.target):
            out.append(a)
        for t in contexts:
            if a.expr.free_symbols & t.no_tangent:  # what a maximum gives has no tangent
                t.no_tangent.add(a.target)
                continue
            c = t.companion(a)
            out += [c] if c is not None else []
    return tuple(out)


def _plain(p: Pass, contexts: list[_Tangents]) -> Pass:
    for t in contexts:
        t.local = {}
        t.no_tangent = {a.target for a in p.maxima}
    return replace(p, before=_with_companions(p.before, contexts),
                   pair=_with_companions(p.pair, contexts), sums=_with_companions(p.sums, contexts),
                   after=_with_companions(p.after, contexts))


def _iterated(p: Pass, contexts: list[_Tangents]) -> Pass:
    """The tangents of an iterated pass, in a pass after it at the converged unknown."""
    it = p.iterate
    assert it is not None
    if p.before:
        raise NotSupportedError(f"pass {p.name}: per-particle values recomputed in the "
                                "iteration (before the pair loop) are not differentiated")
    unknown = it.unknown
    seed = _Tangents(Direction("unknown", parameter=unknown), contexts[0].eqs)
    for t in contexts + [seed]:
        t.local, t.no_tangent = {unknown: sp.Integer(0)} if t is not seed else {}, set()
    pair = _with_companions(p.pair, contexts + [seed])
    sums = _with_companions(p.sums, contexts + [seed])  # seed: each sum's d/d(unknown)
    after: list[Assignment] = [a for a in it.inside if not contexts[0].is_store(a.target)]
    for t in contexts:
        partial = dict(t.local)
        for a in it.inside:  # the residual's tangent at the unknown held fixed
            c = t.companion(a, suffix="_fixed", local=True)
            after += [c] if c is not None else []
        step = t.assign(unknown, -t.local.get(it.residual, sp.Integer(0)) / it.slope)
        assert step is not None  # (a store)
        after.append(step)
        du = t.local[unknown]
        t.local = {**partial, unknown: du}
        for a in p.sums:  # the accumulators' tangents complete with d(sum)/d(unknown) du
            total = partial.get(a.target, 0) + seed.local.get(a.target, 0) * du
            full = sp.Symbol(t.direction.tangent_name(a.target.name) + "_total", real=True)
            after += [Assignment(full, total)] if total != 0 else []
            t.local[a.target] = full if total != 0 else sp.Integer(0)
        after += [c for c in (t.companion(a) for a in it.inside) if c is not None]
    after += _with_companions(p.after, contexts, keep_stores=False)
    tangent = Pass(name=f"{p.name}_tangent", doc=f"tangents of {p.name} at the converged "
                   f"{unknown} (implicit derivative of its residual)", neighbours=p.neighbours,
                   pair=pair, sums=sums, after=tuple(after), skip_self=p.skip_self, cutoff=p.cutoff)
    return tangent


def prune(p: Pass, arrays: set[str]) -> Pass:
    """Drop the assignments no store needs (the primal values recomputed for nothing)."""
    groups = ("before", "pair", "sums", "after")
    order = [a for g in groups for a in getattr(p, g)]

    def is_store(sym: sp.Symbol) -> bool:
        base, side = split(sym)
        return side == "i" and base in arrays

    needed: set[sp.Symbol] = set()
    for a in reversed(order):
        if is_store(a.target) or a.target in needed:
            needed |= a.expr.free_symbols
    keep = {a.target for a in order if is_store(a.target) or a.target in needed}
    def kept(group: tuple[Assignment, ...]) -> tuple[Assignment, ...]:
        return tuple(a for a in group if a.target in keep)

    p = replace(p, before=kept(p.before), pair=kept(p.pair), sums=kept(p.sums), after=kept(p.after))
    if not p.sums:  # nothing left to sum over the neighbours: a per-particle pass
        p = replace(p, neighbours=None, pair=(), skip_self=False, cutoff=None)
    return p


def _role(array: Array) -> ArrayRole:
    return "work" if array.role == "work" else "output"


def forward(eqs: Equations, directions: tuple[Direction, ...]) -> Equations:
    """``eqs`` with the tangents of every output in each direction (one model)."""
    contexts = [_Tangents(d, eqs) for d in directions]
    passes: list[Pass] = []
    for p in eqs.passes:
        if p.sums_j or p.fused_into or p.gather_variant is not None:
            raise NotSupportedError(f"pass {p.name} is already optimised: differentiate before")
        if p.iterate is None:
            passes.append(_plain(name_kinks(p), contexts))
        else:
            passes += [p, _iterated(p, contexts)]
    names = {a.name for a in eqs.arrays}
    arrays = list(eqs.arrays)
    for t in contexts:
        d = t.direction
        for base in d.inputs:
            arrays.append(Array(d.tangent_name(base), "input", f"tangent of {base} (direction {d.name})"))
        for a in eqs.arrays:
            if a.name in t.stored:
                what = f"d{a.name}/d{d.name}" if d.parameter is not None else f"tangent of {a.name}"
                arrays.append(Array(t.stored[a.name], _role(a), what))
    clash = sorted(n for n in {a.name for a in arrays[len(eqs.arrays):]} if n in names)
    if clash or len({a.name for a in arrays}) != len(arrays):
        raise NotSupportedError(f"a derivative's array name is taken: {', '.join(clash)}")
    every = {a.name for a in arrays}
    passes = [prune(p, every) if p.name.endswith("_tangent") else p for p in passes]
    return replace(eqs, arrays=tuple(arrays), passes=tuple(passes))
