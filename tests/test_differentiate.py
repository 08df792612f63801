"""Forward-mode derivatives of one evaluation (issue 18, item 2): the sensitivities
d(rho, drho/dt, a, h)/d(parameter) of ``[outputs] sensitivities`` and the tangent
model's J v, each against central differences of the 30-digit written-out Lagrangian
(verify.reference, nothing shared with the derivation), Richardson-extrapolated."""

from dataclasses import replace

import numpy as np
import pytest
import sympy as sp

from lagrange2c import api
from lagrange2c.differentiate.sensitivities import SensitivityError, derivatives
from lagrange2c.errors import SpecError
from lagrange2c.verify.check import minimum_particles, random_state
from lagrange2c.verify.reference import explicit_equations

# pressure-entropy-like: the weight w = A^(1/gamma) puts gamma into rho and, with
# adaptive h, into h_i = eta (m_i w_i / rho_i)^(1/d) too
SPEC = """
name = "sens_{d}d_{mode}"
dimension = {d}
[lagrangian]
density = "rho*v2/2 - rho*u"
weight = "A**(1/gamma)"
[lagrangian.definitions]
u = "K*A**(1/gamma)*rho**(gamma - 1)/(gamma - 1)"
[parameters]
K = 1.3
gamma = 1.6
[particles]
fields = ["A"]
[kernel]
name = "cubic_spline"
[outputs]
sensitivities = ["gamma", "K"]
"""
ADAPTIVE = '[smoothing]\nmode = "adaptive"\neta = {eta}\ntolerance = 1e-14\n'


def model(d, mode):
    text = SPEC.format(d=d, mode=mode)
    if mode == "adaptive":
        text += ADAPTIVE.format(eta=1.0 if d == 3 else 1.2)
    return api.loads(text)


def state(m, seed):
    n = max(6, minimum_particles(m.spec) + 2)
    st = random_state(m.spec, n, seed=seed, spread=0.35)
    st["m"] = st["m"] * np.random.default_rng(seed).uniform(0.5, 2.0, n)  # unequal masses
    return st


def central(f, eps):
    """Richardson-extrapolated central difference of a dict-of-arrays function: O(eps^4)."""
    def d(e):
        p, q = f(e), f(-e)
        return {k: (p[k] - q[k]) / (2 * e) for k in p}

    half, full = d(eps / 2), d(eps)
    return {k: (4 * half[k] - full[k]) / 3 for k in full}


def worst(computed, reference, keys):
    """max over keys of max|c - r| / max|r| (absolute where r is 0)."""
    out = {}
    for k in keys:
        scale = np.max(np.abs(reference[k]))
        out[k] = float(np.max(np.abs(computed[k] - reference[k])) / (scale if scale > 0 else 1))
    return out


def keys_of(m):
    return ("rho", "drho_dt", "a") + (("h",) if m.spec.smoothing.mode == "adaptive" else ())


def parameter_check(m, st, name, eps=1e-3):
    out = m.evaluate(st["x"], st["v"], st["m"], st["h"], fields=st["fields"], h_tolerance=1e-14)
    value = dict(m.spec.parameters)[name]

    def at(e):
        params = tuple((k, v + sp.Rational(e) if k == name else v) for k, v in m.spec.parameters)
        return explicit_equations(replace(m.spec, parameters=params), st["x"], st["v"], st["m"],
                                  st["h"], st["fields"])

    fd = central(at, eps * float(value))
    keys = keys_of(m)
    return worst(derivatives(out, name, m.dimension), fd, keys), fd


CASES = [(1, "fixed"), (1, "adaptive"), (2, "fixed"), (2, "adaptive"), (3, "fixed"), (3, "adaptive")]


def test_the_sensitivity_to_gamma_in_1d_matches_high_precision_central_differences():
    m = model(1, "fixed")
    err, fd = parameter_check(m, state(m, seed=1), "gamma")
    assert max(err.values()) < 1e-8, err
    assert np.max(np.abs(fd["a"])) > 1e-3 and np.max(np.abs(fd["rho"])) > 1e-3


