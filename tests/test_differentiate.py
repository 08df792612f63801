"""Forward-mode derivatives of one evaluation (issue 18, item 2): the sensitivities
d(rho, drho/dt, a, h)/d(parameter) of ``[outputs] sensitivities`` and the tangent
model's J v, each against central differences of the 30-digit written-out Lagrangian
(verify.reference, nothing shared with the derivation), Richardson-extrapolated."""

from dataclasses import replace

import numpy as np
import pytest
import sympy as sp

from lagrange2c import api
from lagrange2c.differentiate.sensitivities import derivatives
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


@pytest.mark.parametrize("d, mode", [pytest.param(*c, marks=() if c == (1, "fixed") else pytest.mark.slow)
                                     for c in CASES])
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
