"""Load and validate a TOML model spec into an :class:`ir.ModelSpec`.

The TOML layout is a contract shared with other tools (see examples/*.toml).
Validation is strict -- unknown keys are errors, so typos do not pass silently --
and every problem is a :class:`SpecError` naming the file and the key, e.g.
``model.toml: [parameters] gamma: must be a number, got a string``.
"""

import difflib
import functools
import hashlib
import math
import os
import re
import tomllib
from datetime import date, datetime, time

import sympy as sp

from lagrange2c.errors import NotSupportedError, SpecError
from lagrange2c.front.exprparse import FUNCTIONS, exact_number, parse_expression, substitute
from lagrange2c.front.kernels import make_kernel
from lagrange2c.ir import symbols
from lagrange2c.ir.kinds import PAIR_LOOPS, PRECISIONS, SMOOTHING_MODES, precision_refusal
from lagrange2c.ir.model import Box, ModelSpec, PairPotential, Smoothing

_KEYS = {
    None: ("name", "dimension", "lagrangian", "parameters", "kernel", "smoothing",
           "particles", "box", "pair_potentials", "codegen", "continuum", "outputs"),
    "codegen": ("pair_loop", "energy", "runtime_parameters", "vector", "precision"),
    "outputs": ("sensitivities",),
    "pair_potentials": ("name", "potential", "range"),
    "lagrangian": ("density", "definitions", "weight"),
    "kernel": ("name", "expression", "support"),
    "smoothing": ("mode", "eta", "tolerance"),
    "particles": ("fields",),
    "box": ("size", "lower", "periodic"),
}
_C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto "
    "if inline int long register restrict return short signed sizeof static struct switch "
    "typedef union unsigned void volatile while _Bool _Complex _Imaginary _Alignas _Alignof "
    "_Atomic _Generic _Noreturn _Static_assert _Thread_local".split())
_PY_KEYWORDS = frozenset(
    "False None True and as assert async await break class continue def del elif else except "
    "finally for from global if import in is lambda nonlocal not or pass raise return try "
    "while with yield".split())
# A definition with the earlier ones substituted, as a tree: more nodes or levels than
# this make the derivation (simplify, diff, CSE) run for minutes, so they are refused.
MAX_EXPANDED_NODES = 2000
MAX_EXPANDED_DEPTH = 40
_C_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_USER_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")


def load_spec(path):
    """Read and validate the spec file at ``path`` (source = the path as given)."""
    source = os.fspath(path) if isinstance(path, os.PathLike) else str(path)
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except (OSError, ValueError) as e:
        raise SpecError(f"cannot read spec: {getattr(e, 'strerror', None) or e}",
                        file=source) from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise SpecError(f"invalid TOML: not UTF-8 text ({e.reason} at byte {e.start})",
                        file=source) from None
    return _load(text, source, hashlib.sha256(data).hexdigest())


def loads_spec(text, source="<string>"):
    """Validate spec ``text``; ``source`` names it in errors and generated headers."""
    if not isinstance(text, str):
        raise SpecError(f"spec must be text, got {type(text).__name__}", file=source)
    data = text.encode("utf-8", "surrogatepass")
    return _load(text, source, hashlib.sha256(data).hexdigest())


def _kind(value):
    """'a string', 'an integer'... for messages."""
    for cls, word in ((bool, "a boolean"), (int, "an integer"), (float, "a float"),
                      (str, "a string"), (list, "an array"), (dict, "a table"),
                      ((datetime, date, time), "a date/time")):
        if isinstance(value, cls):
            return word
    return type(value).__name__


def _is_number(value):
    return isinstance(value, (int, float)) and not isinstance(value, bool)


