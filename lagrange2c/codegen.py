"""Stage 4: print the optimised passes as C, with Jinja2 for the loop skeleton only.

Expressions go through :class:`~lagrange2c.printer.SPHCodePrinter`; the templates
in the top-level ``templates/`` (package data ``lagrange2c.templates``) hold the
signatures, loops and the cell-linked list.  Only what a model uses is emitted:
arrays, kernel derivatives and loads are collected from the expressions.
"""

from __future__ import annotations

import importlib.resources
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import jinja2
import sympy as sp

from . import __version__
from . import symbols as S
from .equations import Equations, Pass
from .printer import SPHCodePrinter, fold_constants, power_bases_to_temporaries
from .recipe import KernelD2F, KernelDF, KernelF, R, RINV
from .symbols import Q

#: (code, label, message) of every return code of the generated functions.
ERRORS = (
    (0, "OK", "success"),
    (1, "ERR_NULL", "a required pointer argument is NULL"),
    (2, "ERR_NOMEM", "out of memory"),
    (3, "ERR_NONFINITE_INPUT", "an input value is not finite (NaN or infinity)"),
    (4, "ERR_BAD_MASS", "a particle mass is not positive"),
    (5, "ERR_BAD_SMOOTHING_LENGTH", "a smoothing length is not positive"),
    (6, "ERR_NONFINITE_RESULT", "a result is not finite (NaN or infinity)"),
    (7, "ERR_BOX_TOO_SMALL", "a periodic box side is shorter than twice the kernel reach"),
    (8, "ERR_H_NOT_CONVERGED", "the smoothing-length iteration did not converge"),
    (9, "ERR_TIMESTEP_COLLAPSE", "the time step collapsed below dt_min"),
    (10, "ERR_BAD_NEIGHBOURS", "the neighbour lists are malformed (offsets or indices)"),
)


@dataclass(frozen=True)
class EmittedSource:
    name: str
    header: str  # NAME.h
    source: str  # NAME.c
    cdef: str  # the declarations of NAME.h, for cffi

    def files(self):
        return {f"{self.name}.h": self.header, f"{self.name}.c": self.source}


def _templates_dir():
    try:
        root = importlib.resources.files("lagrange2c.templates")
        if root.joinpath("model.c.j2").is_file():
            return Path(str(root))
    except ModuleNotFoundError:
        pass
    return Path(__file__).resolve().parent.parent / "templates"


@lru_cache(maxsize=1)
def environment():
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(_templates_dir())),
                             undefined=jinja2.StrictUndefined, trim_blocks=True,
                             lstrip_blocks=True, keep_trailing_newline=True,
                             autoescape=False)
    env.filters["add_prefix"] = lambda s, prefix: f"{prefix}{s}"
    env.filters["add_suffix"] = lambda s, suffix: f"{s}{suffix}"
    return env


def _c_double(value):
    text = repr(float(value))
    return text if any(ch in text for ch in ".en") else text + ".0"


