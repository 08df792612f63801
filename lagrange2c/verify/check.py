"""Cross-checks of the compiled C against SymPy.

``sympy_reference`` evaluates the *derived, un-optimised* passes with mpmath
(30 digits) over all pairs, brute force, without the cell list: it checks CSE,
hoisting, printing, the templates and the neighbour search.  The derivation
itself is checked against :mod:`lagrange2c.verify.reference`, which differentiates the
fully written-out N-particle Lagrangian.
"""

from __future__ import annotations

from dataclasses import dataclass

import mpmath
import numpy as np
import sympy as sp

from lagrange2c.errors import EvaluationError
from lagrange2c.front.kernels import pieces
from lagrange2c.ir import symbols as S
from lagrange2c.ir.pairs import RINV, KernelD2F, KernelDF, KernelF, R, separation
from lagrange2c.ir.symbols import Q

DIGITS = 30
H_TOLERANCE = 1e-14  # adaptive h: converge the C's solve as far as doubles allow for the check


def random_state(spec, n, seed=0, spread=0.2):
    """Jittered particles in the unit box with unequal masses, h and velocities."""
    rng = np.random.default_rng(seed)
    d = spec.dimension
    side = int(np.ceil(n ** (1 / d)))
    grid = np.stack(np.meshgrid(*[np.arange(side)] * d, indexing="ij"), -1).reshape(-1, d)
    grid = grid[rng.permutation(len(grid))[:n]]
    dx = 1.0 / side
    x = (grid + 0.5 + rng.uniform(-spread, spread, (n, d))) * dx
    if spec.box is not None:
        x = np.asarray(spec.box.lower) + x * np.asarray(spec.box.size)
        dx *= min(spec.box.size)
    v = rng.normal(size=(n, d))
    m = rng.uniform(0.5, 1.5, n) * dx**d
    h = rng.uniform(0.7, 1.4, n) * 1.3 * dx * 2 / float(spec.kernel.support)
    if spec.box is not None:  # minimum image needs the kernel reach below half the box
        cap = 0.45 * min(spec.box.size) / float(spec.kernel.support)
        h = np.minimum(h, cap * rng.uniform(0.7, 1.0, n))
    fields = {f: rng.uniform(0.5, 1.5, n) for f in spec.fields}
    return dict(x=x, v=v, m=m, h=h, fields=fields)


def _kernel_functions(kernel):
    """mpmath implementations of f, f', f'' (zero beyond the support)."""
    out = {}
    for cls, order in ((KernelF, 0), (KernelDF, 1), (KernelD2F, 2)):
        parts = [(sp.lambdify(Q, sp.diff(e, Q, order), "mpmath"), b) for e, b in pieces(kernel)]
        bounds = [mpmath.mpf(sp.Float(b, DIGITS)) for _, b in parts]

        def f(q, parts=parts, bounds=bounds):
            for (fn, _), b in zip(parts, bounds):
                if q < b:
                    return fn(q)
            return mpmath.mpf(0)
        out[cls.__name__] = f
    return out


@dataclass
class _Compiled:
    fn: object
    args: tuple


def _compile(expr, modules):
    args = tuple(sorted(expr.free_symbols, key=lambda s: s.name))
    return _Compiled(sp.lambdify(args, expr, modules=[modules, "mpmath"]), args)


