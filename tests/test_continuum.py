"""Continuum specs ([continuum]): each derived equation against an independent SymPy
derivation, the recognised meanings, and every bad input as one SpecError line."""

import pytest
import sympy as sp
from conftest import example, run_cli
from sympy.calculus.euler import euler_equations

from lagrange2c.continuum.doc import derive_continuum, markdown
from lagrange2c.continuum.spec import load_continuum_spec, loads_continuum_spec
from lagrange2c.errors import NotSupportedError, SpecError
from lagrange2c.front.exprparse import parse_expression
from lagrange2c.front.spec import loads_spec

# plain SymPy objects, built here: the same names as the spec's, so they compare equal
x, y, t = sp.symbols("x y t", real=True)
h = sp.Symbol("h", positive=True)
nu_i = sp.Symbol("nu_i", positive=True)
v, lam, rho = (sp.Function(n)(x, t) for n in ("v", "lamda", "rho"))
eps = sp.Function("epsilon")
K, gamma = sp.symbols("K gamma", real=True)


def el(L, f, xs=(x, t)):
    eqs = euler_equations(L, [f], list(xs))
    return sp.S.Zero if not eqs else eqs[0].lhs - eqs[0].rhs


def same(a, b):
    return sp.simplify(sp.expand((a - b).doit())) == 0


def smoothed_euler_by_chain_rule(L, xs=(x,)):
    """delta r_i independently: rho = sum_j nu_j K(x - r_j), so
    delta S = int E_rho (-nu_i grad K(x - r_i)) = int K(x - r_i) nu_i grad E_rho; the
    derived G uses the opposite sign (d/dt dL/d rdot - dL/dr)."""
    r = rho if len(xs) == 1 else sp.Function("rho")(*xs, t)
    E = el(L, r, list(xs) + [t])
    return [-nu_i * sp.diff(E, a) for a in xs]


SEED_CONTINUUM = (-eps(rho) * rho + lam * rho * v.diff(x) + rho * v**2 / 2
                  + lam * (rho.diff(t) + v * rho.diff(x)))

POLYTROPE = """
name = "potential_polytrope"
dimension = 1
[parameters]
K = 1.0
gamma = 1.4
[continuum]
fields = ["v", "lamda"]
lagrangian_density = "-u*rho + lamda*rho*diff(v, x) + rho*v**2/2 + lamda*(diff(rho, t) + v*diff(rho, x))"
[continuum.definitions]
u = "K*rho**(gamma - 1)/(gamma - 1)"
"""

NO_KINETIC = """
name = "no_kinetic"
dimension = 1
[continuum]
fields = ["v", "lamda"]
lagrangian_density = "-epsilon(rho)*rho + lamda*rho*diff(v, x) + lamda/h*sum_particles((v - rdot)*Wprime((x - r)/h)*nu)"
"""


@pytest.fixture(scope="module")
def seed():
    return derive_continuum(load_continuum_spec(example("beyond_monaghan")))


@pytest.fixture(scope="module")
def polytrope():
    return derive_continuum(loads_continuum_spec(POLYTROPE, "p.toml"))


@pytest.fixture(scope="module")
def no_kinetic():
    return derive_continuum(loads_continuum_spec(NO_KINETIC, "n.toml"))


def test_seed_density_parses_to_eq_29(seed):
    assert same(seed.fields.continuum_density, SEED_CONTINUUM)
    assert seed.fields.lagrangians_agree


def test_seed_field_equations_match_plain_sympy(seed):
    dv, dlam = seed.fields["v"], seed.fields["lamda"]
    assert same(dv.simplified, el(SEED_CONTINUUM, v))
    assert same(dv.simplified, rho * (v - lam.diff(x)))
    assert same(dlam.simplified, el(SEED_CONTINUUM, lam))
    assert same(dlam.simplified, rho.diff(t) + (rho * v).diff(x))
    assert dv.forms_agree and dlam.forms_agree


def test_seed_particle_form_matches_a_hand_written_two_particle_lagrangian(seed):
    r = [sp.Function(f"r_{j}")(t) for j in range(2)]
    nu = sp.symbols("nu_0:2", positive=True)
    W, u = sp.Function("W"), sp.Dummy("u")
    Wp = [sp.Subs(sp.diff(W(u), u), u, (x - rj) / h) for rj in r]
    rho2 = sum(nu[j] * W((x - r[j]) / h) for j in range(2))
    L = (-eps(rho2) * rho2 + lam * rho2 * v.diff(x) + rho2 * v**2 / 2
         + lam / h * sum((v - r[j].diff(t)) * Wp[j] * nu[j] for j in range(2)))
    assert same(seed.fields.particle_density, L)
    assert same(seed.fields["v"].particle, el(L, v))
    assert same(seed.fields["lamda"].particle, el(L, lam))


