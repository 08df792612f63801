"""Issue-3 families: adaptive h with derived grad-h terms, fields, velocity-dependent
Lagrangians with a mass matrix, pair potentials, and the outputs users need."""

import numpy as np
import pytest
from conftest import ADAPTIVE_H, PRESSURE_ENTROPY_2D, example

from lagrange2c.api import load, loads
from lagrange2c.derive.variation import derive
from lagrange2c.emit.codegen import emit
from lagrange2c.errors import EvaluationError, StateError
from lagrange2c.optimise.passes import optimise
from lagrange2c.run.jit import build
from lagrange2c.run.runtime import CompiledModel
from lagrange2c.verify.check import minimum_particles, random_state, relative_difference
from lagrange2c.verify.reference import explicit_equations


def adaptive(d, kernel="cubic_spline", eta=1.2, extra=""):
    return loads(f"""
name = "adaptive_{d}d_{kernel}"
dimension = {d}
[lagrangian]
density = "rho*v2/2 - rho*u"
[lagrangian.definitions]
u = "K*rho**(gamma - 1)/(gamma - 1)"
[parameters]
K = 1.3
gamma = 1.6
[kernel]
name = "{kernel}"
[smoothing]
mode = "adaptive"
eta = {eta}
tolerance = 1e-14
{extra}""")


def irregular_state(model, n, seed):
    st = random_state(model.spec, n, seed=seed, spread=0.35)
    rng = np.random.default_rng(seed)
    st["m"] = st["m"] * rng.uniform(0.5, 2.0, n)  # strongly unequal masses: Omega far from 1
    return st


ADAPTIVE = {1: adaptive(1), 2: adaptive(2), 3: adaptive(3, eta=1.0)}  # 3D: few particles


@pytest.mark.parametrize("d", [1, 2, pytest.param(3, marks=pytest.mark.slow)])  # (3D: ~10 s, under -m slow)
def test_adaptive_matches_explicit_lagrangian_with_h_resolved(d):
    model = ADAPTIVE[d]
    n = max(6, minimum_particles(model.spec) + 2)
    st = irregular_state(model, n, seed=d)
    out = model.evaluate(st["x"], st["v"], st["m"], st["h"], h_tolerance=1e-14)
    assert np.abs(out["omega"] - 1).max() > 0.2  # a real grad-h test
    ref = explicit_equations(model.spec, st["x"], st["v"], st["m"], st["h"])
    diff = relative_difference(out, ref)
    assert max(diff.values()) < 1e-10, diff

    # negative control: the Omega = 1 variant (h held fixed in the variation) must fail
    eqs = optimise(derive(model.spec, constrained_h=False).equations)
    src = emit(eqs)
    wrong = CompiledModel(eqs, build(eqs.name, src.files(), src.cdef, main=f"{eqs.name}.c"))
    bad = wrong.evaluate(st["x"], st["v"], st["m"], st["h"], h_tolerance=1e-14)
    assert relative_difference(bad, ref)["a"] > 1e-2


def test_h_solve_satisfies_the_constraint_and_conserves():
    model = ADAPTIVE[3]
    st = random_state(model.spec, 1500, seed=3)
    out = model.evaluate(st["x"], st["v"], st["m"], st["h"] * 1.7)  # a poor initial guess
    eta = 1.0
    assert np.abs(out["h"] / (eta * (st["m"] / out["rho"]) ** (1 / 3)) - 1).max() < 1e-13
    m = st["m"]
    force = m[:, None] * out["a"]
    assert np.abs(force.sum(axis=0)).max() < 1e-13 * np.abs(force).sum()
    power = (m * (st["v"] * out["a"]).sum(axis=1)).sum()
    heating = (m * out["du_dt"]).sum()
    assert abs(power + heating) < 1e-12 * abs(power)


