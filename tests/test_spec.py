"""The TOML spec loader: the examples load, and every rule is enforced with file + key."""

import pathlib

import pytest
import sympy as sp

from lagrange2c.errors import SpecError
from lagrange2c.front.spec import load_spec, loads_spec
from lagrange2c.ir import symbols as S
from lagrange2c.ir.model import Box, ModelSpec

EXAMPLES = pathlib.Path(__file__).resolve().parent.parent / "examples"

BASE = """\
name = "poly"
dimension = 2

[lagrangian]
density = "rho*v2/2 - rho*u"
[lagrangian.definitions]
u = "K*rho**(gamma - 1)/(gamma - 1)"

[parameters]
K = 1.0
gamma = 1.4

[kernel]
name = "cubic_spline"

[smoothing]
mode = "fixed"
"""


def load(text, source="t.toml"):
    return loads_spec(text, source=source)


def rejects(text, *fragments):
    """The spec is refused with a message containing the file and every fragment."""
    with pytest.raises(SpecError) as info:
        load(text)
    message = str(info.value)
    assert message.startswith("t.toml: "), message
    for f in fragments:
        assert f in message, message
    return info.value


@pytest.mark.parametrize("name", ["polytrope_1d", "polytrope_2d", "polytrope_3d",
                                  "gravity_column_2d"])
def test_examples_load(name):
    path = EXAMPLES / f"{name}.toml"
    spec = load_spec(path)
    assert isinstance(spec, ModelSpec)
    assert spec.name == name and spec.source == str(path) and len(spec.source_sha256) == 64
    assert dict(spec.parameters)["gamma"] == sp.Rational(7, 5)
    assert spec.expanded_density().free_symbols <= set(S.continuum_symbols(spec.dimension).values())
    assert spec.kernel.name == {"polytrope_1d": "cubic_spline", "polytrope_2d": "wendland_c2",
                                "polytrope_3d": "wendland_c4"}.get(name, "cubic_spline")


def test_base_values():
    spec = load(BASE)
    assert spec.dimension == 2 and spec.fields == () and spec.box is None
    assert spec.parameters == (("K", sp.Integer(1)), ("gamma", sp.Rational(7, 5)))
    u = S.definition("u")
    assert spec.density == S.RHO * S.V2 / 2 - S.RHO * u  # definitions kept unexpanded
    assert spec.definitions[0][0] == "u"
    assert spec.smoothing.mode == "fixed" and spec.smoothing.eta is None
    assert sp.simplify(spec.expanded_density() - (S.RHO * S.V2 / 2 - sp.Rational(5, 2) * S.RHO ** sp.Rational(7, 5))) == 0
    assert load(BASE).source_sha256 == spec.source_sha256


def test_adaptive_box_fields_custom_kernel():
    text = BASE.replace('mode = "fixed"', 'mode = "adaptive"\neta = 1.3\ntolerance = 1e-14')
    text = text.replace('name = "cubic_spline"', 'expression = "Piecewise(((1 - q)**4*(1 + 4*q), q < 1), (0, True))"\nsupport = 1')
    text = text.replace('"rho*v2/2 - rho*u"', '"rho*v2/2 - rho*u*A"')
    text += '[particles]\nfields = ["A"]\n[box]\nsize = [1.0, 2]\nperiodic = [true, false]\n'
    spec = load(text)
    assert spec.smoothing.mode == "adaptive" and spec.smoothing.eta == sp.Rational(13, 10)
    assert spec.smoothing.tolerance == 1e-14
    assert spec.kernel.name == "custom" and spec.kernel.support == 1
    assert spec.fields == ("A",)
    assert spec.box == Box(lower=(0.0, 0.0), size=(1.0, 2.0), periodic=(True, False))
    default = load(BASE.replace('mode = "fixed"', 'mode = "adaptive"'))
    assert default.smoothing.eta == sp.Rational(6, 5) and default.smoothing.tolerance == 1e-10