def test_seed_particle_equation_matches_the_chain_rule(seed):
    (G,) = seed.particle.smoothed
    (expected,) = smoothed_euler_by_chain_rule(SEED_CONTINUUM)
    assert same(G, expected)
    w = sp.diff(rho * eps(rho), rho)
    assert same(G, nu_i * sp.diff(lam.diff(t) + v * lam.diff(x) - v**2 / 2 + w, x))
    assert seed.particle.rdot_free and seed.particle.rddot_free
    assert same(seed.particle.momentum[0], nu_i * lam.diff(x))


def test_the_chain_rule_check_can_fail(seed, polytrope):
    (expected,) = smoothed_euler_by_chain_rule(SEED_CONTINUUM)
    assert not same(polytrope.particle.smoothed[0], expected)
    assert not same(seed.fields["v"].simplified, rho * (v + lam.diff(x)))


def test_seed_meanings(seed):
    kinds = [m.kind for m in seed.field_meanings] + [seed.particle_meaning.kind]
    assert kinds == ["potential flow", "continuity", "kernel-smoothed Euler equation"]
    assert seed.field_meanings[0].solution == (v, lam.diff(x))


def test_polytrope_eos_from_definitions_and_parameters(polytrope):
    u = K * rho ** (gamma - 1) / (gamma - 1)
    L = -u * rho + lam * rho * v.diff(x) + rho * v**2 / 2 + lam * (rho.diff(t) + v * rho.diff(x))
    assert same(polytrope.fields.continuum_density, L)
    for name, f in (("v", v), ("lamda", lam)):
        assert same(polytrope.fields[name].simplified, el(L, f))
    (G,) = polytrope.particle.smoothed
    assert same(G, smoothed_euler_by_chain_rule(L)[0])
    w = K * gamma * rho ** (gamma - 1) / (gamma - 1)  # d(rho u)/drho by hand
    assert same(G, nu_i * sp.diff(lam.diff(t) + v * lam.diff(x) - v**2 / 2 + w, x))
    pm = polytrope.particle_meaning
    assert pm.kind == "kernel-smoothed Euler equation"
    assert same(pm.bernoulli, lam.diff(t) + lam.diff(x) ** 2 / 2 + w)


def test_without_the_kinetic_term_meanings_are_not_guessed(no_kinetic):
    L = -eps(rho) * rho + lam * rho * v.diff(x) + lam * (rho.diff(t) + v * rho.diff(x))
    assert same(no_kinetic.fields.continuum_density, L)
    dv, dlam = no_kinetic.fields["v"], no_kinetic.fields["lamda"]
    assert same(dv.simplified, el(L, v)) and same(dv.simplified, -rho * lam.diff(x))
    assert same(dlam.simplified, rho.diff(t) + (rho * v).diff(x))
    (G,) = no_kinetic.particle.smoothed
    assert same(G, smoothed_euler_by_chain_rule(L)[0])
    assert [m.kind for m in no_kinetic.field_meanings] == ["not recognised", "continuity"]
    assert no_kinetic.particle_meaning.kind == "not recognised"
    assert "not recognised" in no_kinetic.particle_meaning.text


def test_2d_seed_density_through_the_same_machinery():
    from lagrange2c.studies.beyond import seed_spec

    d = derive_continuum(seed_spec(2))
    vx, vy, lam2, rho2 = (sp.Function(n)(x, y, t) for n in ("v_x", "v_y", "lamda", "rho"))
    L = (-eps(rho2) * rho2 + lam2 * rho2 * (vx.diff(x) + vy.diff(y)) + rho2 * (vx**2 + vy**2) / 2
         + lam2 * (rho2.diff(t) + vx * rho2.diff(x) + vy * rho2.diff(y)))
    for name, f in (("v_x", vx), ("v_y", vy), ("lamda", lam2)):
        assert same(d.fields[name].simplified, el(L, f, (x, y, t)))
    for g, e in zip(d.particle.smoothed, smoothed_euler_by_chain_rule(L, (x, y))):
        assert same(g, e)
    assert [m.kind for m in d.field_meanings] == ["potential flow", "potential flow",
                                                  "continuity"]
    assert d.particle_meaning.kind == "kernel-smoothed Euler equation"


