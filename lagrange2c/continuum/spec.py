"""Load a continuum spec: fields besides the particles (seed section 5).

A continuum spec declares Eulerian fields and a Lagrangian density written in
them, their derivatives, the particle interpolant ``rho`` (seed eq. 16) and,
optionally, an explicit sum over the particles (1D)::

    name = "beyond_monaghan"
    dimension = 1
    [parameters]                 # optional, as in a particle spec
    [continuum]
    fields = ["v", "lamda"]      # SymPy spells lambda 'lamda' (and prints it as one)
    lagrangian_density = "-epsilon(rho)*rho + lamda*rho*diff(v, x) + rho*v**2/2
                          + lamda/h*sum_particles((v - rdot)*Wprime((x - r)/h)*nu)"
    [continuum.definitions]      # optional, name = formula, each may use the earlier ones

Names: the coordinates (x; y, z in 2D/3D) and t, the smoothing length h, rho,
the fields, parameters and definitions, pi and E.  Functions: those of every
formula (sqrt, exp, ...), ``diff(expr, var, ...)`` with var a coordinate or t,
``epsilon(rho)`` (an unspecified internal energy per mass) and
``sum_particles(f)``: sum_i f with r, rdot, nu the position, velocity and mass
of particle i, and W(q), Wprime(q) the kernel shape and its derivative at
q = (x - r)/h.  The sum must be linear in nu and in W, Wprime (so that it is a
combination of rho, rho_x and rho_t, eqs. 16, 17 and 19).

The formulas go through the whitelist parser (exprparse); nothing is evaluated.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import sympy as sp

from lagrange2c.errors import NotSupportedError, SpecError
from lagrange2c.front.exprparse import parse_expression
from lagrange2c.front.spec import (
    _kind,
    _Loader,
    check_expanded_size,
    name_and_dimension,
    parameters_of,
    read_toml,
)

# ---------------------------------------------------------------------------------------
# the symbols of a continuum density
AXES = sp.symbols("x y z", real=True)
T = sp.Symbol("t", real=True)
H = sp.Symbol("h", positive=True)
EPS = sp.Function("epsilon")  # specific internal energy eps(rho), unspecified
W = sp.Function("W")  # kernel shape W(q), seed notation W((x - r)/h)
WPRIME = sp.Function("Wprime")  # W'(q)
SUM = sp.Function("sum_particles")  # unevaluated sum_i f_i, realised by field_variation
R_I, RDOT_I = sp.symbols("r rdot", real=True)  # per-particle names inside sum_particles
NU_I = sp.Symbol("nu", positive=True)
PER_PARTICLE = (R_I, RDOT_I, NU_I)
KERNEL_FUNCTIONS = (W, WPRIME)


def variables(dimension):
    """(x, ..., t): what every field and rho depend on."""
    return AXES[:dimension] + (T,)


def rho_field(dimension):
    """rho(x, ..., t) as the density writes it: the interpolant, not a varied field."""
    return sp.Function("rho")(*variables(dimension))


_KEYS = ("name", "dimension", "parameters", "continuum")
_CONTINUUM_KEYS = ("fields", "lagrangian_density", "definitions")
_FUNCTION_NAMES = ("diff", "epsilon", "sum_particles", "W", "Wprime")


@dataclass(frozen=True)
class ContinuumSpec:
    """A validated continuum spec; ``density`` uses field functions F(x, ..., t),
    ``rho_field``, EPS and unevaluated SUM(f) sums, definitions substituted."""

    name: str
    dimension: int
    fields: tuple[str, ...]
    density: sp.Expr
    density_text: str
    parameters: tuple[tuple[str, sp.Rational], ...]
    definitions: tuple[tuple[str, sp.Expr], ...]
    source: str

    @property
    def variables(self):
        return variables(self.dimension)

    def field(self, name):
        return sp.Function(name)(*self.variables)

    @property
    def field_functions(self):
        return tuple(self.field(f) for f in self.fields)

    @property
    def rho(self):
        return rho_field(self.dimension)


def has_continuum_section(path):
    """True if the TOML file at ``path`` has a [continuum] table (unreadable: False)."""
    try:
        with open(path, encoding="utf-8") as fh:
            return "continuum" in read_toml(fh.read(), str(path))
    except (OSError, UnicodeDecodeError, SpecError):
        return False


def load_continuum_spec(path):
    source = os.fspath(path) if isinstance(path, os.PathLike) else str(path)
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except (OSError, ValueError) as e:
        raise SpecError(f"cannot read spec: {getattr(e, 'strerror', None) or e}",
                        file=source) from None
    return loads_continuum_spec(text, source)


def loads_continuum_spec(text, source="<string>"):
    ld = _Loader(source)
    doc = read_toml(text, source)
    ld.check_keys(doc, None, allowed=_KEYS)
    name, dimension = name_and_dimension(ld, doc)
    cont = ld.table(doc, "continuum", required=True)
    ld.check_keys(cont, "continuum", allowed=_CONTINUUM_KEYS)
    xs = variables(dimension)
    reserved = {str(a) for a in AXES} | {"t", "h", "rho", "pi", "E"} | {
        str(s) for s in PER_PARTICLE}
    rules = dict(reserved=reserved, functions=_FUNCTION_NAMES)
    taken = {}
    parameters = parameters_of(ld, doc, taken, **rules)

    key = "[continuum] fields"
    fields = cont.get("fields")
    if fields is None:
        raise ld.error("missing: declare the fields to vary, e.g. fields = [\"v\", \"lamda\"]",
                       key=key)
    if not isinstance(fields, list) or not all(isinstance(f, str) for f in fields):
        raise ld.error(f"must be an array of names, got {_kind(fields)}", key=key)
    if not fields:
        raise ld.error("declare at least one field to vary", key=key)
    for f in fields:
        ld.user_name(f, key, taken, **rules)
        taken[f] = key

    names = {str(a): a for a in xs[:-1]} | {"t": T, "h": H, "rho": rho_field(dimension),
                                             "pi": sp.pi, "E": sp.E}
    names |= {str(s): s for s in PER_PARTICLE}
    names |= {p: sp.Symbol(p, real=True) for p, _ in parameters}
    names |= {f: sp.Function(f)(*xs) for f in fields}
    hints = {str(a): f"(a {dimension}D spec has only {', '.join(map(str, xs))})"
             for a in AXES[dimension:]}
    hints["lambda"] = "(write lamda: lambda is a Python keyword)"

    def parse(text_, key_):
        if not isinstance(text_, str):
            raise ld.error(f"must be a formula in a string, got {_kind(text_)}", key=key_)
        return parse_expression(text_, names, file=source, key=key_, hints=hints,
                                functions=_functions(xs))

    defs_t = cont.get("definitions", {})
    if not isinstance(defs_t, dict):
        raise ld.error(f"must be a table, got {_kind(defs_t)}", key="[continuum.definitions]")
    definitions = []
    for dname, formula in defs_t.items():
        dkey = f"[continuum.definitions] {dname}"
        ld.user_name(dname, dkey, taken, **rules)
        value = parse(formula, dkey)
        check_expanded_size(ld, value, dkey)  # substituted already: its tree is the expansion
        _check_particle_names(ld, value, dkey, formula)
        definitions.append((dname, value))
        names[dname] = value  # definitions are substituted: the variation sees through them
        taken[dname] = "[continuum.definitions]"

    key = "[continuum] lagrangian_density"
    if "lagrangian_density" not in cont:
        raise ld.error("missing", key=key)
    text_ = cont["lagrangian_density"]
    density = parse(text_, key)
    _check_particle_names(ld, density, key, text_)
    for s in density.atoms(SUM):
        _check_sum(ld, s, dimension, key)
    unused = [f for f in fields if not density.has(names[f])]
    if unused:
        raise ld.error(f"field '{unused[0]}' does not appear in the density "
                       f"{_short(text_)}", key=key)
    return ContinuumSpec(name=name, dimension=dimension, fields=tuple(fields), density=density,
                         density_text=" ".join(text_.split()), parameters=tuple(parameters),
                         definitions=tuple(definitions), source=source)


def _short(text):
    flat = " ".join(str(text).split())
    return repr(flat if len(flat) <= 90 else flat[:87] + "...")


def _functions(xs):
    """diff, epsilon, sum_particles, W, Wprime for exprparse (built from parsed args)."""
    allowed = ", ".join(map(str, xs))

    def diff(args, fail):
        expr, wrt = args[0], args[1:]
        if expr.has(SUM):
            raise fail(f"diff({sp.sstr(expr)}, ...): a sum_particles(...) cannot be "
                       "differentiated; differentiate inside the sum")
        for var in wrt:
            if var not in xs:
                raise fail(f"diff({sp.sstr(expr)}, {sp.sstr(var)}): '{sp.sstr(var)}' is not a "
                           f"variable; differentiate with respect to {allowed}")
        return sp.diff(expr, *wrt)

    def one(f):
        return lambda args, fail: f(*args)

    def sum_particles(args, fail):
        (inner,) = args
        if inner.has(SUM):
            raise fail("sum_particles(...) cannot be nested")
        return SUM(inner)

    return {"diff": (diff, None), "epsilon": (one(EPS), 1), "sum_particles": (sum_particles, 1),
            "W": (one(W), 1), "Wprime": (one(WPRIME), 1)}


def _outside_sums(expr):
    return expr.xreplace({s: sp.Integer(0) for s in expr.atoms(SUM)})


def _check_particle_names(ld, expr, key, text):
    """r, rdot, nu, W and Wprime belong to one particle: only inside sum_particles."""
    outside = _outside_sums(expr)
    for s in PER_PARTICLE:
        if s in outside.free_symbols:
            raise ld.error(f"'{s}' (a particle's {_MEANING[s]}) is used outside "
                           f"sum_particles(...) in {_short(text)}", key=key)
    for f in KERNEL_FUNCTIONS:
        if outside.atoms(f):
            raise ld.error(f"'{f.__name__}' is used outside sum_particles(...) in "
                           f"{_short(text)}", key=key)


_MEANING = {R_I: "position", RDOT_I: "velocity", NU_I: "mass"}


def _check_sum(ld, s, dimension, key):
    """The sum must be a combination of rho, rho_x and rho_t (see sum_coefficients)."""
    where = f"sum_particles({sp.sstr(s.args[0])})"
    if dimension != 1:
        raise NotSupportedError(f"{where}: sums over particles are implemented in 1D only; "
                                "write the coupling with diff(rho, t), diff(rho, x) ...",
                                file=ld.source, key=key)
    try:
        sum_coefficients(s.args[0], AXES[0])
    except ValueError as e:
        raise ld.error(f"{where}: {e}", key=key) from None


def sum_coefficients(f, x):
    """f = nu (a0 W(q) + (a1 + b1 rdot) Wprime(q)), q = (x - r)/h -> (a0, a1, b1).

    With eqs. 16, 17 and 19 the sum over the particles is then
    a0 rho + h a1 rho_x - h b1 rho_t.  ValueError says why f has another form.
    """
    q = (x - R_I) / H
    w0, w1 = sp.Dummy("W"), sp.Dummy("Wp")
    for k in f.atoms(W, WPRIME):
        if sp.simplify(k.args[0] - q) != 0:
            raise ValueError(f"the kernel argument must be (x - r)/h, got {sp.sstr(k.args[0])}")
    g = sp.expand(f.replace(lambda e: isinstance(e, W), lambda e: w0)
                  .replace(lambda e: isinstance(e, WPRIME), lambda e: w1))
    if R_I in g.free_symbols:
        raise ValueError("r may appear only in the kernel argument (x - r)/h")
    c0, c1 = sp.diff(g, w0), sp.diff(g, w1)
    if sp.expand(g - c0 * w0 - c1 * w1) != 0 or {w0, w1} & (c0.free_symbols | c1.free_symbols):
        raise ValueError("the summand must be linear in W(...) and Wprime(...)")
    a0, c1 = sp.cancel(c0 / NU_I), sp.cancel(c1 / NU_I)
    b1 = sp.diff(c1, RDOT_I)
    a1 = sp.expand(c1 - b1 * RDOT_I)
    if NU_I in (a0.free_symbols | c1.free_symbols):  # also catches a term without nu
        raise ValueError("the summand must be proportional to nu (each particle's mass)")
    if RDOT_I in (a0.free_symbols | b1.free_symbols | a1.free_symbols):
        raise ValueError("rdot may multiply only Wprime(...), once (eq. 19)")
    return a0, a1, b1