def test_load_spec_errors(tmp_path):
    with pytest.raises(SpecError, match="cannot read spec"):
        load_spec(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_bytes(b"name = \xff")
    with pytest.raises(SpecError, match="bad.toml: invalid TOML"):
        load_spec(bad)


@pytest.mark.parametrize("old, new, fragments", [
    ('dimension = 2', 'dimension = 2\nname = "x"', ["invalid TOML"]),
    ('[lagrangian]', '[lagrangian\n', ["invalid TOML"]),
    ('density =', 'densty =', ["unknown key 'densty' in [lagrangian]", "did you mean 'density'"]),
    ('name = "poly"', 'name = "poly"\ncolour = 1', ["unknown key 'colour' at top level"]),
    ('mode = "fixed"', 'mode = "fixed"\nfoo = 1', ["unknown key 'foo' in [smoothing]"]),
    ('name = "poly"', 'name = "2poly"', ["name: '2poly' is not a C identifier"]),
    ('name = "poly"', 'name = "int"', ["name: 'int' is not a C identifier"]),
    ('name = "poly"', 'name = 3', ["name: must be a string"]),
    ('name = "poly"', 'name = "%s"' % ("a" * 65), ["name: "]),
    ('name = "poly"\n', '', ["name: missing"]),
    ('dimension = 2', 'dimension = 4', ["dimension: must be 1, 2 or 3"]),
    ('dimension = 2', 'dimension = true', ["dimension: must be 1, 2 or 3"]),
    ('dimension = 2', 'dimension = 2.0', ["dimension: must be 1, 2 or 3"]),
    ('gamma = 1.4', 'gamma = "1.4"', ["[parameters] gamma: must be a number, got a string"]),
    ('gamma = 1.4', 'gamma = true', ["[parameters] gamma: must be a number, got a boolean"]),
    ('gamma = 1.4', 'gamma = inf', ["[parameters] gamma: must be finite"]),
    ('gamma = 1.4', 'gamma = nan', ["[parameters] gamma: must be finite"]),
    ('gamma = 1.4', 'gamma = 1979-05-27', ["[parameters] gamma: must be a number, got a date"]),
    ('gamma = 1.4', 'gamma = 1.4\nrho = 1', ["[parameters] rho: 'rho' is a reserved name"]),
    ('gamma = 1.4', 'gamma = 1.4\nsqrt = 1', ["[parameters] sqrt: 'sqrt' is the name of a function"]),
    ('gamma = 1.4', 'gamma = 1.4\n_a = 1', ["[parameters] _a: '_a' is not a valid name"]),
    ('gamma = 1.4', 'gamma = 1.4\nu = 1', ["[lagrangian.definitions] u: 'u' is already defined in [parameters]"]),
    ('gamma = 1.4', 'gamma = 1.4\nlambda = 1', ["[parameters] lambda: 'lambda' is a keyword"]),
    ('"rho*v2/2 - rho*u"', '"rho*v2/2 - rho*foo"', ["[lagrangian] density: unknown name 'foo'"]),
    ('"rho*v2/2 - rho*u"', '"rho*v2/2 - rho*u - z"', ["[lagrangian] density: unknown name 'z' (a 2D model has only x, y)"]),
    ('"rho*v2/2 - rho*u"', '"rho*v2/2 - rho*u - vz"', ["unknown name 'vz' (a 2D model has only vx, vy)"]),
    ('"rho*v2/2 - rho*u"', '"x < 1"', ["[lagrangian] density: comparison used as a value"]),
    ('"rho*v2/2 - rho*u"', '3', ["[lagrangian] density: must be a formula in a string"]),
    ('density = "rho*v2/2 - rho*u"\n', '', ["[lagrangian] density: missing"]),
    ('u = "K*rho**(gamma - 1)/(gamma - 1)"', 'u = "u + 1"', ["[lagrangian.definitions] u: unknown name 'u'"]),
    ('u = "K*rho**(gamma - 1)/(gamma - 1)"', 'u = "__import__(\'os\')"', ["[lagrangian.definitions] u: unknown function '__import__'"]),
    ('[lagrangian.definitions]\nu = "K*rho**(gamma - 1)/(gamma - 1)"', 'definitions = 3',
     ["[lagrangian.definitions]: must be a table"]),
    ('name = "cubic_spline"', 'name = "cubic"', ["[kernel] name: unknown kernel 'cubic'"]),
    ('name = "cubic_spline"', 'name = 1', ["[kernel] name: must be a string"]),
    ('name = "cubic_spline"', 'name = "cubic_spline"\nexpression = "1 - q"', ["[kernel]: give either"]),
    ('name = "cubic_spline"', 'support = 2', ["[kernel]: missing 'name'"]),
    ('name = "cubic_spline"', 'expression = "(1 - q)**3"', ["[kernel] support: a kernel expression needs"]),
    ('name = "cubic_spline"', 'expression = "(1 - q)**3"\nsupport = -1', ["[kernel] support: must be positive"]),
    ('name = "cubic_spline"', 'expression = "(1 - q)**3"\nsupport = true', ["[kernel] support: must be a number"]),
    ('name = "cubic_spline"', 'expression = "(1 - r)**3"\nsupport = 1', ["[kernel] expression: unknown name 'r'"]),
    ('name = "cubic_spline"', 'expression = "1 - q"\nsupport = 1', ["[kernel] expression: kernel must be flat"]),
    ('name = "cubic_spline"', 'expression = "Max(1 - q, 0)**3"\nsupport = 1', ["[kernel] expression: a kernel expression may branch only with Piecewise"]),
    ('name = "cubic_spline"', 'support = 2\nname = "cubic_spline"', ["[kernel] support: 'support' applies only"]),
    ('mode = "fixed"', 'mode = "auto"', ["[smoothing] mode: must be \"fixed\" or \"adaptive\""]),
    ('mode = "fixed"', 'mode = "fixed"\neta = 1.2', ["[smoothing] eta: applies only to mode = \"adaptive\""]),
    ('mode = "fixed"', 'mode = "adaptive"\neta = 0', ["[smoothing] eta: must be positive"]),
    ('mode = "fixed"', 'mode = "adaptive"\ntolerance = 0.1', ["[smoothing] tolerance: must be in (0, 0.01]"]),
    ('mode = "fixed"', 'mode = "adaptive"\ntolerance = 0', ["[smoothing] tolerance: must be positive"]),
    ('dimension = 2', 'dimension = 2\nparticles = 3', ["particles: must be a table, got an integer"]),
    ('[kernel]\nname = "cubic_spline"\n', '', ["missing table [kernel]"]),
])
def test_rejected(old, new, fragments):
    assert old in BASE
    rejects(BASE.replace(old, new, 1), *fragments)


def test_1d_has_no_y():
    text = BASE.replace("dimension = 2", "dimension = 1").replace('"rho*v2/2 - rho*u"', '"rho*v2/2 - rho*u - y"')
    rejects(text, "[lagrangian] density: unknown name 'y' (a 1D model has only x)")


def test_definitions_in_order():
    text = BASE.replace('u = "K*rho**(gamma - 1)/(gamma - 1)"', 'u = "phi + 1"\nphi = "rho"')
    rejects(text, "[lagrangian.definitions] u: unknown name 'phi' (defined later")
    ok = load(BASE.replace('u = "K*rho**(gamma - 1)/(gamma - 1)"', 'phi = "rho"\nu = "phi + 1"'))
    assert [n for n, _ in ok.definitions] == ["phi", "u"]
    assert ok.definition("u") == S.RHO + 1


@pytest.mark.parametrize("box, fragments", [
    ("size = [1.0]", ["[box] size: must be an array of 2 values", "length 1"]),
    ("size = 1.0", ["[box] size: must be an array of 2 values"]),
    ("size = [1.0, -1.0]", ["[box] size: must be positive"]),
    ("size = [1.0, 1.0]\nlower = [0, \"a\"]", ["[box] lower: must be a number"]),
    ("size = [1.0, 1.0]\nperiodic = [true]", ["[box] periodic: must be an array of 2"]),
    ("size = [1.0, 1.0]\nperiodic = 1", ["[box] periodic: must be an array of 2"]),
    ("size = [1.0, 1.0]\nperiodic = [true, 1]", ["[box] periodic: must be true/false"]),
    ("lower = [0.0, 0.0]", ["[box] size: missing"]),
    ("size = [1.0, 1.0]\nperiodc = true", ["unknown key 'periodc' in [box]"]),
])
def test_box_rejected(box, fragments):
    rejects(BASE + "[box]\n" + box + "\n", *fragments)


@pytest.mark.parametrize("fields, fragments", [
    ('fields = "A"', ["[particles] fields: must be an array of names"]),
    ('fields = [1]', ["[particles] fields: must be an array of names"]),
    ('fields = ["x"]', ["[particles] fields: 'x' is a reserved name"]),
    ('fields = ["A", "A"]', ["[particles] fields: 'A' is already defined"]),
    ('fields = ["K"]', ["[particles] fields: 'K' is already defined in [parameters]"]),
])
def test_fields_rejected(fields, fragments):
    rejects(BASE + "[particles]\n" + fields + "\n", *fragments)


def test_box_periodic_scalar_and_lower():
    spec = load(BASE + "[box]\nsize = [2, 3]\nlower = [-1, 0.5]\nperiodic = false\n")
    assert spec.box == Box(lower=(-1.0, 0.5), size=(2.0, 3.0), periodic=(False, False))


def test_not_text():
    with pytest.raises(SpecError, match="spec must be text"):
        loads_spec(b"name = 1")


def test_top_level_of_wrong_type():
    rejects('name = "a"\ndimension = 1\nlagrangian = 3\n', "lagrangian: must be a table, got an integer")
