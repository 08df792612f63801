"""Derivatives through the artificial dissipation (issue 18): the tangent model J v and
the adjoint w^T J of a model with Monaghan's viscosity (Rosswog's limited
reconstruction), Price's conductivity and the Morris-Monaghan switch, on adaptive h.
J v is checked against central differences of the 30-digit evaluation of the derived
passes (verify.check.sympy_reference: the primal equations, nothing of the
differentiation), and at a kink against the documented convention
(docs/sensitivities.md, Kinks: the mean of the one-sided derivatives)."""

from dataclasses import replace

import numpy as np
import pytest

from lagrange2c import api
from lagrange2c.front.builder import SpecBuilder
from lagrange2c.ir.model import Simulation
from lagrange2c.simulate.scene_inputs import dissipation_from
from lagrange2c.verify.check import sympy_reference

# the Sod scene's scheme (simulate/scenes/sod.py) on an open 1D set of a few particles
SCHEME = {"viscosity": {"alpha": 1.0, "beta": 2.0, "reconstruction": "limited_linear"},
          "conductivity": {"alpha": 1.0},
          "switch": {"kind": "morris_monaghan", "alpha_min": 0.1}}
STATE = ("x", "vx", "A", "alpha")  # what the tangent moves (alpha: with the switch)
RATES = ("rho", "drho_dt", "ax", "h", "dA_dt", "dalpha_dt")  # what it is checked on


def state_of(model):
    return STATE if "switch" in model.spec.name or model.spec.name == "diss_1d" else STATE[:3]


def rates_of(model):
    return RATES if len(state_of(model)) == 4 else RATES[:5]


def dissipative(name="diss_1d", scheme=SCHEME):
    spec = SpecBuilder(name, 1, "rho*v2/2 - rho*u", {"u": "A*rho**(gamma - 1)/(gamma - 1)"},
                       {"gamma": 1.4}, "wendland_c4", smoothing="adaptive", eta=1.1,
                       fields=["A"]).spec()
    spec = replace(spec, smoothing=replace(spec.smoothing, tolerance=1e-14))
    return api.Model(replace(spec, simulation=Simulation(dissipation_from(scheme), heat_field="A")))


def state(n=9, seed=0, v=None):
    """A compressing, unevenly spaced row of particles (every pair approaching a little
    differently, away from the limiter's and the minimum's kinks)."""
    rng = np.random.default_rng(seed)
    x = np.sort((np.arange(n) + rng.uniform(-0.3, 0.3, n)) / n)
    vx = -0.8 * (x - 0.5) + 0.1 * rng.normal(size=n) if v is None else v(x)
    return {"x": x, "vx": vx, "m": rng.uniform(0.8, 1.2, n) / n, "h": np.full(n, 1.5 / n),
            "A": rng.uniform(0.8, 1.2, n), "alpha": rng.uniform(0.1, 1.0, n)}


def reference(model, s):
    st = {"x": s["x"][:, None], "v": s["vx"][:, None], "m": s["m"], "h": s["h"],
          "fields": fields_of(model, s)}
    out = sympy_reference(model.derivation, st)
    return {k: out[k] for k in rates_of(model)}


def central(f, s, direction, eps):
    """Central difference of f along ``direction``: O(eps^2), 1e-12 at eps = 1e-6 in
    30-digit arithmetic (rounding 1e-24)."""
    p, q = (f({**s, **{k: s[k] + e * direction[k] for k in direction}}) for e in (eps, -eps))
    return {k: (p[k] - q[k]) / (2 * eps) for k in p}


_DERIVED: dict = {}


def derived(model, kind):
    """api.tangent / api.adjoint of ``model``, built once (each is a derivation and a CSE)."""
    key = (model.spec.name, kind)
    if key not in _DERIVED:
        _DERIVED[key] = (api.tangent if kind == "tangent" else api.adjoint)(model)
    return _DERIVED[key]


def fields_of(model, s):
    return {k: s[k] for k in state_of(model)[2:]}


def tangent_of(model, s, direction):
    tangent = derived(model, "tangent")
    fields = {**fields_of(model, s), **{f"{k}_dot": direction[k] for k in state_of(model)}}
    out = tangent.evaluate(s["x"][:, None], s["vx"][:, None], s["m"], s["h"], fields=fields,
                           threads=1, h_tolerance=1e-14)
    return {k: out[f"{k}_dot"] for k in rates_of(model)}


def worst(computed, reference):
    return {k: float(np.max(np.abs(computed[k] - reference[k])) / np.max(np.abs(reference[k])))
            for k in reference}


@pytest.fixture(scope="module")
def model():
    return dissipative()