class _Loader:
    def __init__(self, source):
        self.source = source

    def error(self, message, key=None):
        return SpecError(message, file=self.source, key=key)

    def table(self, doc, name, required=False):
        """Sub-table ``name`` of the document, checked for unknown keys."""
        if name not in doc:
            if required:
                raise self.error(f"missing table [{name}]")
            return {}
        t = doc[name]
        if not isinstance(t, dict):
            raise self.error(f"must be a table, got {_kind(t)}", key=name)
        if name in _KEYS:  # [parameters] holds the user's own names
            self.check_keys(t, name)
        return t

    def check_keys(self, t, name, allowed=None):
        allowed = _KEYS[name] if allowed is None else allowed
        for k in t:
            if k not in allowed:
                where = f"in [{name}]" if name else "at top level"
                close = difflib.get_close_matches(k, allowed, n=1)
                hint = f" (did you mean '{close[0]}'?)" if close else ""
                raise self.error(f"unknown key '{k}' {where}{hint}")

    def number(self, value, key, *, positive=False):
        if not _is_number(value):
            raise self.error(f"must be a number, got {_kind(value)}", key=key)
        if not math.isfinite(value):
            raise self.error(f"must be finite, got {value}", key=key)
        if positive and not value > 0:
            raise self.error(f"must be positive, got {value}", key=key)
        return value

    def exact(self, value, key, *, positive=False):
        """A number as an exact SymPy value (see :func:`exprparse.exact_number`)."""
        self.number(value, key, positive=positive)
        return exact_number(value, file=self.source, key=key, positive=positive)

    def user_name(self, name, key, taken, reserved=None, functions=()):
        """A parameter, definition or field name: an identifier free for the user.

        ``reserved`` replaces the particle model's reserved names (a continuum spec
        has its own); ``functions`` are extra function names the formulas know.
        """
        if not _USER_NAME.match(name):
            raise self.error(f"'{name}' is not a valid name (letters, digits and '_', "
                             "starting with a letter)", key=key)
        if name in (symbols.reserved_names() if reserved is None else reserved):
            raise self.error(f"'{name}' is a reserved name", key=key)
        if name in FUNCTIONS or name in functions:
            raise self.error(f"'{name}' is the name of a function", key=key)
        if name == "lambda":
            raise self.error("'lambda' is a keyword and cannot be used as a name "
                             "(write lamda, SymPy's spelling, printed as a Greek lambda)", key=key)
        if name in _PY_KEYWORDS or name in _C_KEYWORDS:
            raise self.error(f"'{name}' is a keyword and cannot be used as a name", key=key)
        if len(name) > 64:
            raise self.error(f"name '{name[:20]}...' is longer than 64 characters", key=key)
        if name in taken:
            raise self.error(f"'{name}' is already defined in {taken[name]}", key=key)

    def expression(self, text, names, key, hints):
        if not isinstance(text, str):
            raise self.error(f"must be a formula in a string, got {_kind(text)}", key=key)
        return parse_expression(text, names, file=self.source, key=key, hints=hints)


def _axis_hints(dimension):
    """'unknown name' hints for axes beyond the dimension ('y' in 1D ...)."""
    have = symbols.axes(dimension)
    hints = {}
    for a in symbols.AXES[dimension:]:
        hints[a] = f"(a {dimension}D model has only {', '.join(have)})"
        hints["v" + a] = f"(a {dimension}D model has only {', '.join('v' + b for b in have)})"
    return hints


def read_toml(text, source):
    """The TOML document of a spec, or a SpecError naming the file."""
    try:
        return tomllib.loads(text)
    except (tomllib.TOMLDecodeError, ValueError, RecursionError) as e:
        raise SpecError(f"invalid TOML: {e}", file=source) from None


def name_and_dimension(ld, doc):
    """The top-level ``name`` (a C identifier) and ``dimension`` (1, 2 or 3)."""
    name = doc.get("name")
    if not isinstance(name, str):
        raise ld.error("missing" if name is None else f"must be a string, got {_kind(name)}",
                       key="name")
    if not _C_IDENT.match(name) or len(name) > 64 or name in _C_KEYWORDS:
        raise ld.error(f"'{name[:70]}' is not a C identifier of at most 64 characters",
                       key="name")
    dimension = doc.get("dimension")
    if dimension is None:
        raise ld.error("missing", key="dimension")
    if type(dimension) is not int or dimension not in (1, 2, 3):
        raise ld.error(f"must be 1, 2 or 3, got {dimension!r}"[:80], key="dimension")
    return name, dimension


