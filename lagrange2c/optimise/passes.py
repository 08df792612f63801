"""Stage 3: algebraic optimisation of the passes before printing.

* factor per-particle (i-only) multipliers out of each pair sum, so the pair loop
  sums only what varies with j (sum_j c_i g_ij = c_i sum_j g_ij; products are
  never expanded, which would cost accuracy);
* common-subexpression elimination on every pass (SymPy ``cse``);
* hoist temporaries that depend only on particle i out of the neighbour loop;
* give temporaries names that say what they are (``inv_h_i``, ``dfdq_j``);
* in vector builds, (1/r) f'(r/h) as (1/h) (f'/q)(r/h) where f'/q is a polynomial
  (gradient_over_r: no division per pair);
* in 1D, write dx/r as the sign of dx and r as |dx| (no sqrt or division per pair);
* run a per-particle pass inside the loop of the pair pass before it (one loop less).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import replace

import sympy as sp

from lagrange2c import budget
from lagrange2c.ir.equations import Array, Assignment, Equations, Pass
from lagrange2c.ir.kinds import Side
from lagrange2c.ir.pairs import (
    RINV,
    SIGN_DX,
    KernelD2F,
    KernelDF,
    KernelDFQ,
    KernelF,
    R,
    particle,
    self_term,
    separation,
    swap_particles,
)
from lagrange2c.optimise.fold import fold_constants
from lagrange2c.optimise.gradient_over_r import gradient_over_r


def _side(sym: sp.Symbol) -> Side | None:
    name = sym.name
    return name[-1] if len(name) > 2 and name[-2] == "_" and name[-1] in "ij" else None


def is_i_only(expr: sp.Expr, locals_i: frozenset[sp.Symbol] = frozenset()) -> bool:
    """True if ``expr`` depends on particle i (or constants) only, not on the pair."""
    return all(_side(s) == "i" or s in locals_i for s in expr.free_symbols)


def _only(expr: sp.Expr, side: Side, unavailable: frozenset[sp.Symbol] = frozenset()) -> bool:
    syms = expr.free_symbols
    return bool(syms) and all(_side(s) == side for s in syms) and not syms & unavailable


def extract_side(
    expr: sp.Expr,
    side: Side,
    register: Callable[[sp.Expr], sp.Symbol],
    unavailable: frozenset[sp.Symbol] = frozenset(),
) -> sp.Expr:
    """Replace maximal subexpressions that depend on one particle only by symbols.

    ``register(subexpr) -> Symbol`` records each.  In a product the factors of
    that particle are grouped (``dL_drho_j * h_j**-3``) so they become one value.
    A subexpression holding one of ``unavailable`` stays where it is.
    """
    if expr.is_Atom:
        return expr

    def only(e: sp.Expr) -> bool:
        return _only(e, side, unavailable)

    if only(expr):
        return register(expr)
    if expr.is_Mul or expr.is_Add:
        mine = [a for a in expr.args if only(a)]
        rest = [extract_side(a, side, register, unavailable) for a in expr.args if not only(a)]
        if len(mine) > 1 or (mine and not mine[0].is_Atom):
            mine = [register(expr.func(*mine))]
        return expr.func(*(mine + rest))
    return expr.func(*[extract_side(a, side, register, unavailable) for a in expr.args])


def hoist_pair_factors(eqs: Equations) -> Equations:
    """Take per-particle work out of the pair loops.

    i-only pieces of a pair expression are computed once per particle i (before
    the neighbour loop); j-only pieces once per particle, in the preceding
    per-particle pass, into a work array read at j.
    """
    passes = list(eqs.passes)
    arrays = list(eqs.arrays)
    for k, ps in enumerate(passes):
        if not ps.sums:
            continue
        previous = next((m for m in range(k - 1, -1, -1) if passes[m].neighbours is None), None)
        pre_j: dict[sp.Expr, sp.Symbol] = {}
        # what a pair pass between that per-particle pass and this one assigns (a Balsara
        # factor from the gradient pass) is not known yet where the j factors are computed
        later = frozenset(
            swap_particles(a.target)
            for m in range((previous or 0) + 1, k)
            for a in passes[m].after + passes[m].before
        )

        def register_j(e: sp.Expr) -> sp.Symbol:
            if e not in pre_j:
                name = _array_name(e, "pair_factor", {a.name for a in arrays}, side="j")
                pre_j[e] = particle(name, "j")
                arrays.append(Array(name, "work", f"per-particle factor {e.xreplace(_to_i(e))}"))
            return pre_j[e]

        def hoist(p: Pass) -> Pass:  # each variant of the pass its own i-side values, the work arrays shared
            before = list(p.before)
            hoisted_i: dict[sp.Expr, sp.Symbol] = {}

            def register_i(e: sp.Expr) -> sp.Symbol:
                if e not in hoisted_i:
                    taken = {a.target.name[:-2] for a in before}
                    hoisted_i[e] = particle(_array_name(e, "factor", taken, side="i"), "i")
                    before.append(Assignment(hoisted_i[e], e))
                return hoisted_i[e]

            def lift(a: Assignment) -> Assignment:
                e = extract_side(a.expr, "i", register_i)
                return Assignment(
                    a.target, e if previous is None else extract_side(e, "j", register_j, later)
                )

            sums, sums_j = tuple(map(lift, p.sums)), tuple(map(lift, p.sums_j))
            # an i-side factor that a work array already holds (1/h_i, read at j) is
            # loaded from it: a load instead of a division per particle
            held = {e.xreplace(_to_i(e)): sym.xreplace(_to_i(sym)) for e, sym in pre_j.items()}
            before = [a for a in before if not (a.expr in held and held[a.expr] == a.target)]
            loaded = held.get(1 / H_I)
            inverse_h = next((a.target for a in before if a.expr == 1 / H_I), None)
            if inverse_h is None and any(loaded in a.expr.free_symbols for a in sums + sums_j):
                inverse_h = loaded
            if p.iterate:  # (its before lines run inside the h iteration, out of the after's scope)
                inverse_h = None
            return replace(
                p,
                before=tuple(before),
                sums=sums,
                sums_j=sums_j,
                after=tuple(multiply_by_inverse_h(p.after, inverse_h)),
            )

        passes[k] = hoist(ps)
        if ps.gather_variant is not None:
            passes[k] = replace(passes[k], gather_variant=hoist(ps.gather_variant))
        if pre_j and previous is not None:  # (register_j runs only with a previous pass)
            extra = tuple(
                Assignment(sym.xreplace(_to_i(sym)), e.xreplace(_to_i(e))) for e, sym in pre_j.items()
            )
            passes[previous] = replace(passes[previous], after=passes[previous].after + extra)
    for k, ps in enumerate(passes):  # per-particle passes: their own 1/h_i, if they compute it
        if not ps.sums:
            after = list(ps.after)
            first = next((m for m, a in enumerate(after) if a.expr == 1 / H_I), None)
            if first is not None:  # (its value first, then everything that divides by h_i)
                after = [after[first]] + after[:first] + after[first + 1 :]
                passes[k] = replace(ps, after=tuple(multiply_by_inverse_h(after)))
    return replace(eqs, passes=tuple(passes), arrays=tuple(arrays))


H_I = particle("h", "i")


def multiply_by_inverse_h(
    assignments: Iterable[Assignment], inverse: sp.Symbol | None = None
) -> list[Assignment]:
    """Per-particle results divided by powers of h_i multiply by powers of 1/h_i
    instead, once some value holds 1/h_i (``inverse``, or an assignment on the way):
    a division costs several times a multiplication's latency, and a 1D particle
    has only ~6 candidates to hide it behind."""
    out = []
    for a in assignments:
        e = a.expr
        if inverse is not None and e != 1 / H_I:
            e = e.replace(
                lambda x: x.is_Pow and x.base == H_I and x.exp.is_Integer and x.exp < 0,
                lambda x: inverse ** (-x.exp),
            )
        out.append(Assignment(a.target, e))
        if inverse is None and a.expr == 1 / H_I:
            inverse = a.target
    return out


def _to_i(expr: sp.Expr) -> dict[sp.Symbol, sp.Symbol]:
    return {s: sp.Symbol(s.name[:-1] + "i", **s.assumptions0) for s in expr.free_symbols if _side(s) == "j"}


def _array_name(expr: sp.Expr, stem: str, taken: set[str], side: Side) -> str:
    """inv_h for 1/h_j, else stem0, stem1 ... (names without the _i/_j suffix)."""
    if expr.is_Pow and expr.exp == -1 and expr.base.is_Symbol and _side(expr.base) == side:
        name = "inv_" + expr.base.name[:-2]
        if name not in taken:
            return name
    k = 0
    while f"{stem}{k}" in taken:
        k += 1
    return f"{stem}{k}"


def factor_sums(p: Pass) -> Pass:
    """Split each pair sum by its i-only multiplier into separate accumulators."""
    if not p.sums:
        return p
    new_sums: list[Assignment] = []
    replacements: dict[sp.Symbol, sp.Expr] = {}
    # identical sums (e.g. sum m_j f in rho and in drho/dh) are summed once
    by_expr: dict[sp.Expr, sp.Symbol] = {}

    def accumulator(name: str, expr: sp.Expr) -> sp.Symbol:
        if expr not in by_expr:
            by_expr[expr] = sp.Symbol(name, real=True)
            new_sums.append(Assignment(by_expr[expr], expr))
        return by_expr[expr]

    for acc in p.sums:
        groups: dict[sp.Expr, list[sp.Expr]] = {}
        for term in sp.Add.make_args(acc.expr):
            coeff, rest = sp.S.One, sp.S.One
            for f in sp.Mul.make_args(term):
                if is_i_only(f):
                    coeff *= f
                else:
                    rest *= f
            groups.setdefault(coeff, []).append(rest)
        total = sp.S.Zero
        for k, (coeff, rests) in enumerate(groups.items()):
            total += coeff * accumulator(f"{acc.target.name}_{k}", sp.Add(*rests))
        replacements[acc.target] = total
    after = tuple(Assignment(a.target, a.expr.xreplace(replacements)) for a in p.after)
    p = replace(p, sums=tuple(new_sums), after=after)
    if p.iterate:
        inside = tuple(Assignment(a.target, a.expr.xreplace(replacements)) for a in p.iterate.inside)
        p = replace(p, iterate=replace(p.iterate, inside=inside))
    return p


def _name_temporaries(
    pairs: Iterable[tuple[sp.Symbol, sp.Expr]], prefix: str, taken: set[str]
) -> tuple[list[tuple[sp.Symbol, sp.Expr]], dict[sp.Symbol, sp.Symbol]]:
    """Rename cse's x0, x1 ... to names that say what they are, where we can tell."""
    mapping: dict[sp.Symbol, sp.Symbol] = {}
    out: list[tuple[sp.Symbol, sp.Expr]] = []
    for sym, expr in pairs:
        expr = expr.xreplace(mapping)
        name = None
        if isinstance(expr, (KernelF, KernelDF, KernelD2F, KernelDFQ)):
            stem = {KernelF: "f", KernelDF: "dfdq", KernelD2F: "d2fdq2", KernelDFQ: "dfdq_q"}[type(expr)]
            sides = {side for s in expr.free_symbols if (side := _side(s)) is not None}
            name = stem + ("_" + sides.pop() if len(sides) == 1 else "")
        elif expr.is_Pow and expr.exp == -1 and expr.base.is_Symbol:
            name = "inv_" + expr.base.name
        elif expr.is_Pow and expr.base.is_Symbol and expr.exp.is_Integer:
            name = f"{expr.base.name}_pow{expr.exp}".replace("-", "m")
        elif (
            expr.is_Mul
            and len(expr.args) == 2
            and R in expr.args
            and any(a.is_Symbol and a.name.startswith("inv_h_") for a in expr.args)
        ):
            name = "q_" + [a for a in expr.args if a != R][0].name[-1]
        if name is None or name in taken:
            k = 0
            while f"{prefix}{k}" in taken:
                k += 1
            name = f"{prefix}{k}"
        taken.add(name)
        new = sp.Symbol(name, real=True)
        mapping[sym] = new
        out.append((new, expr))
    return out, mapping


