"""The compiled C against SymPy and against the written-out N-particle Lagrangian."""

import numpy as np
import pytest
from conftest import example

from lagrange2c.api import load, loads
from lagrange2c.run.runtime import particle_state
from lagrange2c.verify.check import random_state, relative_difference, sympy_reference
from lagrange2c.verify.reference import explicit_equations

EXAMPLES = ["polytrope_1d", "polytrope_2d", "polytrope_3d", "gravity_column_2d"]

PERIODIC_3D = """
name = "periodic_3d"
dimension = 3
[lagrangian]
density = "rho*v2/2 - rho*u"
[lagrangian.definitions]
u = "K*rho**(gamma - 1)/(gamma - 1)"
[parameters]
K = 0.7
gamma = 1.6666666666666667
[kernel]
name = "quintic_spline"
[box]
size = [1.0, 1.5, 1.2]
periodic = [true, false, true]
"""

CUSTOM_KERNEL_1D = """
name = "custom_1d"
dimension = 1
[lagrangian]
density = "rho*v2/2 - rho*c2*log(rho) - rho*Phi"
[lagrangian.definitions]
Phi = "sin(2*pi*x)/10"
[parameters]
c2 = 1.3
[kernel]
expression = "Piecewise(((1 - q)**4*(1 + 4*q), q < 1), (0, True))"
support = 1
"""


def _models():
    return [load(example(n)) for n in EXAMPLES] + [loads(PERIODIC_3D), loads(CUSTOM_KERNEL_1D)]


MODELS = {m.name: m for m in _models()}


@pytest.mark.parametrize("name", sorted(MODELS))
def test_c_matches_sympy_passes(name):
    model = MODELS[name]
    state = random_state(model.spec, 40, seed=11)
    cols = particle_state(model.equations, state["x"], state["v"], state["m"], state["h"])
    out = model.compiled.evaluate_columns(cols, threads=1)
    diff = relative_difference(out, sympy_reference(model.derivation, state))
    assert max(diff.values()) < 1e-12, diff


@pytest.mark.parametrize("name", ["polytrope_1d", "polytrope_2d", "polytrope_3d",
                                  "gravity_column_2d", "periodic_3d", "custom_1d"])
def test_c_matches_explicit_n_particle_lagrangian(name):
    model = MODELS[name]
    n = 6 if model.dimension < 3 else 5
    st = random_state(model.spec, n, seed=23, spread=0.3)
    if model.spec.box is not None:
        # a cluster around the box corner, so pairs interact through the periodic images
        rng = np.random.default_rng(23)
        st["x"] = np.mod(rng.uniform(-0.12, 0.12, (n, 3)), model.spec.box.size)
        st["h"] = rng.uniform(0.09, 0.14, n)
    assert np.ptp(st["m"]) > 0.1 * st["m"].mean() and np.ptp(st["h"]) > 0.1 * st["h"].mean()
    out = model.evaluate(st["x"], st["v"], st["m"], st["h"])
    ref = explicit_equations(model.spec, st["x"], st["v"], st["m"], st["h"])
    assert np.abs(ref["a"]).max() > 0  # the particles do interact
    diff = relative_difference(out, ref)
    assert max(diff.values()) < 1e-12, diff


def test_explicit_reference_detects_a_wrong_force():
    """Negative control: drop the j-kernel half of the force and the check must fail."""
    model = MODELS["polytrope_2d"]
    st = random_state(model.spec, 6, seed=2, spread=0.3)
    ref = explicit_equations(model.spec, st["x"], st["v"], st["m"], st["h"])
    out = model.evaluate(st["x"], st["v"], st["m"], st["h"])
    # symmetrising h (using the mean h everywhere) changes the answer visibly
    wrong = model.evaluate(st["x"], st["v"], st["m"], np.full(6, st["h"].mean()))
    assert relative_difference(out, ref)["a"] < 1e-12
    assert relative_difference(wrong, ref)["a"] > 1e-3