def test_markdown_has_one_section_per_variation(seed):
    text = markdown(seed)
    headings = [line for line in text.splitlines() if line.startswith("## ")]
    assert headings == ["## The Lagrangian density", "## δ$v$: potential flow",
                        "## δ$\\lambda$: continuity",
                        "## δrᵢ: kernel-smoothed Euler equation"]
    assert text.count("**Meaning:**") == 3


def test_api_derive_fields(seed):
    import lagrange2c

    d = lagrange2c.derive_fields(example("beyond_monaghan"))
    assert [m.kind for m in d.field_meanings] == [m.kind for m in seed.field_meanings]


def test_cli_derive_and_the_beyond_shortcut():
    code, out, err = run_cli("derive", example("beyond_monaghan"))
    assert code == 0, err
    assert "## δ$\\lambda$: continuity" in out and "**Meaning:** potential flow" in out
    code, out2, err = run_cli("derive", "--beyond")
    assert code == 0, err
    assert out2.replace(str(example("beyond_monaghan")), "") == out.replace(
        str(example("beyond_monaghan")), "")


# ---------------------------------------------------------------------------------------
# bad input: one line naming the file and the key (and the expression or name)
BASE = """\
name = "c"
dimension = 1
[parameters]
K = 1.0
[continuum]
fields = {fields}
lagrangian_density = "{density}"
"""
SEED = ("-epsilon(rho)*rho + lamda*rho*diff(v, x) + rho*v**2/2"
        " + lamda/h*sum_particles((v - rdot)*Wprime((x - r)/h)*nu)")


def bad(density=SEED, fields='["v", "lamda"]', text=None):
    text = text or BASE.format(fields=fields, density=density)
    with pytest.raises(SpecError) as info:
        loads_continuum_spec(text, "c.toml")
    message = str(info.value)
    assert "\n" not in message and message.startswith("c.toml: "), message
    return message


@pytest.mark.parametrize("density, fragments", [
    ("w*rho", ("[continuum] lagrangian_density", "unknown name 'w'")),
    ("rho*diff(v, s)*lamda", ("unknown name 's'",)),
    ("rho*diff(v, y)*lamda", ("unknown name 'y'", "a 1D spec has only x, t")),
    ("rho*diff(v, K)*lamda", ("diff(v(x, t), K)", "'K' is not a variable", "x, t")),
    ("rho*diff(v, 2)*lamda", ("'2' is not a variable",)),
    ("rho*diff(v)*lamda", ("diff takes 2 or more arguments",)),
    ("v*lamda*r", ("'r' (a particle's position) is used outside sum_particles",)),
    ("v*lamda*W(x/h)", ("'W' is used outside sum_particles",)),
    ("lamda*sum_particles(v*W((r - x)/h)*nu)", ("kernel argument must be (x - r)/h",)),
    ("lamda*sum_particles(v*W((x - r)/h))", ("proportional to nu",)),
    ("lamda*sum_particles(v*W((x - r)/h)**2*nu)", ("linear in W",)),
    ("lamda*sum_particles(v*rdot*W((x - r)/h)*nu)", ("rdot may multiply only Wprime",)),
    ("lamda*sum_particles(v*r*nu)", ("r may appear only in the kernel argument",)),
    ("lamda*diff(sum_particles(v*W((x - r)/h)*nu), x)", ("cannot be differentiated",)),
    ("lamda*sum_particles(sum_particles(v*W((x - r)/h)*nu))", ("cannot be nested",)),
    ("rho*v**2", ("field 'lamda' does not appear in the density", "'rho*v**2'")),
    ("__import__('os')", ("unknown function '__import__'",)),
])
def test_bad_density(density, fragments):
    message = bad(density)
    for f in fragments:
        assert f in message, message


@pytest.mark.parametrize("fields, fragments", [
    ("[]", ("[continuum] fields", "at least one field")),
    ('"v"', ("[continuum] fields", "must be an array of names")),
    ('["v", "lambda"]', ("'lambda' is a keyword", "lamda")),
    ('["v", "rho"]', ("'rho' is a reserved name",)),
    ('["v", "K"]', ("'K' is already defined in [parameters]",)),
    ('["v", "v"]', ("'v' is already defined",)),
    ('["v", "diff"]', ("'diff' is the name of a function",)),
])
def test_bad_fields(fields, fragments):
    message = bad(fields=fields)
    for f in fragments:
        assert f in message, message