class _PassPrinter:
    """Turns one Pass into the lines the template places."""

    def __init__(self, eqs: Equations, printer: SPHCodePrinter):
        self.eqs = eqs
        self.printer = printer
        self.arrays = {a.name: a for a in eqs.arrays}

    def expr(self, e):
        return self.printer.doprint(fold_constants(e))

    def array_of(self, sym):
        name = sym.name
        if len(name) > 2 and name[-2] == "_" and name[-1] in "ij" and name[:-2] in self.arrays:
            return self.arrays[name[:-2]], name[-1]
        return None, None

    def access(self, array, index):
        holder = "ctx" if array.role == "work" else "p"
        return f"{holder}->{array.name}[{index}]"

    def loads(self, used, side, defined):
        lines = []
        for sym in sorted(used, key=lambda s: s.name):
            array, s = self.array_of(sym)
            if array is not None and s == side and sym not in defined:
                lines.append(f"const double {sym.name} = {self.access(array, side)};")
        return lines

    def __call__(self, ps: Pass):
        axes = S.axes(self.eqs.dimension)
        inside = ps.iterate.inside if ps.iterate else ()
        used = set()
        for a in ps.before + ps.pair + ps.sums + ps.maxima + ps.after + inside:
            used |= a.expr.free_symbols
        defined = {a.target for a in ps.before + ps.pair + ps.after + inside}
        if ps.iterate:
            defined.add(ps.iterate.unknown)
        if ps.neighbours:
            used |= {sp.Symbol(f"{a}_i", real=True) for a in axes}
        if ps.neighbours in ("gather", "symmetric"):
            used.add(sp.Symbol("h_i", positive=True))
        support = f"{self.eqs.name.upper()}_KERNEL_SUPPORT"
        ctx = dict(name=ps.name, doc=ps.doc, neighbours=ps.neighbours, skip_self=ps.skip_self)
        ctx["loads_i"] = self.loads(used, "i", defined)
        ctx["before"] = [f"const double {a.target.name} = {self.expr(a.expr)};" for a in ps.before]
        ctx["accumulators"] = [a.target.name for a in ps.sums + ps.maxima]
        ctx["cutoff"], ctx["cutoff2"], ctx["radius"] = [], None, None
        pair = []
        if ps.neighbours:
            if ps.neighbours == "gather":
                ctx["before"].append(f"const double radius_i = {support} * h_i;")
                ctx["radius"], ctx["cutoff2"] = "radius_i", "radius_i * radius_i"
            elif ps.neighbours == "symmetric":
                ctx["radius"] = "c->reach"
                # (a ternary, not fmax: fmax is a libm call in the innermost loop)
                ctx["cutoff"] = ["const double h_j_cut = p->h[j];",
                                 f"const double reach_ij = {support} * (h_i > h_j_cut ? h_i : h_j_cut);"]
                ctx["cutoff2"] = "reach_ij * reach_ij"
            elif ps.neighbours == "radius":
                ctx["radius"] = _c_double(ps.cutoff)
                ctx["cutoff2"] = _c_double(ps.cutoff**2)
            if R in used or any(R in a.expr.free_symbols for a in ps.pair):
                pair.append("const double r = sqrt(r2);")
            if RINV in used:
                pair.append("const double rinv = r > 0.0 ? 1.0 / r : 0.0;"
                            if R in used else "const double rinv = r2 > 0.0 ? 1.0 / sqrt(r2) : 0.0;")
            pair += self.loads(used, "j", defined)
            pair += [f"const double {a.target.name} = {self.expr(a.expr)};" for a in ps.pair]
            pair += [f"{a.target.name} += {self.expr(a.expr)};" for a in ps.sums]
            for a in ps.maxima:
                pair += [f"const double {a.target.name}_pair = {self.expr(a.expr)};",
                         f"if ({a.target.name}_pair > {a.target.name}) {a.target.name} = "
                         f"{a.target.name}_pair;"]
        ctx["pair"] = pair
        if ps.iterate:
            it = ps.iterate
            array, _ = self.array_of(it.unknown)
            ctx["iterate"] = dict(
                unknown=it.unknown.name, array=array.name, residual=it.residual.name,
                slope=it.slope.name, max_iterations=it.max_iterations,
                declared=[a.target.name for a in inside],
                inside=[f"{a.target.name} = {self.expr(a.expr)};" for a in inside],
                stores=[f"{self.access(arr, 'i')} = {a.target.name};" for a in inside
                        for arr, side in [self.array_of(a.target)] if arr is not None])
        else:
            ctx["iterate"] = None
        after = []
        for a in ps.after:
            after.append(f"const double {a.target.name} = {self.expr(a.expr)};")
            array, side = self.array_of(a.target)
            if array is not None and side == "i":
                after.append(f"{self.access(array, 'i')} = {a.target.name};")
        ctx["after"] = after
        return ctx