def _cse(
    assignments: Sequence[Assignment], prefix: str, taken: set[str]
) -> tuple[list[Assignment], list[Assignment]]:
    if not assignments:
        return [], list(assignments)
    exprs = [a.expr for a in assignments]
    temps, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("_cse"), order="none")
    temps, mapping = _name_temporaries(temps, prefix, taken)
    reduced = [Assignment(a.target, e.xreplace(mapping)) for a, e in zip(assignments, reduced)]
    return [Assignment(s, e) for s, e in temps], reduced


def _dependency_order(assignments: Sequence[Assignment]) -> list[Assignment]:
    """Order assignments so each comes after the ones whose targets it uses."""
    pending, out = list(assignments), []
    done: set[sp.Symbol] = set()
    targets = {a.target for a in assignments}
    while pending:
        for k, a in enumerate(pending):
            if not (a.expr.free_symbols & targets) - done:
                out.append(pending.pop(k))
                done.add(a.target)
                break
        else:
            raise ValueError("cyclic pair assignments")
    return out


def share_fractional_powers(assignments: Sequence[Assignment]) -> list[Assignment]:
    """x**(2/5), x**(-3/5), x**(7/5) -> one pow(x, 2/5) times integer powers of x.

    Exponents with the same fractional part differ by integers, so one ``pow``
    serves them all (``pow`` costs tens of cycles, a multiplication one).
    """
    roots: dict[tuple[sp.Expr, sp.Expr], sp.Symbol] = {}
    out: list[Assignment] = []

    def root(base: sp.Expr, frac: sp.Expr) -> sp.Symbol:
        key = (base, frac)
        if key not in roots:
            name = (
                f"{base}_pow{frac.p}_{frac.q}".replace("-", "m")
                if frac.is_Rational
                else f"{base}_powx{sum(not f.is_Rational for _, f in roots)}"
            )
            roots[key] = sp.Symbol(name, positive=True)
        return roots[key]

    def visit(e: sp.Expr) -> sp.Expr:
        if e.is_Atom:
            return e
        args = [visit(a) for a in e.args]
        e = e.func(*args) if args != list(e.args) else e
        if (
            e.is_Pow and e.base.is_Symbol and e.exp.is_Rational and not e.exp.is_Integer and e.exp.q != 2
        ):  # sqrt is already cheap
            whole = sp.floor(e.exp)
            return root(e.base, e.exp - whole) * e.base**whole
        if e.is_Pow and e.base.is_Symbol and not e.exp.is_number:
            # a run-time exponent (gamma - 2, gamma): its integer offset split off, so that
            # rho**gamma and rho**(gamma - 2) share one pow (folded builds have none)
            whole = sp.floor(e.exp.as_coeff_Add()[0])
            return root(e.base, e.exp - whole) * e.base**whole
        return e

    rewritten = [Assignment(a.target, visit(a.expr)) for a in assignments]
    if not roots:
        return list(assignments)
    pending = {(b, f): sym for (b, f), sym in roots.items()}
    for a in rewritten:  # each root just before its first use (its base is known by then)
        for key, sym in list(pending.items()):
            if sym in a.expr.free_symbols:
                out.append(Assignment(sym, sp.Pow(key[0], key[1])))
                del pending[key]
        out.append(a)
    return out