def test_tolerance_is_honoured_and_overridable():
    model = ADAPTIVE[2]
    st = random_state(model.spec, 400, seed=8)
    loose = model.evaluate(st["x"], st["v"], st["m"], st["h"], h_tolerance=1e-4)
    tight = model.evaluate(st["x"], st["v"], st["m"], st["h"], h_tolerance=1e-14)
    err_loose = np.abs(loose["h"] / tight["h"] - 1).max()
    assert 1e-12 < err_loose < 1e-3


def test_unconverged_h_is_a_clear_error():
    model = ADAPTIVE[3]
    # two isolated particles: no h can satisfy h = eta (m/rho)^(1/3)
    x = np.array([[0.0, 0, 0], [100.0, 0, 0]])
    with pytest.raises(EvaluationError, match="did not converge .particle 0"):
        model.evaluate(x, np.zeros((2, 3)), np.ones(2), np.ones(2))


def test_an_evaluation_error_names_the_spec_file():
    model = load(example("adaptive_polytrope_3d"))
    x = np.array([[0.0, 0, 0], [100.0, 0, 0]])
    with pytest.raises(EvaluationError) as info:
        model.evaluate(x, np.zeros((2, 3)), np.ones(2), np.ones(2))
    assert str(info.value).startswith(f"{example('adaptive_polytrope_3d')}: ")


FIELDS = load(example("entropy_gas_1d"))


def test_fields_enter_the_lagrangian():
    st = random_state(FIELDS.spec, 8, seed=4, spread=0.3)
    A = np.random.default_rng(0).uniform(0.5, 2.0, 8)
    out = FIELDS.evaluate(st["x"], st["v"], st["m"], st["h"], {"A": A}, h_tolerance=1e-14)
    ref = explicit_equations(FIELDS.spec, st["x"], st["v"], st["m"], st["h"], {"A": A})
    assert max(relative_difference(out, ref).values()) < 1e-10
    np.testing.assert_allclose(out["pressure"], A * out["rho"] ** 1.4, rtol=1e-13)
    with pytest.raises(StateError, match="missing per-particle field 'A'"):
        FIELDS.evaluate(st["x"], st["v"], st["m"], st["h"])


ROTATING = load(example("rotating_frame_2d"))
SCALED = loads("""
name = "scaled_kinetic_2d"
dimension = 2
[lagrangian]
density = "rho*(1 + rho/3)*v2/2 - rho*u - rho*g*x*y"
[lagrangian.definitions]
u = "rho**(2/5)/(2/5)"
[parameters]
g = 0.7
[kernel]
name = "quintic_spline"
""")


@pytest.mark.parametrize("model", [ROTATING, SCALED], ids=lambda m: m.name)
def test_velocity_dependent_lagrangians_match_explicit(model):
    st = random_state(model.spec, 6, seed=12, spread=0.3)
    out = model.evaluate(st["x"], st["v"], st["m"], st["h"])
    ref = explicit_equations(model.spec, st["x"], st["v"], st["m"], st["h"])
    assert max(relative_difference(out, ref).values()) < 1e-12


def test_rotating_frame_gives_coriolis_and_centrifugal():
    x = np.array([[0.3, -0.2]])
    v = np.array([[0.1, 0.4]])
    out = ROTATING.evaluate(x, v, np.ones(1), np.full(1, 0.1))
    om = 0.5
    expected = [2 * om * v[0, 1] + om**2 * x[0, 0], -2 * om * v[0, 0] + om**2 * x[0, 1]]
    np.testing.assert_allclose(out["a"][0], expected, rtol=1e-14)
    # canonical momentum m (v + Om x r) is an output here
    np.testing.assert_allclose([out["px"][0], out["py"][0]],
                               [v[0, 0] - om * x[0, 1], v[0, 1] + om * x[0, 0]], rtol=1e-14)


