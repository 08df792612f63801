"""The whitelist formula parser: what it builds, and that it refuses everything else."""

import os

import pytest
import sympy as sp

from lagrange2c.errors import SpecError
from lagrange2c.front.exprparse import parse_expression
from lagrange2c.ir import symbols as S

NAMES = {**S.continuum_symbols(2), **S.CONSTANTS, "q": S.Q, "K": S.parameter("K")}
x, y, rho, q, K = NAMES["x"], NAMES["y"], S.RHO, S.Q, NAMES["K"]


def parse(text, **kw):
    return parse_expression(text, NAMES, **kw)


@pytest.mark.parametrize("text, expected", [
    ("x + y*2 - 3", x + 2 * y - 3),
    ("x/y", x / y),
    ("-x**2", -x**2),
    ("2**-1", sp.Rational(1, 2)),
    ("(x + 1)**(1/2)", sp.sqrt(x + 1)),
    ("K*rho**(7/5)", K * rho ** sp.Rational(7, 5)),
    ("sqrt(x) + exp(x) + log(rho) + sin(x)*cos(y) + tan(x)",
     sp.sqrt(x) + sp.exp(x) + sp.log(rho) + sp.sin(x) * sp.cos(y) + sp.tan(x)),
    ("tanh(x) + sinh(x) + cosh(x) + Abs(x)", sp.tanh(x) + sp.sinh(x) + sp.cosh(x) + sp.Abs(x)),
    ("Min(x, y) + Max(x, y, 1)", sp.Min(x, y) + sp.Max(x, y, 1)),
    ("pi*E", sp.pi * sp.E),
    ("1.4", sp.Rational(7, 5)),
    ("0.1", sp.Rational(1, 10)),
    ("2.5e-3", sp.Rational(1, 400)),
    ("1_000", sp.Integer(1000)),
    ("  x +\n y", x + y),
    ("+".join(["x"] * 1000), 1000 * x),
])
def test_parses(text, expected):
    assert sp.simplify(parse(text) - expected) == 0


def test_piecewise():
    f = parse("Piecewise(((1 - q)**4*(1 + 4*q), q < 1), (0, True))")
    assert f == sp.Piecewise(((1 - q) ** 4 * (1 + 4 * q), q < 1), (0, True))
    g = parse("Piecewise((1, 0 < x < 1), (2, x >= 1 and not x > 3 or x <= -5), (0, True))")
    assert g.args[0][1] == sp.And(x > 0, x < 1)
    assert g.args[1][1] == sp.Or(sp.And(x >= 1, sp.Not(x > 3)), x <= -5)


def test_boolean_only_when_allowed():
    assert parse("x < 1", allow_boolean=True) == (x < 1)
    assert parse("x < 1 and not y > 2", allow_boolean=True) == sp.And(x < 1, sp.Not(y > 2))
    with pytest.raises(SpecError, match="comparison used as a value"):
        parse("x < 1")


@pytest.mark.parametrize("text, message", [
    ("foo + 1", "unknown name 'foo'"),
    ("bar(x)", "unknown function 'bar'"),
    ("x +* 2", "invalid syntax at column 4"),
    ("x^2", "'^' is not a power: use '**'"),
    ("x.real", "attribute access is not allowed"),
    ("sqrt(x=1)", "keyword arguments are not allowed"),
    ("'a'", "strings are not allowed"),
    ("", "expression is empty"),
    ("   ", "expression is empty"),
    ("x+" * 2001 + "x", "expression too long (more than 4000 characters)"),
    ("sqrt(" * 150 + "x" + ")" * 150, "expression too deeply nested"),
    ("-" * 300 + "x", "expression too deeply nested"),
    ("9**9**9", "exponent too large"),
    ("x**5000", "exponent too large"),
    ("(10**1000)**1000", "exponent too large"),
    ("1/0", "division by zero"),
    ("x/(y - y)", "division by zero"),
    ("0**-1", "division by zero"),
    ("log(0)", "not finite"),
    ("1e999", "not finite"),
    ("sqrt(-1)", "imaginary"),
    ("x < 1", "comparison used as a value"),
    ("x and y", "only in Piecewise conditions"),
    ("sin(x, y)", "sin takes 1 argument, got 2"),
    ("Min(x)", "Min takes 2 or more arguments"),
    ("Piecewise((x, x == 1))", "'==' is not allowed"),
    ("Piecewise((x, x))", "must be a comparison"),
    ("Piecewise(x)", "pair (expr, condition)"),
    ("Piecewise((1, True), (2, x < 1))", "only the last Piecewise condition may be True"),
    ("sqrt", "function 'sqrt' used without arguments"),
    ("x if y else 1", "use Piecewise"),
    ("x // 2", "operator '//' is not allowed"),
    ("1j", "complex numbers are not allowed"),
    ("(x, y)", "tuples are allowed only as Piecewise pieces"),
    ("x[0]", "indexing is not allowed"),
    ("{1: 2}", "dictionaries are not allowed"),
    ("True", "allowed only as a Piecewise condition"),
])
def test_errors(text, message):
    with pytest.raises(SpecError, match=None) as info:
        parse(text, file="m.toml", key="[lagrangian] density")
    assert message in str(info.value)
    assert str(info.value).startswith("m.toml: [lagrangian] density: ")


def test_hint_is_appended():
    with pytest.raises(SpecError, match=r"unknown name 'z' \(2D\)"):
        parse_expression("z", NAMES, hints={"z": "(2D)"})


@pytest.mark.parametrize("text", [
    '__import__("os").system("touch /tmp/pwned")',
    '__import__("os")',
    "(lambda: 1)()",
    "x.__class__",
    "().__class__.__bases__[0].__subclasses__()",
    "[1,2]",
    '"a"',
    "open('/etc/passwd')",
    "eval('1')",
    "[c for c in ()]",
    "9**9**9",
    "1/0",
    "x\x00",
])
def test_hostile_input_is_refused_not_run(text):
    if os.path.exists("/tmp/pwned"):
        os.remove("/tmp/pwned")
    with pytest.raises(SpecError):
        parse(text)
    assert not os.path.exists("/tmp/pwned")


def test_import_is_an_unknown_function():
    with pytest.raises(SpecError, match="unknown function '__import__'"):
        parse('__import__("os")')


def test_extra_functions_only_where_given():
    """A caller may add functions for one kind of formula (diff in a continuum density)."""
    x = sp.Symbol("x")

    def twice(args, fail):
        if args[0] == 0:
            raise fail("twice(0) is refused")
        return 2 * args[0]

    extra = {"twice": (twice, 1)}
    assert parse_expression("twice(x) + 1", {"x": x}, functions=extra) == 2 * x + 1
    with pytest.raises(SpecError, match="f.toml: k: twice takes 1 argument, got 2"):
        parse_expression("twice(x, x)", {"x": x}, functions=extra, file="f.toml", key="k")
    with pytest.raises(SpecError, match="twice\\(0\\) is refused"):
        parse_expression("twice(0)", {"x": x}, functions=extra)
    with pytest.raises(SpecError, match="used without arguments"):
        parse_expression("twice", {"x": x}, functions=extra)
    with pytest.raises(SpecError, match="unknown function 'twice'"):
        parse_expression("twice(x)", {"x": x})