def optimise_pass(p: Pass) -> Pass:
    if p.gather_variant is not None:
        p = replace(p, gather_variant=optimise_pass(p.gather_variant))
    accumulators = {a.target for a in p.sums}
    p = replace(
        p,
        after=tuple(
            share_fractional_powers(
                [
                    Assignment(
                        a.target, sp.expand_mul(a.expr) if a.expr.free_symbols & accumulators else a.expr
                    )
                    for a in p.after
                ]
            )
        ),
    )
    # names already used in this pass: cse temporaries must not shadow them
    taken = {
        a.target.name for a in p.before + p.pair + p.sums + p.after + (p.iterate.inside if p.iterate else ())
    }
    if p.iterate:
        inside_t, inside = _cse(list(p.iterate.inside), "t", taken)
        p = replace(p, iterate=replace(p.iterate, inside=tuple(inside_t + inside)))
    before_t, before = _cse(list(p.before), "t", taken)
    # (one cse over both particles' sums: a pair visited once shares its kernel values)
    pair_t, reduced = _cse(list(p.pair) + list(p.sums) + list(p.sums_j) + list(p.maxima), "t", taken)
    n_pair, n_sums, n_j = len(p.pair), len(p.sums), len(p.sums_j)
    pair_t = _dependency_order(pair_t + reduced[:n_pair])
    sums = reduced[n_pair : n_pair + n_sums]
    sums_j = reduced[n_pair + n_sums : n_pair + n_sums + n_j]
    maxima = reduced[n_pair + n_sums + n_j :]
    hoisted, pair = [], []
    hoisted_syms: set[sp.Symbol] = set()
    pair_syms: set[sp.Symbol] = set()
    for a in pair_t:  # (a pair temporary may be named like a load: dfdq_i = f'(r/h_i))
        if is_i_only(a.expr, frozenset(hoisted_syms)) and not a.expr.free_symbols & pair_syms:
            hoisted.append(a)
            hoisted_syms.add(a.target)
        else:
            pair.append(a)
            pair_syms.add(a.target)
    after_t, after = _cse(list(p.after), "t", taken)
    return replace(
        p,
        before=tuple(_dependency_order(before_t + before + hoisted)),
        pair=tuple(pair),
        sums=tuple(sums),
        sums_j=tuple(sums_j),
        maxima=tuple(maxima),
        after=tuple(_dependency_order(after_t + after)),
    )


