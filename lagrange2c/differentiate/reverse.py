"""Reverse mode on the pass IR: the vector-Jacobian product w^T J of one evaluation.

The primal passes run first (each also keeps its accumulators in work arrays); then,
pass by pass in reverse order, the adjoints of what a pass loads are formed from the
adjoints of what it stores.  Within a pass with stores s = F_s(acc, loads_i) and
accumulators acc_i = sum_j g(i, j):

    accbar_i = sum_s dF_s/dacc * sbar_i                          (a per-particle pass)
    Lbar_k  += sum_s dF_s/dL_k sbar_k
             + sum_j [dg(k, j)/dL_k accbar_k + dg(j, k)/dL_k accbar_j]

The second sum is the transpose of the pair sum: a loop over the neighbours j of k
with i and j exchanged in the term (in pair form: i <-> j and d<axis> -> -d<axis>),
over r < support max(h_k, h_j), as j's gather reaches k.  The position enters a pair
term through d<axis>, r and 1/r.  Each pass's share of an adjoint is its own work
array; the adjoint of an array is the sum of the shares (and of its cotangent input
``<array>_bar``), so no array is read and written by one pass.

An iterated pass (adaptive h: h_i solves R(sums, h_i) = 0) has h_i as a function of
what it reads, dh_i = -dR|_h / (dR/dh).  Its adjoint collects everything h_i feeds (its
own cotangent, later passes' shares, the pass's outputs directly and through the
sums' h-derivatives, kept by one more pass at the solution) into
lambda_i = -hbar_i / (dR/dh); R then acts as one more output with adjoint lambda_i.
"""

from __future__ import annotations

from dataclasses import replace

import sympy as sp

from lagrange2c.differentiate.forward import name_kinks, split
from lagrange2c.errors import NotSupportedError
from lagrange2c.ir import symbols as S
from lagrange2c.ir.equations import Array, Assignment, Equations, Pass
from lagrange2c.ir.kinds import Neighbours, Side
from lagrange2c.ir.pairs import RINV, R, particle, separation, swap_particles


def swap_pair(expr: sp.Expr, dimension: int) -> sp.Expr:
    """A pair-form term with i and j exchanged (the separation changes sign)."""
    return swap_particles(expr).xreplace({separation(a): -separation(a) for a in S.axes(dimension)})


def partial(expr: sp.Expr, array: str, side: Side, dimension: int) -> sp.Expr:
    """d expr / d array_side, through d<axis>, r and 1/r for a position."""
    out = sp.diff(expr, particle(array, side))
    if array in S.axes(dimension):
        sep = separation(array)
        through = sp.diff(expr, sep) + sp.diff(expr, R) * sep * RINV - sp.diff(expr, RINV) * sep * RINV**3
        out += through if side == "i" else -through
    return out


def _inline(group, values: dict) -> list[tuple[sp.Symbol, sp.Expr]]:
    """Each assignment with the earlier targets (and ``values``) substituted."""
    out = []
    for a in group:
        e = a.expr.xreplace(values)
        values[a.target] = e
        out.append((a.target, e))
    return out


def _pair_transpose(p: Pass, before: dict, arrays: list[str], dimension: int
                    ) -> tuple[tuple[Assignment, ...], dict[str, sp.Expr]]:
    """The transposed pair sums of a pass with pair temporaries, kept as temporaries.

    Reverse mode inside the pair: from the seeds accbar_i of the sums, each temporary t
    gets tbar = sum over its uses u of (de_u/dt) ubar, and each load L_s the share
    sum_u (de_u/dL_s) ubar.  The share at s = i is the pair's own term for particle i;
    the share at s = j, with i and j exchanged (the temporaries recomputed for the pair
    seen from j, ``<t>_sw``), is what j's sum takes from i.  Each derivative is of one
    small assignment (a limiter's maxima stay apart, see forward.name_kinks), where
    inlining the temporaries first would differentiate the whole nested expression."""
    program = [(a.target, a.expr.xreplace(before)) for a in p.pair]
    program += [(a.target, a.expr.xreplace(before)) for a in p.sums]
    ubar = {acc.target: particle(f"{acc.target.name}_bar", "i") for acc in p.sums}
    bars = []  # in the order they are computed: the last temporary's first
    for t, _ in reversed(program[:len(p.pair)]):
        total = sp.Add(*(sp.diff(e, t) * ubar[u] for u, e in program if u in ubar and e.has(t)))
        bars.append(Assignment(sp.Symbol(f"{t.name}_bar", real=True), total))
        ubar[t] = bars[-1].target
    lines = [Assignment(t, e) for t, e in program[:len(p.pair)]] + bars
    shares = {side: {L: sp.Add(*(partial(e, L, side, dimension) * ubar[u] for u, e in program))
                     for L in arrays} for side in ("i", "j")}
    rename = {a.target: sp.Symbol(f"{a.target.name}_sw", real=True) for a in lines}
    swapped = tuple(Assignment(rename[a.target], swap_pair(a.expr.xreplace(rename), dimension))
                    for a in lines)
    terms = {L: shares["i"][L] + swap_pair(shares["j"][L].xreplace(rename), dimension) for L in arrays}
    return tuple(lines) + swapped, terms