@pytest.mark.slow
def test_the_tangent_through_viscosity_limiter_conductivity_and_switch_matches_30_digit_differences(model):
    s = state()
    rng = np.random.default_rng(1)
    direction = {k: rng.normal(size=len(s["x"])) for k in STATE}
    assert state_of(model) == STATE
    fd = central(lambda t: reference(model, t), s, direction, 1e-6)
    err = worst(tangent_of(model, s, direction), fd)
    assert max(err.values()) < 1e-8, err
    assert min(np.max(np.abs(fd[k])) for k in RATES) > 1e-3  # every rate moves
    # the switch's alpha enters the force only through the viscosity: its tangent alone
    # moves the acceleration (the viscosity is differentiated, not left out)
    only_alpha = {k: (direction[k] if k == "alpha" else 0 * direction[k]) for k in STATE}
    assert np.max(np.abs(tangent_of(model, s, only_alpha)["ax"])) > 1e-3


def dot_product(model, s, seed):
    rng = np.random.default_rng(seed)
    n = len(s["x"])
    v = {k: rng.normal(size=n) for k in state_of(model)}
    w = {k: rng.normal(size=n) for k in rates_of(model)}
    jv = tangent_of(model, s, v)
    fields = {**fields_of(model, s), **{f"{k}_bar": w[k] for k in rates_of(model)}}
    jtw = derived(model, "adjoint").evaluate(s["x"][:, None], s["vx"][:, None], s["m"], s["h"], fields=fields,
                                      threads=1, h_tolerance=1e-14)
    return (sum(float(np.dot(w[k], jv[k])) for k in w),
            sum(float(np.dot(jtw[f"{k}_bar"], v[k])) for k in v))


@pytest.mark.slow  # (~25 s: the tangent and adjoint models' derivation and CSE)
def test_the_adjoint_through_the_dissipation_is_the_transpose_of_its_tangent(model):
    lhs, rhs = dot_product(model, state(seed=2), seed=3)
    assert abs(lhs - rhs) <= 1e-12 * abs(lhs) and abs(lhs) > 1


@pytest.mark.slow
def test_at_rest_every_kink_and_the_limiters_floor_give_finite_transposed_derivatives(model):
    """v = 0: every pair at w = 0 (the kinks of min(w, 0) and of the limiter's clip) and the
    velocity gradients 0, so the limiter divides by its floor max(1e-300, (s_i + s_j)^2),
    whose square underflows (the tangent was NaN there before forward.FlooredInverse)."""
    s = state(seed=8, v=np.zeros_like)
    lhs, rhs = dot_product(model, s, seed=9)
    assert np.isfinite(lhs) and abs(lhs - rhs) <= 1e-12 * abs(lhs) and abs(lhs) > 1


CLASSIC = {"viscosity": {"alpha": 1.0, "beta": 2.0}, "conductivity": {"alpha": 1.0}}


@pytest.mark.slow
def test_at_a_kink_the_derivative_is_the_mean_of_the_one_sided_ones():
    """Particles 3 and 4 move together, so their approach speed w is 0: the viscosity's
    min(w, 0) has a kink there.  The tangent takes Heaviside(0) = 1/2, the mean of the
    one-sided derivatives (each from 30-digit one-sided differences), which differ."""
    model = dissipative("diss_kink_1d", CLASSIC)

    def v(x):
        vx = -0.8 * (x - 0.5) + 0.1 * np.random.default_rng(5).normal(size=len(x))
        vx[4] = vx[3]
        return vx

    s = state(seed=4, v=v)
    n = len(s["x"])
    direction = {k: np.zeros(n) for k in state_of(model)}
    direction["vx"][3] = 1.0  # opens or closes the pair (3, 4) by the sign of e
    f0 = reference(model, s)

    def one_sided(e):  # Richardson on (f(e) - f(0))/e: O(e^2)
        def d(e):
            f = reference(model, {**s, "vx": s["vx"] + e * direction["vx"]})
            return {k: (f[k] - f0[k]) / e for k in f}

        half, full = d(e / 2), d(e)
        return {k: 2 * half[k] - full[k] for k in full}

    right, left = one_sided(1e-6), one_sided(-1e-6)
    mean = {k: (right[k] + left[k]) / 2 for k in right}
    got = tangent_of(model, s, direction)
    got, mean, right, left = ({"ax": f["ax"]} for f in (got, mean, right, left))
    assert worst(got, mean)["ax"] < 1e-8
    assert np.max(np.abs(right["ax"] - left["ax"])) > 1e-2 * np.max(np.abs(mean["ax"]))  # a real kink
    assert worst(got, right)["ax"] > 1e-3 and worst(got, left)["ax"] > 1e-3
    lhs, rhs = dot_product(model, s, seed=6)  # and the adjoint takes the same derivative
    assert abs(lhs - rhs) <= 1e-12 * abs(lhs)