def _fold(p: Pass) -> Pass:
    def fold(items: Iterable[Assignment]) -> tuple[Assignment, ...]:
        return tuple(Assignment(a.target, fold_constants(a.expr)) for a in items)

    p = replace(
        p,
        before=fold(p.before),
        pair=fold(p.pair),
        sums=fold(p.sums),
        maxima=fold(p.maxima),
        after=fold(p.after),
    )
    if p.iterate:
        p = replace(p, iterate=replace(p.iterate, inside=fold(p.iterate.inside)))
    return p


def visit_pairs_once(p: Pass) -> Pass:
    """pair_loop = "once": a pair pass adds each pair to both particles.

    What the pair (i, j) adds to j's accumulators is the sum with i and j
    exchanged (the separation changes sign, the distance does not).  A gather
    pass qualifies if every term carries a kernel of h_i (so it vanishes beyond
    i's support, and the pair loop can use the symmetric cutoff); its j = i term
    becomes the accumulator's starting value.  Passes that take maxima or iterate
    keep the gather loop.  Runs before hoisting, on sums of plain loads.
    """
    if p.iterate or p.maxima or not p.sums or p.neighbours not in ("gather", "symmetric"):
        return p
    pair = {a.target: a.expr for a in p.pair}

    def inline(e: sp.Expr) -> sp.Expr:  # pair temporaries are written for (i, j): expand them before the swap
        while e.free_symbols & pair.keys():
            e = e.xreplace(pair)
        return e

    sums = [Assignment(a.target, inline(a.expr)) for a in p.sums]
    sums_self: tuple[Assignment, ...] = ()
    if p.neighbours == "gather":
        if not all(_has_own_kernel(t) for a in sums for t in sp.Add.make_args(sp.expand(a.expr))):
            return p
        sums_self = tuple(Assignment(a.target, sp.simplify(self_term(a.expr))) for a in sums)
        if any(a.expr.has(sp.zoo, sp.nan, sp.oo) for a in sums_self):
            return p
    flip = {separation(a): -separation(a) for a in "xyz"}
    sums_j = tuple(Assignment(a.target, swap_particles(a.expr).xreplace(flip)) for a in sums)
    return replace(
        p,
        neighbours="symmetric",
        skip_self=False,
        sums=tuple(sums),
        pair=(),
        sums_j=sums_j,
        sums_self=sums_self,
        gather_variant=p,
    )


