"""Artificial dissipation with a weighted density interpolant (pressure-entropy SPH).

Heating the entropy A_k raises w_k = A_k^(1/gamma) and with it the weighted
density of k's neighbours, so dA_k/dt must come from the total energy's
derivative dE/dA_k, not from du_k/dA_k alone.  The checks use the written-out
N-particle energy of ``lagrange2c.verify.reference`` (30-digit root finding for h,
numerical derivatives of the one number E), nothing of the derived equations."""

import dataclasses

import numpy as np
import pytest
import sympy as sp
from conftest import ADAPTIVE_H, PRESSURE_ENTROPY_2D

from lagrange2c.api import Model, loads
from lagrange2c.derive.variation import derive
from lagrange2c.emit.codegen import emit
from lagrange2c.errors import NotSupportedError
from lagrange2c.ir.model import Dissipation, Simulation
from lagrange2c.optimise.passes import optimise
from lagrange2c.run.jit import build
from lagrange2c.run.runtime import CompiledModel
from lagrange2c.verify.check import minimum_particles, random_state
from lagrange2c.verify.reference import explicit_energy_rates

PRESSURE_ENTROPY = PRESSURE_ENTROPY_2D.format(name="pe_dissipation_2d")
ADAPTIVE = ADAPTIVE_H
ONCE = '[codegen]\npair_loop = "once"\n'
DISSIPATION = Dissipation(viscosity_alpha=sp.Integer(1), conductivity_alpha=sp.Integer(1),
                          switch_alpha_min=sp.Rational(1, 10))
VARIANTS = {"adaptive": ADAPTIVE, "fixed_h": "", "adaptive_once": ADAPTIVE + ONCE}


def _spec(extra, dissipation=DISSIPATION, heat_field="A"):
    spec = loads(PRESSURE_ENTROPY + extra, source="pe.toml").spec
    return dataclasses.replace(spec, simulation=Simulation(dissipation=dissipation,
                                                           heat_field=heat_field))


def _state(spec, n, seed):
    st = random_state(spec, n, seed=seed, spread=0.35)
    rng = np.random.default_rng(seed)
    st["m"] = st["m"] * rng.uniform(0.5, 2.0, n)
    st["fields"] = {"A": rng.uniform(0.3, 3.0, n),  # strong entropy contrast
                    "alpha": rng.uniform(0.1, 1.0, n)}
    return st


def _evaluate(model, st):
    return model.evaluate(st["x"], st["v"], st["m"], st["h"], fields=st["fields"],
                          h_tolerance=1e-14)


def _naive(spec):
    """The negative control: dA/dt = q / (du/dA), the neighbours' energy left out."""
    eqs = optimise(derive(spec, heat_balance=False).equations)
    src = emit(eqs)
    return CompiledModel(eqs, build(eqs.name, src.files(), src.cdef, main=f"{eqs.name}.c"))


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_heating_conserves_the_total_energy_of_the_written_out_lagrangian(variant):
    spec = _spec(VARIANTS[variant])
    model = Model(spec)
    n = minimum_particles(spec) + 6
    st = _state(spec, n, seed=7)
    out = _evaluate(model, st)
    # d/dt E(x, v, A) = [work of the friction forces] + [energy the heating adds]
    energy, mech, heat = explicit_energy_rates(spec, st["x"], st["v"], st["m"], out["h"],
                                               st["fields"], out["a"], {"A": out["dA_dt"]})
    assert energy == pytest.approx(out["total_energy"], rel=1e-12)
    assert mech < -0.1 * abs(energy)  # the viscosity dissipates, a lot
    assert abs(mech + heat) < 1e-10 * abs(mech), (mech, heat)
    # the code's own books: its dE/dA_k times dA_k/dt is the reference's heat, and
    # sum m v.a + sum m du/dt (adiabatic + heating) vanishes
    assert (out["dE_dA"] * out["dA_dt"]).sum() == pytest.approx(heat, rel=1e-10)
    power = (st["m"] * (st["v"] * out["a"]).sum(axis=1)).sum()
    assert abs(power + (st["m"] * out["du_dt"]).sum()) < 1e-12 * abs(mech)

    if variant != "adaptive":
        return
    # negative control: heating A_k by its own du_k/dA_k only misses the neighbours'
    # rise in u through w_k, and the same test fails by a large margin
    bad = _naive(spec).evaluate(st["x"], st["v"], st["m"], st["h"], fields=st["fields"],
                                h_tolerance=1e-14)
    np.testing.assert_allclose(bad["a"], out["a"], rtol=1e-12, atol=1e-12 * np.abs(out["a"]).max())
    _, mech_bad, heat_bad = explicit_energy_rates(spec, st["x"], st["v"], st["m"], bad["h"],
                                                  st["fields"], bad["a"], {"A": bad["dA_dt"]})
    assert abs(mech_bad + heat_bad) > 0.2 * abs(mech_bad), (mech_bad, heat_bad)


def test_dE_dA_is_the_derivative_of_the_total_energy_per_particle():
    spec = _spec(ADAPTIVE)
    n = minimum_particles(spec) + 6
    st = _state(spec, n, seed=3)
    out = _evaluate(Model(spec), st)
    assert np.abs(out["omega"] - 1).max() > 0.2  # the h terms matter
    for k in (0, n // 2, n - 1):
        unit = np.zeros(n)
        unit[k] = 1.0
        _, _, ref = explicit_energy_rates(spec, st["x"], st["v"], st["m"], out["h"],
                                          st["fields"], out["a"], {"A": unit})
        assert out["dE_dA"][k] == pytest.approx(ref, rel=1e-10), k


def test_weighted_dissipation_conserves_momentum():
    spec = _spec(ADAPTIVE + '[box]\nsize = [1.0, 1.0]\nperiodic = true\n')
    model = Model(spec)
    for seed in (1, 2):
        st = _state(spec, 400, seed)
        out = _evaluate(model, st)
        force = st["m"][:, None] * out["a"]
        assert np.abs(force.sum(axis=0)).max() < 1e-14 * np.abs(force).sum()
        # and the heating (viscosity and conductivity) is energy from the motion
        power = (st["m"] * (st["v"] * out["a"]).sum(axis=1)).sum()
        scale = np.abs(st["m"] * (st["v"] * out["a"]).sum(axis=1)).sum()
        assert abs(power + (st["m"] * out["du_dt"]).sum()) < 1e-12 * scale
        assert (out["dE_dA"] > 0).all() and (out["dA_dt"] > 0).sum() > 0.5 * len(st["m"])


def test_bad_combinations_are_clear_errors():
    # a heat field that u does not depend on cannot take the heat
    text = PRESSURE_ENTROPY.replace('fields = ["A"]', 'fields = ["A", "B"]')
    spec = loads(text, source="pe.toml").spec
    spec = dataclasses.replace(spec, simulation=Simulation(dissipation=DISSIPATION,
                                                           heat_field="B"))
    with pytest.raises(NotSupportedError, match=r"pe\.toml.*\[scene\.dissipation\].*'B'"):
        derive(spec)
