"""Seed section 5 (lagrange2c.studies.beyond): independent checks of the field equations, the
particle-form multiplier term, the Bateman form, and the 1D potential-flow scheme."""

import numpy as np
import pytest
import sympy as sp
from sympy.calculus.euler import euler_equations

from lagrange2c.studies import beyond as B

x, t = sp.symbols("x t", real=True)
lam = sp.Function("lam")(x, t)
v = sp.Function("v")(x, t)
rho = sp.Function("rho")(x, t)
eps = sp.Function("eps")


def _el(L, f):
    eqs = euler_equations(L, [f], [x, t])
    return sp.S.Zero if not eqs else eqs[0].lhs


def _seed_continuum():
    return -eps(rho) * rho + lam * rho * v.diff(x) + rho * v**2 / 2 + lam * (rho.diff(t)
                                                                          + v * rho.diff(x))


def test_delta_v_is_v_equals_grad_lambda_where_rho_positive():
    e = sp.expand(_el(_seed_continuum(), v))
    # e = rho (v - lam_x): divide by rho > 0 and solve for v
    sol = sp.solve(sp.cancel(e / rho), v)
    assert sol == [lam.diff(x)]
    fe = B.field_equations(2)
    assert fe.forms_agree and sp.simplify(fe.dv_simplified - rho_sub(fe)) == 0


def rho_sub(fe):
    xs, lam_b, (v_b,), rho_b = B._fields(1)
    return rho_b * (v_b - lam_b.diff(B.X))


def test_delta_lambda_is_continuity():
    e = _el(_seed_continuum(), lam)
    assert sp.simplify(e - (rho.diff(t) + (rho * v).diff(x))) == 0
    fe = B.field_equations(2)
    xs, lam_b, (v_b,), rho_b = B._fields(1)
    assert sp.simplify(fe.dlam_simplified - (rho_b.diff(T_) + (rho_b * v_b).diff(B.X))) == 0
    assert fe.dlam_is_flux_divergence


T_ = B.T


def _cubic(q):
    q = np.abs(q)
    return (2 / 3) * np.where(q < 1, 1 - 1.5 * q**2 + 0.75 * q**3,
                              np.where(q < 2, 0.25 * (2 - q) ** 3, 0.0))


def _cubic_d(q):
    s, a = np.sign(q), np.abs(q)
    return (2 / 3) * s * np.where(a < 1, -3 * a + 2.25 * a**2,
                                  np.where(a < 2, -0.75 * (2 - a) ** 2, 0.0))


def test_particle_form_multiplier_equals_lambda_continuity_numerically():
    rng = np.random.default_rng(1)
    n, h = 40, 0.07
    r, rdot, nu = rng.uniform(0, 1, n), rng.normal(size=n), rng.uniform(0.5, 1.5, n) / n
    lam_f = lambda X: np.sin(3 * X) + X**2  # noqa: E731
    v_f = lambda X: np.cos(2 * X) + 0.3 * X  # noqa: E731
    dv_f = lambda X: -2 * np.sin(2 * X) + 0.3  # noqa: E731
    X = np.linspace(0.2, 0.8, 25)

    def rho_at(X, r):
        return (nu * _cubic((X[:, None] - r) / h) / h).sum(axis=1)  # 1D normalised W = f/h

    q = (X[:, None] - r) / h
    wp = _cubic_d(q) / h  # W'((x - r)/h) of the normalised kernel
    particle = lam_f(X) * rho_at(X, r) * dv_f(X) + lam_f(X) / h * (
        (v_f(X)[:, None] - rdot) * wp * nu).sum(axis=1)
    d = 1e-6  # central differences for rho_t (particles moved) and (rho v)_x
    rho_t = (rho_at(X, r + d * rdot) - rho_at(X, r - d * rdot)) / (2 * d)
    flux_x = (rho_at(X + d, r) * v_f(X + d) - rho_at(X - d, r) * v_f(X - d)) / (2 * d)
    continuum = lam_f(X) * (rho_t + flux_x)
    assert np.allclose(particle, continuum, rtol=1e-6, atol=1e-6 * np.abs(continuum).max())


def test_bateman_difference_is_a_total_derivative():
    bateman = -rho * (lam.diff(t) + v * lam.diff(x) - v**2 / 2 + eps(rho))
    diff = sp.expand(_seed_continuum() - bateman)
    for f in (v, lam, rho):
        assert sp.simplify(_el(diff, f)) == 0
    for d in (1, 2):
        assert all(e == 0 for e in B.bateman_equations(d).total_derivative_el)
    b2 = B.bateman_equations(2)
    assert all(c == 0 for c in b2.vorticity_on_shell)
    assert all(e == 0 for e in b2.euler_from_bernoulli)


def test_particle_variation_is_smoothed_grad_bernoulli_without_particle_velocity():
    pe = B.particle_equation(1)
    assert pe.matches_grad_bernoulli and pe.rdot_free and pe.rddot_free and pe.bateman_agrees


@pytest.fixture(scope="module")
def wave_runs():
    return {n: B.run_wave_potential(n) for n in (32, 64)}


def test_potential_scheme_sound_wave_speed_and_convergence(wave_runs):
    r32, r64 = wave_runs[32], wave_runs[64]
    assert abs(r64["phase_rel_error"]) < 1e-2
    assert abs(r64["amplitude_ratio"] - 1) < 1e-3
    order = np.log2(r32["vx_l1"] / r64["vx_l1"])
    assert order > 1.8, (r32["vx_l1"], r64["vx_l1"])
    assert r64["vx_l1"] < 2e-6


def test_potential_scheme_goes_through_the_pipeline():
    comp = B.compile_potential_flow(name="beyond_wave_potential", gamma=B.GAMMA_WAVE,
                                    K=1 / B.GAMMA_WAVE, rho_ref=1.0, box=(0.0, 1.0),
                                    corrected=True)
    names = [p.name for p in comp.equations.passes]
    assert names == ["density_pass", "gradient_pass", "bernoulli_pass"]
    n = 50
    xs = (np.arange(n) + 0.5) / n
    sim = B.PotentialFlow1D(comp, xs, 0.3 * xs, np.full(n, 1 / n), np.full(n, 1 / n))
    o = sim.out
    assert np.allclose(o["rho"], 1.0, atol=1e-12)  # quintic, h = dx: partition of unity
    # a linear potential (away from the periodic jump) has gradient 0.3 exactly (corrected)
    inner = (xs > 0.1) & (xs < 0.9)
    assert np.allclose(o["vpot"][inner], 0.3, atol=1e-12)
    assert np.allclose(o["dlam_dt"][inner], 0.3**2 / 2, atol=1e-12)


def test_the_seed_lagrangian_is_the_example_spec():
    spec = B.seed_spec(1)
    assert B.SEED_SPEC.name == "beyond_monaghan.toml" and spec.source == str(B.SEED_SPEC)
    assert spec.fields == ("v", "lamda") and "sum_particles" in spec.density_text
    L, *_ = B.lagrangian_particle_form(2)
    assert sp.simplify((L - B.particle_form(spec, 2)).doit()) == 0