def test_bad_tables():
    assert "[continuum] fields: missing" in bad(text='name = "c"\ndimension = 1\n[continuum]\n'
                                                     'lagrangian_density = "rho"\n')
    assert "[continuum] lagrangian_density: missing" in bad(
        text='name = "c"\ndimension = 1\n[continuum]\nfields = ["v"]\n')
    assert "unknown key 'density' in [continuum]" in bad(
        text='name = "c"\ndimension = 1\n[continuum]\nfields = ["v"]\ndensity = "v"\n')
    assert "missing table [continuum]" in bad(text='name = "c"\ndimension = 1\n')
    assert "unknown key 'kernel' at top level" in bad(
        text=BASE.format(fields='["v", "lamda"]', density=SEED) + "[kernel]\nname = \"x\"\n")


def test_sums_are_1d_only():
    text = BASE.format(fields='["v", "lamda"]', density="lamda*sum_particles(v*W((x - r)/h)*nu)")
    with pytest.raises(NotSupportedError, match="c.toml: .*lagrangian_density: .*1D only"):
        loads_continuum_spec(text.replace("dimension = 1", "dimension = 2"), "c.toml")


def test_a_second_time_derivative_of_rho_is_refused_when_deriving():
    spec = loads_continuum_spec(BASE.format(fields='["lamda"]', density="lamda*diff(rho, t, t)"),
                                "c.toml")
    with pytest.raises(NotSupportedError, match="c.toml: .*particle acceleration"):
        derive_continuum(spec)


def test_particle_specs_refuse_continuum_and_diff():
    text = BASE.format(fields='["v", "lamda"]', density=SEED)
    with pytest.raises(NotSupportedError, match=r"c.toml: \[continuum\]: .*lagrange2c derive"):
        loads_spec(text, "c.toml")
    with pytest.raises(SpecError, match="unknown function 'diff'"):
        parse_expression("diff(rho, x)", {"rho": sp.Symbol("rho"), "x": x})


def test_cli_errors_are_one_line_with_exit_code_2(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(BASE.format(fields='["v", "lamda"]', density="rho*diff(v, K)*lamda"))
    code, out, err = run_cli("derive", path)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1, err
    assert lines[0].startswith(f"lagrange2c: error: {path}: [continuum] lagrangian_density: ")
    assert "'K' is not a variable" in lines[0]
    code, _, err = run_cli("emit", example("beyond_monaghan"), "-o", tmp_path)
    assert code == 2 and "lagrange2c derive" in err and len(err.strip().splitlines()) == 1
    code, _, err = run_cli("derive", example("beyond_monaghan"), "--beyond")
    assert code == 2 and "not both" in err


def test_3d_seed_density_particle_equation_by_the_chain_rule():
    from lagrange2c.studies.beyond import seed_spec

    spec = seed_spec(3)
    d = derive_continuum(spec)
    z = sp.Symbol("z", real=True)
    L = d.fields.continuum_density
    for g, e in zip(d.particle.smoothed, smoothed_euler_by_chain_rule(L, (x, y, z))):
        assert same(g, e)
    assert [m.kind for m in d.field_meanings] == ["potential flow"] * 3 + ["continuity"]
    assert d.particle_meaning.kind == "kernel-smoothed Euler equation"


def test_a_mixed_derivative_of_rho_and_no_recognisable_meaning():
    """rho_xt couples the particle's velocity; delta r_i must still equal the chain rule."""
    text = BASE.format(fields='["phi", "psi"]', density="diff(phi, t)**2/2 - K**2*diff(phi, x)**2/2"
                       " + rho*psi**2 - psi*diff(rho, x, t)*phi")
    d = derive_continuum(loads_continuum_spec(text, "c.toml"))
    phi, psi = (sp.Function(n)(x, t) for n in ("phi", "psi"))
    L = (phi.diff(t) ** 2 / 2 - K**2 * phi.diff(x) ** 2 / 2 + rho * psi**2
         - psi * rho.diff(x, t) * phi)
    assert same(d.fields["phi"].simplified, el(L, phi))
    assert same(d.fields["psi"].simplified, el(L, psi))
    assert same(d.particle.smoothed[0], smoothed_euler_by_chain_rule(L)[0])
    assert d.particle.rdot_free and d.particle.rddot_free
    assert [m.kind for m in d.field_meanings] == ["not recognised", "algebraic constraint"]
    assert d.particle_meaning.kind == "not recognised"