def parameters_of(ld, doc, taken, **name_rules):
    """[parameters] as ((name, exact value), ...); ``taken`` records each name."""
    parameters = []
    for pname, value in ld.table(doc, "parameters").items():
        key = f"[parameters] {pname}"
        ld.user_name(pname, key, taken, **name_rules)
        parameters.append((pname, ld.exact(value, key)))
        taken[pname] = "[parameters]"
    return parameters


def _load(text, source, sha):
    ld = _Loader(source)
    doc = read_toml(text, source)
    ld.check_keys(doc, None)
    if "continuum" in doc:
        raise NotSupportedError("a spec with a [continuum] section describes fields, not a "
                                "particle model to compile: derive it with "
                                f"'lagrange2c derive {source}'", file=source, key="[continuum]")
    name, dimension = name_and_dimension(ld, doc)

    lagrangian = ld.table(doc, "lagrangian", required=True)
    particles = ld.table(doc, "particles")
    taken = {}
    parameters = parameters_of(ld, doc, taken)

    fields = particles.get("fields", [])
    if not isinstance(fields, list):
        raise ld.error(f"must be an array of names, got {_kind(fields)}",
                       key="[particles] fields")
    for f in fields:
        if not isinstance(f, str):
            raise ld.error(f"must be an array of names, got an item that is {_kind(f)}",
                           key="[particles] fields")
        ld.user_name(f, "[particles] fields", taken)
        taken[f] = "[particles] fields"

    names = dict(symbols.continuum_symbols(dimension))
    names.update(symbols.CONSTANTS)
    names.update({p: symbols.parameter(p) for p, _ in parameters})
    names.update({f: symbols.particle_field(f) for f in fields})
    hints = _axis_hints(dimension)

    defs_t = lagrangian.get("definitions", {})
    if not isinstance(defs_t, dict):
        raise ld.error(f"must be a table, got {_kind(defs_t)}", key="[lagrangian.definitions]")
    for dname in defs_t:  # a later definition, used too early, gets a precise hint
        hints.setdefault(dname, "(defined later in [lagrangian.definitions]: "
                                "a definition may use only earlier ones)")
    definitions = []
    for dname, formula in defs_t.items():
        key = f"[lagrangian.definitions] {dname}"
        ld.user_name(dname, key, taken)
        hints[dname] = "(a definition cannot use itself)"
        definitions.append((dname, ld.expression(formula, names, key, hints)))
        names[dname] = symbols.definition(dname)
        taken[dname] = "[lagrangian.definitions]"

    if "density" not in lagrangian:
        raise ld.error("missing", key="[lagrangian] density")
    density = ld.expression(lagrangian["density"], names, "[lagrangian] density", hints)
    _check_expansion(ld, [(f"[lagrangian.definitions] {n}", n, e) for n, e in definitions]
                     + [("[lagrangian] density", None, density)], parameters)
    weight = None
    if "weight" in lagrangian:  # rho_i = sum_j m_j w_j W_ij: w of fields and parameters only
        local = {k: v for k, v in names.items() if k in dict(parameters) or k in fields
                 or k in symbols.CONSTANTS}
        weight = ld.expression(lagrangian["weight"], local, "[lagrangian] weight",
                               {**hints, **{k: "(a weight may use only parameters and "
                                               "[particles] fields)" for k in names
                                            if k not in local}})

    return ModelSpec(name=name, dimension=dimension, density=density,
                     definitions=tuple(definitions), parameters=tuple(parameters),
                     kernel=_kernel(ld, ld.table(doc, "kernel", required=True), dimension),
                     smoothing=_smoothing(ld, ld.table(doc, "smoothing")),
                     fields=tuple(fields), box=_box(ld, doc, dimension),
                     pair_potentials=_pair_potentials(ld, doc, names, fields, taken),
                     pair_loop=_pair_loop(ld, ld.table(doc, "codegen")),
                     energy_output=_energy_output(ld, ld.table(doc, "codegen")),
                     # (default: where benchmarks/bench_simd.py measures it faster, 3D)
                     vector=_flag(ld, ld.table(doc, "codegen"), "vector", dimension == 3),
                     precision=_precision(ld, doc, dimension == 3),
                     source=source, source_sha256=sha, weight=weight,
                     runtime_parameters=_runtime_parameters(ld, ld.table(doc, "codegen"), parameters,
                                                            taken, fields),
                     sensitivities=_sensitivities(ld, ld.table(doc, "outputs"), parameters))