def test_rotating_frame_orbit_matches_the_analytic_solution():
    """A free particle moves on a straight line in the inertial frame; seen from the
    rotating frame that is r(t) = R(-Om t) (r0_in + v0_in t).  RK4 through the C."""
    om, dt, steps = 0.5, 0.005, 400
    x, v = np.array([0.3, -0.2]), np.array([0.1, 0.4])
    m, h = np.ones(1), np.full(1, 0.1)

    def accel(x, v):
        return ROTATING.evaluate(x[None], v[None], m, h)["a"][0]

    y = np.concatenate([x, v])
    f = lambda y: np.concatenate([y[2:], accel(y[:2], y[2:])])  # noqa: E731
    for _ in range(steps):
        k1 = f(y)
        k2 = f(y + dt / 2 * k1)
        k3 = f(y + dt / 2 * k2)
        k4 = f(y + dt * k3)
        y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    t = dt * steps
    v_in = v + om * np.array([-x[1], x[0]])
    r_in = x + v_in * t
    c, s = np.cos(-om * t), np.sin(-om * t)
    exact = np.array([c * r_in[0] - s * r_in[1], s * r_in[0] + c * r_in[1]])
    assert np.abs(y[:2] - exact).max() < 1e-9


def test_rotating_frame_conserves_the_jacobi_energy_rate():
    st = random_state(ROTATING.spec, 300, seed=2)
    out = ROTATING.evaluate(st["x"], st["v"], st["m"], st["h"])
    m = st["m"]
    # dE/dt = sum m v.a_inertial-part ... checked via the Hamiltonian: sum p.v - L
    # For this L, dE/dt = sum m (v - Om x r) . (a - centrifugal) + sum m du/dt must vanish
    om = 0.5
    cen = om**2 * st["x"]
    rate = (m * (st["v"] * (out["a"] - cen)).sum(axis=1)).sum() + (m * out["du_dt"]).sum()
    assert abs(rate) < 1e-12 * (m * np.abs(st["v"] * out["a"]).sum(axis=1)).sum()


def test_singular_mass_matrix_is_rejected():
    from lagrange2c.errors import NotSupportedError

    with pytest.raises(NotSupportedError, match="mass matrix"):
        loads("""
name = "bad"
dimension = 1
[lagrangian]
density = "rho*vx - rho**2"
[kernel]
name = "cubic_spline"
""").equations


BLOB = load(example("self_gravitating_blob_3d"))
REPULSION = loads("""
name = "repulsion_2d"
dimension = 2
[lagrangian]
density = "rho*v2/2 - rho*u"
[lagrangian.definitions]
u = "rho**(2/5)/(2/5)"
[parameters]
k = 0.01
r0 = 0.3
[kernel]
name = "cubic_spline"
[[pair_potentials]]
name = "wall"
potential = "k*m_i*m_j*(r0 - r)**2/r0**2"
range = 0.3
""")


@pytest.mark.parametrize("model", [BLOB, REPULSION], ids=lambda m: m.name)
def test_pair_potentials_match_explicit_and_conserve_momentum(model):
    n = max(6, minimum_particles(model.spec))
    st = random_state(model.spec, n, seed=7, spread=0.3)
    out = model.evaluate(st["x"], st["v"], st["m"], st["h"], h_tolerance=1e-14)
    ref = explicit_equations(model.spec, st["x"], st["v"], st["m"], st["h"])
    assert max(relative_difference(out, ref).values()) < 1e-10
    big = random_state(model.spec, 300, seed=1)
    res = model.evaluate(big["x"], big["v"], big["m"], big["h"])
    force = big["m"][:, None] * res["a"]
    assert np.abs(force.sum(axis=0)).max() < 1e-13 * np.abs(force).sum()