class _Adjoint:
    def __init__(self, eqs: Equations, cotangents: tuple[str, ...], wanted: tuple[str, ...]):
        self.eqs, self.d = eqs, eqs.dimension
        self.arrays = {a.name: a for a in eqs.arrays}
        self.cotangents, self.wanted = cotangents, wanted
        self.shares: dict[str, list[str]] = {}  # array -> the work arrays of its adjoint's shares
        self.new: list[Array] = []
        self.kept = {a.name for a in eqs.arrays if a.description.startswith("accumulator ")}

    def bar(self, array: str, side: Side = "i") -> sp.Expr:
        terms = [particle(f"{array}_bar", side)] if array in self.cotangents else []
        return sp.Add(*terms, *(particle(s, side) for s in self.shares.get(array, ())))

    def differentiable(self, array: str) -> bool:
        role = self.arrays[array].role if array in self.arrays else None
        return role in ("output", "work", "inout") or array in self.wanted

    def loads(self, exprs) -> set[str]:
        found = set()
        for e in exprs:
            for s in e.free_symbols:
                base, side = split(s)
                if (side is not None and base in self.arrays and base not in self.kept
                        and self.differentiable(base)):
                    found.add(base)
        if any(e.has(R, RINV, *(separation(a) for a in S.axes(self.d))) for e in exprs):
            found |= {a for a in S.axes(self.d) if a in self.wanted}
        return found

    def work(self, name: str, what: str) -> str:
        if name in self.arrays or any(a.name == name for a in self.new):
            raise NotSupportedError(f"the adjoint's array name '{name}' is taken")
        self.new.append(Array(name, "work", what))
        return name

    def reverse(self, p: Pass) -> tuple[Pass, ...]:
        it = p.iterate
        if p.sums_j or (it is not None and p.before):
            raise NotSupportedError(f"the adjoint of pass {p.name} (values recomputed in an "
                                    "iteration) is not derived")
        before = dict(_inline(p.before, {}))
        pair = dict(_inline(p.pair, dict(before)))
        sums = [(a.target, a.expr.xreplace(pair).xreplace(before)) for a in p.sums]
        acc_load = {acc: particle(acc.name, "i") for acc, _ in sums}
        values = _inline((it.inside if it is not None else ()) + p.after, dict(before))
        stores = [(t, e.xreplace(acc_load)) for t, e in values
                  if split(t)[1] == "i" and split(t)[0] in self.arrays]
        # a maximum over the neighbours (the time step's signal speed) is not differentiated:
        # what it gives takes no cotangent
        maxima = {a.target for a in p.maxima}
        for t, e in stores:
            if e.free_symbols & maxima and split(t)[0] in self.cotangents:
                raise NotSupportedError(f"'{split(t)[0]}' comes from a maximum over the neighbours, "
                                        "which is not differentiated: it takes no cotangent")
        stores = [(t, e) for t, e in stores if not e.free_symbols & maxima]
        sbar = {t: self.bar(split(t)[0]) for t, _ in stores}
        fbar = {acc: sum((sp.diff(e, load) * sbar[t] for t, e in stores), sp.Integer(0))
                for acc, load in acc_load.items()}
        lines: list[Assignment] = []
        skip: set[str] = set()
        if it is not None:  # the unknown u solves R = 0: ubar reaches the rest through lambda
            u, program = it.unknown, dict(values)
            residual = program[it.residual].xreplace(acc_load)
            held = self.bar(split(u)[0]) + sum((sp.diff(e, u) * sbar[t] for t, e in stores), sp.Integer(0))
            held += sum((fbar[acc] * particle(f"{acc.name}_d{split(u)[0]}", "i") for acc in fbar),
                        sp.Integer(0))
            lam = particle(self.work(f"{p.name}_lambda", "adjoint of the h residual"), "i")
            lines.append(Assignment(lam, -held / program[it.slope].xreplace(acc_load)))
            fbar = {acc: f + lam * sp.diff(residual, acc_load[acc]) for acc, f in fbar.items()}
            stores.append((it.residual, residual))
            sbar[it.residual] = lam
            skip.add(split(u)[0])
        passes = []
        if sums or lines:
            lines += [Assignment(particle(f"{acc.name}_bar", "i"), fbar[acc]) for acc in acc_load]
            for acc in acc_load:
                self.work(f"{acc.name}_bar", f"adjoint of the accumulator {acc.name}")
            passes.append(Pass(name=f"{p.name}_adjoint_sums", doc=f"adjoints of {p.name}'s sums",
                               neighbours=None, after=tuple(lines)))
        new_sums, new_after, shares = [], [], []
        loaded = sorted(self.loads([e for _, e in sums] + [e for _, e in stores]) - skip)
        new_pair: tuple[Assignment, ...] = ()
        if p.pair and it is None:
            new_pair, pair_terms = _pair_transpose(p, before, loaded, self.d)
        for array in loaded:
            direct = sum((partial(e, array, "i", self.d) * sbar[t] for t, e in stores), sp.Integer(0))
            total = direct
            if new_pair:
                acc_sum = sp.Symbol(f"{array}_bar_{p.name}_sum", real=True)
                if pair_terms[array] != 0:
                    new_sums.append(Assignment(acc_sum, pair_terms[array]))
                    total += acc_sum
            elif sums:
                acc_sum = sp.Symbol(f"{array}_bar_{p.name}_sum", real=True)
                term = sum((partial(g, array, "i", self.d) * particle(f"{acc.name}_bar", "i")
                            + swap_pair(partial(g, array, "j", self.d), self.d)
                            * particle(f"{acc.name}_bar", "j") for acc, g in sums), sp.Integer(0))
                if term != 0:
                    new_sums.append(Assignment(acc_sum, term))
                    total += acc_sum
            if total == 0:
                continue
            name = self.work(f"{array}_bar_{p.name}", f"share of {p.name} in the adjoint of {array}")
            new_after.append(Assignment(particle(name, "i"), total))
            shares.append((array, name))
        for array, name in shares:
            self.shares.setdefault(array, []).append(name)
        # the transpose of a gather reaches the j whose gather reaches i
        transposed: Neighbours | None = "symmetric" if p.neighbours == "gather" else p.neighbours
        neighbours = transposed if new_sums else None
        passes.append(Pass(name=f"{p.name}_adjoint", doc=f"adjoints of what {p.name} reads",
                           neighbours=neighbours, pair=new_pair if new_sums else (),
                           sums=tuple(new_sums), after=tuple(new_after),
                           skip_self=p.skip_self and bool(new_sums),
                           cutoff=p.cutoff if new_sums else None))
        return tuple(passes)