def _has_own_kernel(term: sp.Expr) -> bool:
    h_i, h_j = particle("h", "i"), particle("h", "j")
    return any(
        h_i in f.args[0].free_symbols and h_j not in f.args[0].free_symbols
        for f in term.atoms(KernelF, KernelDF, KernelD2F)
    )


def sign_of_separation(p: Pass) -> Pass:
    """1D: the unit separation dx/r is sign(dx), which the C computes without a
    sqrt or a division (codegen prints r as fabs(dx)); 0 at r = 0, as dx*rinv is."""
    if p.gather_variant is not None:
        p = replace(p, gather_variant=sign_of_separation(p.gather_variant))
    unit = separation("x") * RINV

    def sub(items: Iterable[Assignment]) -> tuple[Assignment, ...]:
        return tuple(Assignment(a.target, a.expr.subs(unit, SIGN_DX)) for a in items)

    return replace(p, pair=sub(p.pair), sums=sub(p.sums), sums_j=sub(p.sums_j), maxima=sub(p.maxima))


def pair_reads(ps: Pass) -> set[str]:
    """Names of the arrays a pass's pair loop reads at j (positions and h always)."""
    used = set()
    for a in ps.pair + ps.sums + ps.sums_j + ps.maxima:
        used |= a.expr.free_symbols
    return {s.name[:-2] for s in used if _side(s) == "j"} | {"h", "x", "y", "z"}