def _kernel_functions(eqs: Equations, printer: SPHCodePrinter):
    used = set()
    for ps in eqs.passes:
        for a in ps.before + ps.pair + ps.sums + ps.after + (ps.iterate.inside if ps.iterate else ()):
            used |= {type(f) for f in a.expr.atoms(KernelF, KernelDF, KernelD2F)}
    out = []
    for cls, suffix, order in ((KernelF, "f", 0), (KernelDF, "dfdq", 1), (KernelD2F, "d2fdq2", 2)):
        if cls not in used:
            continue
        pieces = []
        for expr, bound in eqs.kernel_pieces:
            # Factored forms as written ((2 - q)**3, not its expansion): an expanded
            # polynomial loses all its digits near the support edge, where f -> 0.
            names = sp.numbered_symbols("s")
            e = sp.diff(expr, Q, order)
            if e.is_polynomial(Q):  # a product of factors is cheaper and as accurate near q -> support
                factored = sp.factor(e)
                e = factored if sp.count_ops(factored) < sp.count_ops(e) else e
            temps, (body,) = sp.cse(fold_constants(e), symbols=names)
            bases, (body,) = power_bases_to_temporaries([body], names)
            temps += bases
            lines = [f"const double {t} = {printer.doprint(e)};" for t, e in temps]
            pieces.append((_c_double(bound), lines, printer.doprint(body)))
        out.append(dict(suffix=suffix, pieces=pieces))
    return out


def _tolerance(eqs):
    for ps in eqs.passes:
        if ps.iterate:
            return float(ps.iterate.tolerance)
    return 0.0


def _density_outputs(eqs):
    """Arrays the first (density) pass writes: what the force stage reads back."""
    first = eqs.passes[0]
    targets = [a.target for a in first.after + (first.iterate.inside if first.iterate else ())]
    names = {a.name for a in eqs.arrays}
    return sorted({t.name[:-2] for t in targets if t.name.endswith("_i") and t.name[:-2] in names})


def _simulation_context(eqs):
    sim = eqs.simulation
    if sim is None:
        return dict(simulation=False, walls=False, dissipation=False, evolved=[],
                    evolved_inputs=[])
    names = {a.name for a in eqs.arrays}
    evolved = [(f, f"d{f}_dt") for f in ([sim.heat_field] if sim.heat_field else [])]
    if "alpha" in names:
        evolved.append(("alpha", "dalpha_dt"))
    inputs = [f for f, _ in evolved if eqs.array(f).role == "input"]
    return dict(simulation=True, walls=sim.walls, dissipation=sim.dissipation is not None,
                evolved=evolved, evolved_inputs=inputs)


def render_context(eqs: Equations):
    printer = SPHCodePrinter(eqs.name)
    d = eqs.dimension
    info = dict(eqs.info)
    periodic_axes = [a for a, p in zip(S.axes(d), eqs.periodic) if p]
    boundaries = ("open" if not periodic_axes else
                  f"periodic in {', '.join(periodic_axes)}, box lower {list(eqs.box_lower)} "
                  f"size {list(eqs.box_size)}")
    return dict(
        name=eqs.name, NAME=eqs.name.upper(), version=__version__, dimension=d,
        axes=S.axes(d), spec=info.get("spec", "<unknown>"),
        spec_sha256=info.get("spec_sha256", "")[:16] or "n/a", kernel=info.get("kernel", ""),
        boundaries=boundaries, errors=ERRORS, arrays=eqs.arrays,
        work_arrays=eqs.arrays_with_role("work"), adaptive=eqs.adaptive,
        h_tolerance=repr(_tolerance(eqs)),
        support=_c_double(eqs.kernel_support),
        periodic=[1 if p else 0 for p in eqs.periodic],
        box_lower=[_c_double(v) for v in (eqs.box_lower or (0.0,) * d)],
        box_size=[_c_double(v) for v in (eqs.box_size or (0.0,) * d)],
        kernel_functions=_kernel_functions(eqs, printer),
        **_simulation_context(eqs),
        density_outputs=_density_outputs(eqs),
        passes=[_PassPrinter(eqs, printer)(ps) for ps in eqs.passes])


def emit(eqs: Equations) -> EmittedSource:
    env = environment()
    ctx = render_context(eqs)
    return EmittedSource(name=eqs.name,
                         header=env.get_template("model.h.j2").render(ctx),
                         source=env.get_template("model.c.j2").render(ctx),
                         cdef=env.get_template("api.h.j2").render(ctx))