def keep_sums(p: Pass) -> tuple[Pass, tuple[str, ...]]:
    """The pass also storing its accumulators (the adjoint reads them at i)."""
    stores = tuple(Assignment(particle(a.target.name, "i"), a.target) for a in p.sums)
    return replace(p, after=p.after + stores), tuple(a.target.name for a in p.sums)


def unknown_sums(p: Pass) -> tuple[Pass, tuple[str, ...]]:
    """After an iterated pass: each accumulator's derivative in the converged unknown,
    sum_j dg/du_i (lambda = -ubar / (dR/du) needs them), as work arrays <acc>_d<u>."""
    assert p.iterate is not None
    u, pair = p.iterate.unknown, dict(_inline(p.pair, {}))
    sums, after = [], []
    for a in p.sums:
        name = f"{a.target.name}_d{split(u)[0]}"
        acc = sp.Symbol(name + "_sum", real=True)
        sums.append(Assignment(acc, sp.diff(a.expr.xreplace(pair), u)))
        after.append(Assignment(particle(name, "i"), acc))
    return Pass(name=f"{p.name}_unknown_sums", doc=f"d(sums of {p.name})/d{u} at the solution",
                neighbours=p.neighbours, sums=tuple(sums), after=tuple(after),
                skip_self=p.skip_self, cutoff=p.cutoff), tuple(a.target.name[:-2] for a in after)


def adjoint(eqs: Equations, cotangents: tuple[str, ...], wanted: tuple[str, ...]) -> Equations:
    """The primal passes, then the adjoint ``<input>_bar`` of each ``wanted`` input for the
    cotangent inputs ``<output>_bar`` of ``cotangents``."""
    if set(wanted) & set(cotangents):
        raise NotSupportedError("an array is both an input to differentiate and a cotangent")
    primal, kept, reversible = [], [], []
    for p in eqs.passes:
        q, names = keep_sums(p if p.iterate is not None else name_kinks(p))
        primal.append(q)
        reversible.append(q)
        kept += [Array(n, "work", f"accumulator {n}, kept for the adjoint") for n in names]
        if p.iterate is not None:
            q, names = unknown_sums(p)
            primal.append(q)
            kept += [Array(n, "work", f"accumulator {n}, kept for the adjoint") for n in names]
    eqs = replace(eqs, arrays=eqs.arrays + tuple(kept), passes=tuple(primal))
    adj = _Adjoint(eqs, cotangents, wanted)
    backward: list[Pass] = []
    for p in reversed(reversible):  # (not the unknown's sums: coefficients, not a function)
        backward += adj.reverse(p)
    final = tuple(Assignment(particle(f"{a}_bar", "i"), adj.bar(a)) for a in wanted)
    arrays = eqs.arrays + tuple(Array(f"{c}_bar", "input", f"cotangent of {c}") for c in cotangents)
    arrays += tuple(adj.new) + tuple(Array(f"{a}_bar", "output", f"adjoint of {a}") for a in wanted)
    passes = eqs.passes + tuple(q for q in backward if q.sums or q.after) + (
        Pass(name="adjoint_inputs", doc="the adjoints of the inputs: the sum of their shares",
             neighbours=None, after=final),)
    return replace(eqs, arrays=arrays, passes=passes)