def fuse_particle_passes(eqs: Equations) -> Equations:
    """Mark each per-particle pass that can run inside the pair pass before it.

    Allowed when that pass's pair loop reads at j none of the arrays the
    per-particle pass writes: it reads only particle i, which the pair pass has
    finished by then.  (Whether the fused part runs is a run-time flag of the C:
    the two may belong to different stages, called separately by a host.)
    """
    arrays = {a.name for a in eqs.arrays}
    passes = list(eqs.passes)
    for k in range(1, len(passes)):
        outer, ps = passes[k - 1], passes[k]
        if ps.neighbours is not None or ps.iterate or outer.neighbours in (None, "all"):
            continue
        written = {
            a.target.name[:-2] for a in ps.after if _side(a.target) == "i" and a.target.name[:-2] in arrays
        }
        if not written & pair_reads(outer.gather_variant or outer):
            passes[k] = replace(ps, fused_into=outer.name)
    return replace(eqs, passes=tuple(passes))


def optimise(eqs: Equations) -> Equations:
    """All the steps above, within a time budget (:mod:`budget`) naming the spec."""
    stage, file = "common-subexpression elimination", dict(eqs.info).get("spec")
    with budget.budget(stage, file=file):
        try:
            return _optimise(eqs)
        except budget.SYMPY_FAILURES as e:
            raise budget.sympy_failure(stage, e, file=file) from None


def _optimise(eqs: Equations) -> Equations:
    eqs = gradient_over_r(eqs)  # (first: its 1/h is then factored out of the sums as i's or j's)
    eqs = replace(eqs, passes=tuple(_fold(factor_sums(p)) for p in eqs.passes))
    if eqs.pair_loop == "once":
        eqs = replace(eqs, passes=tuple(visit_pairs_once(p) for p in eqs.passes))
    if eqs.dimension == 1:
        eqs = replace(eqs, passes=tuple(sign_of_separation(p) for p in eqs.passes))
    eqs = hoist_pair_factors(eqs)
    budget.check()
    eqs = replace(eqs, passes=tuple(optimise_pass(p) for p in eqs.passes))
    return fuse_particle_passes(eqs)