@pytest.mark.slow
@pytest.mark.parametrize("d, mode", CASES)
def test_parameter_sensitivities_match_high_precision_central_differences(d, mode):
    m = model(d, mode)
    st = state(m, seed=d)
    for name in ("gamma", "K"):
        err, fd = parameter_check(m, st, name)
        assert max(err.values()) < 1e-8, (name, err)
        assert np.max(np.abs(fd["a"])) > 1e-3  # a real test: the force depends on it
    if mode == "adaptive":
        assert np.max(np.abs(fd["h"])) == 0  # K is not in the h constraint ...
        err, fd = parameter_check(m, st, "gamma")
        assert np.max(np.abs(fd["h"])) > 1e-4  # ... gamma is, through w = A^(1/gamma)


def tangent_check(m, st, seed):
    """J v of the tangent model against central differences along (x, v) + e (x_dot, v_dot)."""
    rng = np.random.default_rng(seed)
    n, d = st["x"].shape
    xd, vd = rng.normal(size=(n, d)), rng.normal(size=(n, d))
    axes = "xyz"[:d]
    dots = {f"{a}_dot": xd[:, k] for k, a in enumerate(axes)}
    dots |= {f"v{a}_dot": vd[:, k] for k, a in enumerate(axes)}
    field_dots = {f: rng.normal(size=n) for f in st["fields"]}  # and the fields (the entropy A)
    dots |= {f"{f}_dot": field_dots[f] for f in field_dots}
    tangent = api.tangent(m)
    declared = {a.name for a in tangent.interface.arrays}  # (the negative control reads fewer)
    dots = {k: v for k, v in dots.items() if k in declared}
    out = tangent.evaluate(st["x"], st["v"], st["m"], st["h"], fields={**st["fields"], **dots},
                           h_tolerance=1e-14)
    scale = float(np.min(st["h"])) * 1e-5  # small: f'' of the cubic spline jumps at q = 1

    def at(e):
        fields = {f: st["fields"][f] + (e * field_dots[f] if f"{f}_dot" in dots else 0) for f in field_dots}
        return explicit_equations(m.spec, st["x"] + e * xd, st["v"] + e * vd, st["m"], st["h"], fields)

    fd = central(at, scale)
    return worst(derivatives(out, "dot", m.dimension, parameter=False), fd, keys_of(m)), fd


@pytest.mark.slow
@pytest.mark.parametrize("d, mode", CASES)
def test_the_tangent_model_is_the_jacobians_action_by_high_precision_central_differences(d, mode):
    m = model(d, mode)
    st = state(m, seed=10 + d)
    err, fd = tangent_check(m, st, seed=d)
    assert max(err.values()) < 1e-8, err
    assert min(np.max(np.abs(fd[k])) for k in keys_of(m)) > 1e-3


@pytest.mark.slow
def test_a_wrong_derivative_is_caught_by_the_same_comparison(monkeypatch):
    """Negative control: a tangent model that leaves out the velocity tangents (as if
    drho/dt and a did not depend on v) fails the comparison the right one passes."""
    from lagrange2c.differentiate import sensitivities

    m = model(1, "fixed")
    monkeypatch.setattr(sensitivities, "tangent_inputs", lambda spec: ("x",))
    err, _ = tangent_check(m, state(m, seed=4), seed=4)
    assert err["drho_dt"] > 1e-2 and err["rho"] < 1e-8  # rho depends on x only