def _sensitivities(ld, t, parameters):
    """[outputs] sensitivities: parameter names, each once (whether the model depends on
    each is known only after the derivation: lagrange2c.differentiate checks that)."""
    key = "[outputs] sensitivities"
    names = t.get("sensitivities", [])
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise ld.error(f"must be an array of parameter names, got {_kind(names)}", key=key)
    known = [p for p, _ in parameters]
    for n in names:
        if n not in known:
            raise ld.error(f"{n[:40]!r} is not a parameter of the model (parameters: "
                           f"{', '.join(known) or 'none'})", key=key)
    if len(set(names)) != len(names):
        raise ld.error("names a parameter twice", key=key)
    return tuple(names)


def _expanded_size(expr, known):
    """(nodes, depth) of ``expr`` once the definitions in ``known`` (symbol -> its
    (nodes, depth)) are substituted, counted over the shared tree in linear time:
    SymPy's own substitution of 30 nested d*d + sin(d) would take forever."""
    memo = dict(known)

    def walk(e):
        if e not in memo:
            parts = [walk(a) for a in e.args]
            memo[e] = (1 + sum(n for n, _ in parts), 1 + max((d for _, d in parts), default=0))
        return memo[e]

    return walk(expr)


def check_expanded_size(ld, expr, key, known=None):
    """(nodes, depth) of ``expr`` expanded (see :func:`_expanded_size`), or a SpecError."""
    nodes, depth = _expanded_size(expr, known or {})
    if nodes > MAX_EXPANDED_NODES or depth > MAX_EXPANDED_DEPTH:
        raise ld.error(f"too large once the definitions it uses are substituted ({nodes} "
                       f"operations, {depth} levels; at most {MAX_EXPANDED_NODES} and "
                       f"{MAX_EXPANDED_DEPTH})", key=key)
    return nodes, depth


def _check_expansion(ld, formulas, parameters):
    """Refuse definitions that blow up once substituted, and those that divide by zero
    (or raise a power too far) once the [parameters] are put in: ``formulas`` are
    (key, definition name or None, expression) in order."""
    known, values = {}, {symbols.parameter(p): v for p, v in parameters}
    for key, name, expr in formulas:
        nodes, depth = check_expanded_size(ld, expr, key, known)
        used = ", ".join(f"{s} = {values[s]}"
                         for s in sorted(expr.free_symbols & set(values), key=str))

        def fail(problem):
            return ld.error(f"{problem} with [parameters] {used}" if used else problem, key=key)

        folded = substitute(expr, values, fail)
        if folded.has(sp.zoo, sp.nan, sp.oo, -sp.oo):
            raise fail("division by zero (or an infinite value)")
        if folded.has(sp.I):
            raise fail("an imaginary value (the root or log of a negative number)")
        if name is not None:
            known[symbols.definition(name)] = (nodes, depth)
            if folded.is_number:  # a constant definition folds into the later ones
                values[symbols.definition(name)] = folded


def _pair_loop(ld, t):
    return _choice(ld, t, "pair_loop", PAIR_LOOPS)


def _precision(ld, doc, vector_default):
    """[codegen] precision (docs/precision.md), refused where float32 cannot hold its bound."""
    t = ld.table(doc, "codegen")
    value = _choice(ld, t, "precision", PRECISIONS)
    adaptive = ld.table(doc, "smoothing").get("mode") == "adaptive"
    why = precision_refusal(value, adaptive, _flag(ld, t, "vector", vector_default))
    if why:
        raise ld.error(why, key="[codegen] precision")
    return value