def test_self_gravity_energy_is_the_pair_sum():
    st = random_state(BLOB.spec, 200, seed=5)
    out = BLOB.evaluate(st["x"], st["v"], st["m"], st["h"])
    x, m = st["x"], st["m"]
    r = np.sqrt(((x[:, None] - x[None]) ** 2).sum(-1))
    iu = np.triu_indices(len(m), 1)
    direct = -(m[:, None] * m[None] / np.sqrt(r**2 + 0.05**2))[iu].sum()
    assert out["gravity_energy"].sum() == pytest.approx(direct, rel=1e-12)
    assert out["total_energy"] == pytest.approx(out["energy"].sum() + direct, rel=1e-12)


def test_totals():
    st = random_state(ROTATING.spec, 50, seed=1)
    out = ROTATING.evaluate(st["x"], st["v"], st["m"], st["h"])
    np.testing.assert_allclose(out["total_momentum"], [out["px"].sum(), out["py"].sum()])
    assert out["total_energy"] == pytest.approx(out["energy"].sum())


PRESSURE_ENTROPY = PRESSURE_ENTROPY_2D.format(name="pressure_entropy_2d") + ADAPTIVE_H


def test_weighted_interpolant_matches_explicit_lagrangian():
    # pressure-entropy SPH (Saitoh & Makino 2013; Hopkins 2013): the interpolant is
    # y_i = sum_j m_j A_j^(1/gamma) W_ij (= P_i^(1/gamma)), u_i = A_i^(1/gamma) y_i^(gamma-1)/(gamma-1),
    # h_i = eta (m_i A_i^(1/gamma)/y_i)^(1/d); the explicit N-particle Lagrangian is
    # differentiated with the same weights, nothing else shared
    model = loads(PRESSURE_ENTROPY)
    n = minimum_particles(model.spec) + 4
    st = irregular_state(model, n, seed=5)
    st["fields"]["A"] = np.random.default_rng(5).uniform(0.3, 3.0, n)  # strong entropy contrast
    out = model.evaluate(st["x"], st["v"], st["m"], st["h"], fields=st["fields"],
                         h_tolerance=1e-14)
    ref = explicit_equations(model.spec, st["x"], st["v"], st["m"], st["h"], st["fields"])
    diff = relative_difference(out, ref)
    assert max(diff.values()) < 1e-10, diff
    g = 5 / 3
    assert np.allclose(out["pressure"], out["rho"] ** g, rtol=1e-12)  # P = y^gamma
    # the weight changes the forces: the unweighted model (same u) differs at O(1)
    plain = loads(PRESSURE_ENTROPY.replace('weight = "A**(1/gamma)"\n', ""))
    off = plain.evaluate(st["x"], st["v"], st["m"], st["h"], fields=st["fields"],
                         h_tolerance=1e-14)
    assert relative_difference(off, ref)["a"] > 0.1
    # and with equal A the weighted model is the standard one with rho = A^(1/g) * mass density
    same = {"A": np.full(n, 2.0)}
    o1 = model.evaluate(st["x"], st["v"], st["m"], st["h"], fields=same, h_tolerance=1e-14)
    std = loads(PRESSURE_ENTROPY.replace('weight = "A**(1/gamma)"\n', "").replace(
        'u = "A**(1/gamma)*rho**(gamma - 1)/(gamma - 1)"', 'u = "A*rho**(gamma - 1)/(gamma - 1)"'))
    o2 = std.evaluate(st["x"], st["v"], st["m"], st["h"], fields=same, h_tolerance=1e-14)
    assert np.allclose(o1["a"], o2["a"], rtol=1e-9, atol=1e-9 * np.abs(o2["a"]).max())
    assert np.allclose(o1["rho"], 2.0 ** (1 / g) * o2["rho"], rtol=1e-12)
    assert np.allclose(o1["pressure"], o2["pressure"], rtol=1e-10)
    assert np.allclose(o1["h"], o2["h"], rtol=1e-12)


def test_weight_uses_only_fields_and_parameters():
    from lagrange2c.errors import SpecError

    with pytest.raises(SpecError, match="weight"):
        loads(PRESSURE_ENTROPY.replace('weight = "A**(1/gamma)"', 'weight = "rho*A"'))