def dot_product(m, seed):
    """<w, J v> and <J^T w, v> for random v (positions, velocities) and w (rho, drho/dt, a
    and, with adaptive h, h)."""
    st = state(m, seed)
    n = len(st["m"])
    rng = np.random.default_rng(seed)
    axes = "xyz"[:m.dimension]
    v = {f"{a}_dot": rng.normal(size=n) for a in axes} | {f"v{a}_dot": rng.normal(size=n) for a in axes}
    v |= {f"{f}_dot": rng.normal(size=n) for f in st["fields"]}
    w = {f"{k}_bar": rng.normal(size=n) for k in keys_of(m)[:2] + keys_of(m)[3:]}
    w |= {f"a{a}_bar": rng.normal(size=n) for a in axes}
    jv = api.tangent(m).evaluate(st["x"], st["v"], st["m"], st["h"], fields={**st["fields"], **v},
                                 h_tolerance=1e-14)
    jtw = api.adjoint(m).evaluate(st["x"], st["v"], st["m"], st["h"], fields={**st["fields"], **w},
                                  h_tolerance=1e-14)
    lhs = sum(float(np.dot(w[k], jv[k[:-4] + "_dot"])) for k in w)
    rhs = sum(float(np.dot(jtw[k[:-4] + "_bar"], v[k])) for k in v)
    return lhs, rhs


@pytest.mark.parametrize("d, mode", [pytest.param(*c, marks=() if c == (1, "fixed") else pytest.mark.slow)
                                     for c in CASES])
def test_the_adjoint_model_is_the_transpose_of_the_tangent_model(d, mode):
    lhs, rhs = dot_product(model(d, mode), seed=d)
    assert abs(lhs - rhs) <= 1e-12 * abs(lhs) and abs(lhs) > 1


def test_a_sensitivity_of_a_name_that_is_no_parameter_is_one_clear_line():
    text = SPEC.format(d=1, mode="fixed").replace('["gamma", "K"]', '["gamma", "eta"]')
    with pytest.raises(SpecError, match=r"\[outputs\] sensitivities: 'eta' is not a parameter"):
        api.loads(text)
    with pytest.raises(SpecError, match="must be an array of parameter names"):
        api.loads(SPEC.format(d=1, mode="fixed").replace('["gamma", "K"]', '"gamma"'))


def test_a_sensitivity_to_a_parameter_the_model_ignores_is_one_clear_line(tmp_path):
    text = SPEC.format(d=1, mode="fixed").replace("gamma = 1.6", "gamma = 1.6\nunused = 2.0")
    text = text.replace('["gamma", "K"]', '["unused"]')
    with pytest.raises(SensitivityError, match="does not depend on parameter 'unused'"):
        api.loads(text).source
    spec = tmp_path / "s.toml"
    spec.write_text(text)
    from lagrange2c.cli import main

    assert main(["emit", str(spec), "-o", str(tmp_path / "out")]) == 2
    assert not (tmp_path / "out").exists()


def test_a_sensitivity_in_a_run_time_parameter_is_taken_at_the_value_the_host_sets():
    # gamma a run-time parameter (no recompilation) and a sensitivity at once: the
    # derivatives at gamma = 1.45 set at run time equal those of a build with 1.45 folded
    runtime = api.loads(SPEC.format(d=1, mode="fixed").replace(
        "[outputs]", '[codegen]\nruntime_parameters = ["gamma"]\n[outputs]'))
    folded = api.loads(SPEC.format(d=1, mode="fixed").replace("gamma = 1.6", "gamma = 1.45"))
    st = state(runtime, seed=3)
    runtime.set_parameters(gamma=1.45)
    got, want = (mm.evaluate(st["x"], st["v"], st["m"], st["h"], fields=st["fields"]) for mm in (runtime, folded))
    for name in ("gamma", "K"):
        err = worst(derivatives(got, name, 1), derivatives(want, name, 1), ("rho", "drho_dt", "a"))
        assert max(err.values()) < 1e-12, (name, err)
    # negative control: at the default 1.6 they differ
    runtime.set_parameters(gamma=1.6)
    other = runtime.evaluate(st["x"], st["v"], st["m"], st["h"], fields=st["fields"])
    assert max(worst(derivatives(other, "gamma", 1), derivatives(want, "gamma", 1), ("a",)).values()) > 1e-6