def _choice(ld, t, key, allowed):
    """A key of [codegen] with one of the names ``allowed`` (the first: the default)."""
    value = t.get(key, allowed[0])
    if not isinstance(value, str) or value not in allowed:
        raise ld.error(f"must be one of {', '.join(map(repr, allowed))}, got {value!r}"[:120],
                       key=f"[codegen] {key}")
    return value


def _runtime_parameters(ld, t, parameters, taken, fields):
    """[codegen] runtime_parameters: "all", or a list of [parameters] names, as the
    names in the order of [parameters] (that of the fields of NAME_parameters)."""
    key = "[codegen] runtime_parameters"
    value = t.get("runtime_parameters", [])
    names = [n for n, _ in parameters]
    if value == "all":
        value = names
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ld.error(f'must be "all" or an array of [parameters] names, got {_kind(value)}'
                       if not isinstance(value, list) else "must be an array of names (strings)", key=key)
    for v in value:
        if v not in names:
            where = f" (it is defined in {taken[v]})" if v in taken else ""
            raise ld.error(f"'{v[:64]}' is not a name of [parameters]{where}", key=key)
        if value.count(v) > 1:
            raise ld.error(f"'{v}' is listed twice", key=key)
        # (the C local param_<name> must not be a field's load <field>_i or _j)
        clash = [f for f in fields if symbols.runtime_parameter(v).name in (f + "_i", f + "_j")]
        if clash:
            raise ld.error(f"'{v}': its C name {symbols.runtime_parameter(v).name} is that of "
                           f"field '{clash[0]}' at a particle", key=key)
    return tuple(n for n in names if n in value)


def _energy_output(ld, t):
    return _flag(ld, t, "energy", True)


def _flag(ld, t, key, default):
    """A true/false key of [codegen]."""
    value = t.get(key, default)
    if not isinstance(value, bool):
        raise ld.error(f"must be true or false, got {value!r}"[:120], key=f"[codegen] {key}")
    return value


@functools.lru_cache(maxsize=None)
def _builtin_kernel(dimension, name):
    """Built-in kernels are normalised by integration once per process, not per spec."""
    return make_kernel(dimension, name=name)


def _kernel(ld, t, dimension):
    name, expression, support = t.get("name"), t.get("expression"), t.get("support")
    if name is not None and not isinstance(name, str):
        raise ld.error(f"must be a string, got {_kind(name)}", key="[kernel] name")
    if name is not None and expression is None and support is not None:
        raise ld.error("'support' applies only to a kernel 'expression'", key="[kernel] support")
    if name is not None and expression is None:
        try:
            return _builtin_kernel(dimension, name)
        except SpecError as e:
            raise SpecError(e.problem, file=ld.source, key=e.key) from None
    if expression is not None:
        expression = ld.expression(expression, {"q": symbols.Q}, "[kernel] expression",
                                   {"r": "(a kernel is a function of q = r/h only)",
                                    "h": "(a kernel is a function of q = r/h only)"})
        if expression.has(sp.Min, sp.Max, sp.Abs):  # SymPy's limit hangs on their derivatives
            raise ld.error("a kernel expression may branch only with Piecewise, "
                           "not Min/Max/Abs", key="[kernel] expression")
    if support is not None:
        support = ld.exact(support, "[kernel] support", positive=True)
    try:
        return make_kernel(dimension, name=name, expression=expression, support=support,
                           file=ld.source)
    except SpecError:
        raise
    except (ArithmeticError, ValueError, TypeError, AttributeError, NotImplementedError,
            RecursionError) as e:
        raise ld.error(f"cannot normalise kernel: {type(e).__name__}: {e}"[:300],
                       key="[kernel] expression") from None