def sympy_reference(derivation, state, parameters=None):
    """Every output array of the derived passes, evaluated in 30-digit arithmetic;
    ``parameters``: {name: value} of run-time parameters (default: the spec's), taken
    as the doubles the C holds."""
    eqs = derivation.equations
    spec = derivation.discrete.spec
    d = spec.dimension
    axes = S.axes(d)
    n = len(state["m"])
    mpmath.mp.dps = DIGITS
    funcs = _kernel_functions(spec.kernel)
    mp = np.vectorize(mpmath.mpf, otypes=[object])
    arrays = {}
    for k, a in enumerate(axes):
        arrays[a] = mp(state["x"][:, k])
        arrays["v" + a] = mp(state["v"][:, k])
    arrays["m"], arrays["h"] = mp(state["m"]), mp(state["h"])
    for f, vals in state.get("fields", {}).items():
        arrays[f] = mp(vals)
    box = spec.box

    values = {**dict(eqs.runtime_parameters), **(parameters or {})}
    held = {S.runtime_parameter(n).name: mpmath.mpf(float(values[n])) for n, _ in eqs.runtime_parameters}

    def env_of(idx, side):
        return {**held, **{f"{name}_{side}": vals[idx] for name, vals in arrays.items()}}

    for ps in eqs.passes:
        inside = ps.iterate.inside if ps.iterate else ()
        compiled = {id(a): _compile(a.expr, funcs)
                    for a in ps.before + ps.pair + ps.sums + ps.maxima + ps.after + inside}

        def run(items, env):
            for a in items:
                c = compiled[id(a)]
                env[a.target.name] = c.fn(*[env[s.name] for s in c.args])

        def neighbour_sums(i, env):
            for a in ps.sums + ps.maxima:
                env[a.target.name] = mpmath.mpf(0)
            for j in range(n):
                if ps.skip_self and j == i:
                    continue
                penv = dict(env)
                penv.update(env_of(j, "j"))
                r2 = mpmath.mpf(0)
                for k, a in enumerate(axes):
                    dxa = arrays[a][i] - arrays[a][j]
                    if box is not None and box.periodic[k]:
                        size = mpmath.mpf(box.size[k])
                        dxa -= size * mpmath.floor(dxa / size + mpmath.mpf(0.5))
                    penv[separation(a).name] = dxa
                    r2 += dxa * dxa
                r = mpmath.sqrt(r2)
                if ps.neighbours == "radius" and not r < mpmath.mpf(sp.Float(ps.cutoff, DIGITS)):
                    continue
                penv[R.name], penv[RINV.name] = r, (1 / r if r > 0 else mpmath.mpf(0))
                run(ps.pair, penv)
                for a in ps.sums:
                    c = compiled[id(a)]
                    env[a.target.name] += c.fn(*[penv[s.name] for s in c.args])
                for a in ps.maxima:
                    c = compiled[id(a)]
                    env[a.target.name] = max(env[a.target.name],
                                             c.fn(*[penv[s.name] for s in c.args]))

        targets = [a.target.name for a in ps.after + inside]
        results = {t[:-2]: [None] * n for t in targets
                   if t.endswith("_i") and t[:-2] in {a.name for a in eqs.arrays}}
        if ps.iterate:
            results[ps.iterate.unknown.name[:-2]] = [None] * n
        for i in range(n):
            env = env_of(i, "i")
            if ps.iterate:  # bracketed Newton to 30 digits, from the state's h
                it = ps.iterate
                lo, hi = mpmath.mpf(0), mpmath.inf
                for _ in range(200):
                    run(ps.before, env)
                    neighbour_sums(i, env)
                    run(inside, env)
                    h = env[it.unknown.name]
                    if env[it.residual.name] < 0:
                        lo = h
                    else:
                        hi = h
                    step = env[it.residual.name] / env[it.slope.name]
                    nxt = h - step
                    if not lo < nxt < hi:
                        nxt = (lo + hi) / 2 if hi < mpmath.inf else 2 * h
                    if abs(nxt - h) < mpmath.mpf(10) ** (-DIGITS + 3) * h:
                        break
                    env[it.unknown.name] = nxt
                else:
                    raise EvaluationError(f"reference h iteration did not converge at particle {i}")
            else:
                run(ps.before, env)
                if ps.neighbours:
                    neighbour_sums(i, env)
            run(ps.after, env)
            for name in results:
                results[name][i] = env[name + "_i"]
        for name, vals in results.items():
            arrays[name] = np.array(vals, dtype=object)
    return {a.name: np.array([float(v) for v in arrays[a.name]])
            for a in eqs.arrays_with_role("output") + eqs.arrays_with_role("inout")}


def relative_difference(computed, reference):
    """max |c - r| / max |r| per array (norm-wise, robust where r crosses zero)."""
    out = {}
    for name, ref in reference.items():
        scale = np.max(np.abs(ref))
        diff = np.max(np.abs(np.asarray(computed[name]) - ref))
        out[name] = float(diff / scale) if scale > 0 else float(diff)
    return out


def minimum_particles(spec):
    """Fewest particles for which h = eta (m/rho)^(1/d) has a solution at all.

    For large h every neighbour contributes ~ m sigma f(0)/h^d to rho while the
    constraint asks for m eta^d/h^d, so a root needs N sigma f(0) > eta^d.
    """
    if spec.smoothing.mode != "adaptive":
        return 1
    w0 = float(spec.kernel.sigma * pieces(spec.kernel)[0][0].subs(Q, 0))
    return int(np.ceil(float(spec.smoothing.eta) ** spec.dimension / w0)) + 2


def run_check(model, particles=40, seed=0, explicit_particles=5):
    """{comparison: largest relative difference} for the compiled C of ``model``."""
    from lagrange2c.run.runtime import particle_state
    from lagrange2c.verify.reference import explicit_equations

    spec = model.spec
    report = {}
    state = random_state(spec, particles, seed=seed)
    cols = particle_state(model.equations, state["x"], state["v"], state["m"], state["h"],
                          state["fields"])
    computed = model.compiled.evaluate_columns(cols, threads=1, h_tolerance=H_TOLERANCE)
    reference = sympy_reference(model.derivation, state, model.compiled.parameters)
    for name, value in relative_difference(computed, reference).items():
        report[f"C vs SymPy passes ({particles} particles): {name}"] = value
    if explicit_particles:
        explicit_particles = max(explicit_particles, minimum_particles(spec))
        small = random_state(spec, explicit_particles, seed=seed + 1, spread=0.3)
        out = model.evaluate(small["x"], small["v"], small["m"], small["h"], small["fields"],
                             h_tolerance=H_TOLERANCE)
        ref = explicit_equations(spec, small["x"], small["v"], small["m"], small["h"],
                                 small["fields"])
        for name, value in relative_difference(out, ref).items():
            report[f"C vs explicit {explicit_particles}-particle L: {name}"] = value
    return report