@pytest.mark.parametrize("name", sorted(MODELS))
def test_momentum_and_energy_conservation(name):
    model = MODELS[name]
    st = random_state(model.spec, 200, seed=5)
    out = model.evaluate(st["x"], st["v"], st["m"], st["h"])
    m = st["m"][:, None]
    scale = np.abs(m * out["a"]).sum()
    if name not in ("gravity_column_2d", "custom_1d"):  # isolated: no external force
        assert np.abs((m * out["a"]).sum(axis=0)).max() < 1e-13 * scale
    if "du_dt" in out and name != "gravity_column_2d":
        power = (st["m"] * (st["v"] * out["a"]).sum(axis=1)).sum()
        heating = (st["m"] * out["du_dt"]).sum()
        assert abs(power + heating) < 1e-12 * (abs(power) + abs(heating))


def test_results_do_not_depend_on_threads_order_or_translation():
    model = MODELS["polytrope_3d"]
    st = random_state(model.spec, 3000, seed=9)
    one = model.evaluate(st["x"], st["v"], st["m"], st["h"], threads=1)
    two = model.evaluate(st["x"], st["v"], st["m"], st["h"], threads=2)
    for k in one:
        np.testing.assert_array_equal(one[k], two[k])
    perm = np.random.default_rng(0).permutation(3000)
    shifted = model.evaluate(st["x"][perm] + 123.25, st["v"][perm], st["m"][perm], st["h"][perm])
    np.testing.assert_allclose(shifted["rho"], one["rho"][perm], rtol=1e-12)
    np.testing.assert_allclose(shifted["a"], one["a"][perm], rtol=1e-9,
                               atol=1e-11 * np.abs(one["a"]).max())


def test_far_away_particle_keeps_memory_bounded_and_results_exact():
    """One particle 1e9 away forces the coarse-cell path; the others must not notice."""
    model = MODELS["polytrope_2d"]
    st = random_state(model.spec, 400, seed=4)
    base = model.evaluate(st["x"], st["v"], st["m"], st["h"])
    x = np.vstack([st["x"], [[1e9, -1e9]]])
    out = model.evaluate(x, np.vstack([st["v"], [[0, 0]]]), np.append(st["m"], st["m"][0]),
                         np.append(st["h"], st["h"][0]))
    # coarser cells change only the order of the neighbour sums
    np.testing.assert_allclose(out["rho"][:-1], base["rho"], rtol=1e-14)
    np.testing.assert_allclose(out["a"][:-1], base["a"], rtol=1e-12,
                               atol=1e-14 * np.abs(base["a"]).max())
    # alone, the far particle sees only itself: rho = m W(0, h) (Wendland C2: 7/(4 pi h^2))
    assert out["rho"][-1] == pytest.approx(st["m"][0] * 7 / (4 * np.pi) / st["h"][0] ** 2,
                                           rel=1e-14)
    assert np.all(out["a"][-1] == 0)


def test_1d_pairs_use_the_sign_of_dx():
    """In 1D dx/r is printed as sign(dx) and r as |dx| (no sqrt, no division per
    pair); the results still match SymPy, also for a coincident pair (dx = 0)."""
    model = MODELS["custom_1d"]
    src = model.source.source
    assert "sqrt(" not in src and "sign_dx" in src and "fabs(dx)" in src
    state = random_state(model.spec, 30, seed=5)
    state["x"][1] = state["x"][0]
    cols = particle_state(model.equations, state["x"], state["v"], state["m"], state["h"])
    out = model.compiled.evaluate_columns(cols, threads=1)
    diff = relative_difference(out, sympy_reference(model.derivation, state))
    assert max(diff.values()) < 1e-12, diff


def test_coincident_particles_give_finite_forces():
    model = MODELS["polytrope_3d"]
    st = random_state(model.spec, 50, seed=1)
    x = st["x"].copy()
    x[1] = x[0]
    out = model.evaluate(x, st["v"], st["m"], st["h"])
    assert all(np.isfinite(v).all() for v in out.values())