def _smoothing(ld, t):
    mode = t.get("mode", "fixed")
    if mode not in SMOOTHING_MODES:
        allowed = " or ".join(f'"{m}"' for m in SMOOTHING_MODES)
        raise ld.error(f"must be {allowed}, got {mode!r}"[:100], key="[smoothing] mode")
    if mode == "fixed":
        for k in ("eta", "tolerance"):
            if k in t:
                raise ld.error("applies only to mode = \"adaptive\"", key=f"[smoothing] {k}")
        return Smoothing(mode="fixed", eta=None)
    eta = ld.exact(t["eta"], "[smoothing] eta", positive=True) if "eta" in t \
        else sp.Rational(6, 5)
    tolerance = 1e-10
    if "tolerance" in t:
        tolerance = float(ld.number(t["tolerance"], "[smoothing] tolerance", positive=True))
        if tolerance > 0.01:
            raise ld.error(f"must be in (0, 0.01], got {tolerance}", key="[smoothing] tolerance")
    return Smoothing(mode="adaptive", eta=eta, tolerance=tolerance)


def _box(ld, doc, dimension):
    if "box" not in doc:
        return None
    t = ld.table(doc, "box")
    if "size" not in t:
        raise ld.error("missing", key="[box] size")

    def vector(k, v, check):
        if not isinstance(v, list) or len(v) != dimension:
            got = _kind(v) + (f" of length {len(v)}" if isinstance(v, list) else "")
            raise ld.error(f"must be an array of {dimension} values (one per axis), got {got}",
                           key=f"[box] {k}")
        return tuple(check(x) for x in v)

    def boolean(x):
        if not isinstance(x, bool):
            raise ld.error(f"must be true/false, or one per axis, got {_kind(x)}",
                           key="[box] periodic")
        return x

    periodic = t.get("periodic", True)
    return Box(lower=vector("lower", t.get("lower", [0.0] * dimension),
                            lambda x: float(ld.number(x, "[box] lower"))),
               size=vector("size", t["size"],
                           lambda x: float(ld.number(x, "[box] size", positive=True))),
               periodic=(periodic,) * dimension if isinstance(periodic, bool)
               else vector("periodic", periodic, boolean))


def _pair_potentials(ld, doc, names, fields, taken):
    """[[pair_potentials]]: name, potential (a pair's potential energy), range."""
    from lagrange2c.ir.pairs import R, particle

    entries = doc.get("pair_potentials", [])
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
        raise ld.error("must be an array of tables ([[pair_potentials]])", key="pair_potentials")
    pair_names = {k: v for k, v in names.items()
                  if k not in symbols.continuum_symbols(3) and k not in fields}
    pair_names["r"] = R
    for q in ["m", "h"] + list(fields):
        for side in "ij":
            pair_names[f"{q}_{side}"] = particle(q, side)
    out = []
    for k, entry in enumerate(entries):
        where = f"[[pair_potentials]] #{k + 1}"
        ld.check_keys(entry, "pair_potentials")
        pname = entry.get("name", f"pair{k}")
        if not isinstance(pname, str) or not _USER_NAME.match(pname) or len(pname) > 32:
            raise ld.error(f"'{pname}' is not a short identifier", key=f"{where} name")
        if any(pname == p.name for p in out):
            raise ld.error(f"duplicate pair potential name '{pname}'", key=f"{where} name")
        if "potential" not in entry:
            raise ld.error("missing", key=f"{where} potential")
        expr = ld.expression(entry["potential"], pair_names, f"{where} potential",
                             {"x": "(a pair potential depends on r, m_i, m_j, h_i, h_j)"})
        rng = entry.get("range", "unbounded")
        if rng == "unbounded":
            cutoff = None
        elif _is_number(rng) and not isinstance(rng, bool):
            cutoff = ld.exact(rng, f"{where} range", positive=True)
        else:
            raise ld.error(f"must be \"unbounded\" or a positive cutoff radius, got {rng!r}"[:90],
                           key=f"{where} range")
        out.append(PairPotential(name=pname, potential=expr, cutoff=cutoff))
    return tuple(out)