@pytest.mark.slow
def test_the_sensitivities_to_gamma_and_the_viscosity_alpha_match_30_digit_differences():
    """d(rates)/d(gamma) and d/d(viscosity_alpha) of one evaluation through the plain
    viscosity and conductivity, against the 30-digit passes at gamma +- e and alpha +- e
    (both run-time parameters, so one derivation serves every value)."""
    scheme = {**CLASSIC, "runtime_parameters": ["viscosity_alpha"]}
    plain = dissipative("diss_sens_1d", scheme)
    spec = replace(plain.spec, runtime_parameters=("gamma",))
    plain = api.Model(spec)
    sensitive = api.Model(replace(spec, sensitivities=("gamma", "viscosity_alpha")))
    s = state(seed=7)
    out = sensitive.evaluate(s["x"][:, None], s["vx"][:, None], s["m"], s["h"], fields={"A": s["A"]},
                             threads=1, h_tolerance=1e-14)
    st = {"x": s["x"][:, None], "v": s["vx"][:, None], "m": s["m"], "h": s["h"], "fields": {"A": s["A"]}}
    for name, value in (("gamma", 1.4), ("viscosity_alpha", 1.0)):
        ref = [sympy_reference(plain.derivation, st, {name: value + e}) for e in (1e-6, -1e-6)]
        fd = {k: (ref[0][k] - ref[1][k]) / 2e-6 for k in ("rho", "drho_dt", "ax", "h", "dA_dt")}
        got = {k: out[f"d{k}_d{name}"] for k in ("ax", "dA_dt")}
        assert max(worst(got, {k: fd[k] for k in got}).values()) < 1e-8, name
        assert np.max(np.abs(fd["ax"])) > 1e-3 and np.max(np.abs(fd["dA_dt"])) > 1e-3
    assert np.max(np.abs(fd["rho"])) == 0  # the viscosity does not reach the density


@pytest.mark.slow
@pytest.mark.parametrize("dim", [2, 3])
def test_in_2d_and_3d_the_tangent_matches_30_digit_differences_and_the_adjoint_is_its_transpose(dim):
    """The same scheme in 2D and 3D: the limiter's slopes project the velocity gradient
    tensor on r_ij, the reconstruction's moment matrix is inverted; 9 (2D) or 12 (3D)
    jittered particles."""
    from lagrange2c.verify.check import random_state

    spec = SpecBuilder(f"diss_{dim}d", dim, "rho*v2/2 - rho*u", {"u": "A*rho**(gamma - 1)/(gamma - 1)"},
                       {"gamma": 1.4}, "wendland_c4", smoothing="adaptive", eta=1.1, fields=["A"]).spec()
    spec = replace(spec, smoothing=replace(spec.smoothing, tolerance=1e-14))
    model = api.Model(replace(spec, simulation=Simulation(dissipation_from(SCHEME), heat_field="A")))
    st = random_state(model.spec, 9 if dim == 2 else 12, seed=3, spread=0.3)
    rng = np.random.default_rng(4)
    axes = "xyz"[:dim]
    n, state_names = len(st["m"]), (*axes, *(f"v{a}" for a in axes), "A", "alpha")
    rates = ("rho", "drho_dt", *(f"a{a}" for a in axes), "h", "dA_dt", "dalpha_dt")
    base = {a: st["x"][:, k] for k, a in enumerate(axes)}
    base |= {"A": st["fields"]["A"], "alpha": rng.uniform(0.1, 1, n)}
    v = -0.8 * (st["x"] - 0.5) + 0.1 * rng.normal(size=(n, dim))  # compressing
    base |= {f"v{a}": v[:, k] for k, a in enumerate(axes)}
    d = {k: rng.normal(size=n) for k in state_names}

    def columns(c, keys):
        return np.stack([c[k] for k in keys], axis=1)

    def ref(e):
        c = {k: base[k] + e * d[k] for k in state_names}
        out = sympy_reference(model.derivation, {"x": columns(c, axes), "v": columns(c, [f"v{a}" for a in axes]),
                                                 "m": st["m"], "h": st["h"],
                                                 "fields": {"A": c["A"], "alpha": c["alpha"]}})
        return {k: out[k] for k in rates}

    p, q = ref(1e-6), ref(-1e-6)
    fd = {k: (p[k] - q[k]) / 2e-6 for k in rates}
    x, vel = columns(base, axes), columns(base, [f"v{a}" for a in axes])
    fields = {"A": base["A"], "alpha": base["alpha"]}
    jv = api.tangent(model).evaluate(x, vel, st["m"], st["h"], threads=1, h_tolerance=1e-14,
                                     fields={**fields, **{f"{k}_dot": d[k] for k in state_names}})
    err = worst({k: jv[f"{k}_dot"] for k in rates}, fd)
    assert max(err.values()) < 1e-8, err
    assert min(np.max(np.abs(fd[k])) for k in rates) > 1e-3
    w = {k: rng.normal(size=n) for k in rates}
    jtw = api.adjoint(model).evaluate(x, vel, st["m"], st["h"], threads=1, h_tolerance=1e-14,
                                      fields={**fields, **{f"{k}_bar": w[k] for k in rates}})
    lhs = sum(float(np.dot(w[k], jv[f"{k}_dot"])) for k in rates)
    rhs = sum(float(np.dot(jtw[f"{k}_bar"], d[k])) for k in state_names)
    assert abs(lhs - rhs) <= 1e-12 * abs(lhs)
