"""Property tests: garbled specs and random formulas end in a result or a Lagrange2cError.

Never another exception type (a TypeError or a SymPy internal error would be a bug:
the CLI turns only Lagrange2cError into a one-line message).
"""

import json

import sympy as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lagrange2c.errors import Lagrange2cError
from lagrange2c.front.exprparse import parse_expression
from lagrange2c.front.spec import loads_spec
from lagrange2c.ir import symbols as S
from lagrange2c.ir.model import ModelSpec

VALID = """\
name = "fuzz"
dimension = 2

[lagrangian]
density = "rho*v2/2 - rho*u - rho*g*y + A*x"
[lagrangian.definitions]
u = "K*rho**(gamma - 1)/(gamma - 1)"

[parameters]
K = 1.0
gamma = 1.4
g = 1

[kernel]
name = "cubic_spline"

[smoothing]
mode = "adaptive"
eta = 1.2
tolerance = 1e-10

[particles]
fields = ["A"]

[box]
size = [1.0, 2.0]
lower = [0.0, -1]
periodic = [true, false]

[codegen]
runtime_parameters = ["K", "gamma"]
"""

VALUES = ['1', '0', '-1', '1.4', 'inf', 'nan', 'true', '"x"', '""', '[]', '[1, 2]', '{}',
          '"rho**"', '"1/0"', '"9**9**9"', '"y"', '"z"', '"u"', '1979-05-27', '[true]',
          '"adaptive"', '"wendland_c2"', '"Piecewise(((1 - q)**3, q < 1), (0, True))"']
CHARS = st.sampled_from(list('="[]{}.,#\n\\ax1_-+*/ ') + ["rho", "density", "[box]", "'''"])


LEAVES = st.sampled_from(["x", "y", "z", "rho", "q", "K", "u", "A", "pi", "E", "foo", "0", "1",
                          "2", "9", "1.5", "0.1", "1e999", "1e-300", "True", "'s'", "[1]",
                          "__import__('os')", "x.real", "None", "1j"])


def _combine(children):
    func = st.sampled_from(["sqrt", "exp", "log", "sin", "cos", "tan", "tanh", "Abs", "Min",
                            "Max", "Piecewise", "bar", "__import__", "lambda:"])
    op = st.sampled_from(["+", "-", "*", "/", "**", "^", "<", ">=", "==", "and", "or", "//"])
    return st.one_of(
        st.tuples(children, op, children).map(lambda t: f"({t[0]} {t[1]} {t[2]})"),
        st.tuples(st.sampled_from(["-", "+", "not "]), children).map("".join),
        st.tuples(func, st.lists(children, max_size=3)).map(
            lambda t: f"{t[0]}({', '.join(t[1])})"),
        st.lists(st.tuples(children, children), min_size=1, max_size=3).map(
            lambda ps: "Piecewise(" + ", ".join(f"({a}, {b})" for a, b in ps) + ")"),
    )


FORMULAS = st.recursive(LEAVES, _combine, max_leaves=12)


@st.composite
def garbled(draw):
    lines = VALID.splitlines()
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["delete", "insert", "replace", "drop", "dup", "value",
                                     "value", "formula"]))
        i = draw(st.integers(0, len(lines) - 1))
        line = lines[i]
        j = draw(st.integers(0, len(line)))
        if kind == "delete":
            lines[i] = line[:j] + line[j + 1:]
        elif kind == "insert":
            lines[i] = line[:j] + draw(CHARS) + line[j:]
        elif kind == "replace":
            lines[i] = line[:j] + draw(CHARS) + line[j + 1:]
        elif kind == "drop":
            del lines[i]
        elif kind == "dup":
            lines.insert(i, line)
        elif kind == "value" and "=" in line:
            lines[i] = line.split("=", 1)[0] + "= " + draw(st.sampled_from(VALUES))
        elif "=" in line:
            lines[i] = line.split("=", 1)[0] + "= " + json.dumps(draw(FORMULAS))
        if not lines:
            lines = [""]
    return "\n".join(lines) + "\n"


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(garbled())
def test_garbled_spec_is_a_spec_or_an_error(text):
    try:
        result = loads_spec(text, source="fuzz.toml")
    except Lagrange2cError as e:
        assert str(e).startswith("fuzz.toml")
        assert "\n" not in e.problem or "TOML" in str(e)
    else:
        assert isinstance(result, ModelSpec)


NAMES = {**S.continuum_symbols(2), **S.CONSTANTS, "q": S.Q, "K": S.parameter("K")}
TOKENS = ["x", "y", "rho", "q", "K", "pi", "E", "foo", "0", "1", "2", "9", "1.5", "0.1",
          "1e999", "+", "-", "*", "/", "**", "^", "%", "//", "<", "<=", ">", "==", "and",
          "or", "not", "(", ")", "(", ")", ",", "sqrt", "exp", "log", "sin", "Abs", "Min",
          "Max", "Piecewise", "True", "__import__", "'", '"', "[", "]", "lambda", ":",
          ".", "__class__", "=", " "]


@settings(max_examples=300, deadline=None)
@given(st.lists(st.sampled_from(TOKENS), min_size=0, max_size=25), st.booleans())
def test_random_formula_is_an_expr_or_an_error(tokens, allow_boolean):
    text = " ".join(tokens)
    try:
        result = parse_expression(text, NAMES, key="k", allow_boolean=allow_boolean)
    except Lagrange2cError:
        pass
    else:
        assert isinstance(result, sp.Expr) or (allow_boolean and isinstance(result, sp.Basic))


@settings(max_examples=300, deadline=None)
@given(FORMULAS, st.booleans())
def test_structured_formula_is_an_expr_or_an_error(text, allow_boolean):
    try:
        result = parse_expression(text, NAMES, allow_boolean=allow_boolean)
    except Lagrange2cError:
        pass
    else:
        assert isinstance(result, sp.Expr) or allow_boolean


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=60))
def test_arbitrary_text_is_an_expr_or_an_error(text):
    try:
        parse_expression(text, NAMES)
    except Lagrange2cError:
        pass
