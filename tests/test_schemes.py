"""The schemes of issue 20 beyond Sod: Balsara's (1995) shear limiter
(``[dissipation.viscosity] shear_limiter = "balsara"``) switches the viscosity off in a
linear shear and leaves it whole in a linear compression (the factor is computed from
the linearly exact velocity gradient, so both hold to round-off); the Gresho scene with
it is closer to the exact vortex than ``gresho_classic`` at the report's resolution."""

import dataclasses

import numpy as np
import pytest

import lagrange2c
from lagrange2c.front.builder import SpecBuilder
from lagrange2c.simulate.driver import run_scene, with_integrator
from lagrange2c.simulate.scenes import get

_MODELS = {}


def model(limiter):
    if limiter not in _MODELS:
        gas = SpecBuilder("balsara_2d", 2, "rho*v2/2 - rho*u", {"u": "A*rho**(gamma - 1)/(gamma - 1)"},
                          {"gamma": 5 / 3}, "wendland_c4", smoothing="adaptive", eta=1.2,
                          fields=["A"])
        _MODELS[limiter] = with_integrator(lagrange2c.Model(gas.spec(source="<balsara>")),
                                           {"viscosity": {"alpha": 1.0, "beta": 2.0,
                                                          "shear_limiter": limiter}})
    return _MODELS[limiter]


def accelerations(limiter, v_of_x):
    """a of a jittered lattice in the open unit square (12 per side) moving with v(x),
    and of the same particles at rest (the pressure part, which no viscosity changes)."""
    rng = np.random.default_rng(3)
    g = (np.arange(12) + 0.5) / 12
    x = np.stack([a.ravel() for a in np.meshgrid(g, g, indexing="ij")], axis=1)
    x += rng.uniform(-0.2, 0.2, x.shape) / 12
    m, h, A = np.full(len(x), 1 / 144), np.full(len(x), 1.2 / 12), np.ones(len(x))

    def a(v):
        return model(limiter).evaluate(x, v, m, h, fields={"A": A}, threads=1)["a"]
    return a(v_of_x(x)), a(np.zeros_like(x))


def test_the_balsara_limiter_removes_the_viscosity_of_a_shear_and_keeps_that_of_a_compression():
    def shear(x):
        return np.stack([3.0 * x[:, 1], np.zeros(len(x))], axis=1)  # div v = 0, curl v = -3

    def compression(x):
        return -2.0 * (x - 0.5)  # curl v = 0

    plain, rest = accelerations("none", shear)
    limited, _ = accelerations("balsara", shear)
    scale = np.abs(rest).max()
    assert np.abs(plain - rest).max() > 1e-2 * scale  # negative control: the shear is dissipated
    assert np.abs(limited - rest).max() < 1e-9 * scale
    plain, _ = accelerations("none", compression)
    limited, _ = accelerations("balsara", compression)
    # factor |div| / (|div| + 1e-4 c/h) = 1 - ~3e-4 (c ~ 1.3, h ~ 0.1, |div v| = 4)
    assert np.abs(plain - rest).max() > 1e-2 * scale
    assert np.abs(limited - plain).max() < 1e-3 * np.abs(plain - rest).max()


@pytest.mark.slow  # (two compiles: ~20 s of CPU, more on a loaded machine)
@pytest.mark.parametrize("n, bound", [(12, 0.085)])
def test_gresho_with_the_balsara_limiter_beats_the_classic_viscosity(n, bound):
    """Speed L1 against v_phi at t = 0.25 (the quick report's end time), n = 12: measured
    0.073 against gresho_classic's 0.104 (PySPH's MPM: 0.094)."""
    errors = {name: run_scene(get(name), n=n, t_end=0.25, write_files=False, threads=1,
                              progress=False)["errors"]["speed_l1"]
              for name in ("gresho", "gresho_classic")}
    assert errors["gresho"] < bound < errors["gresho_classic"]


def test_gresho_classic_is_the_scheme_before_the_limiter():
    new, old = get("gresho"), get("gresho_classic")
    assert new.dissipation["viscosity"]["shear_limiter"] == "balsara"
    assert "shear_limiter" not in old.dissipation["viscosity"] and "switch" in old.dissipation
    assert dataclasses.replace(old, name="gresho", dissipation=new.dissipation,
                               description=new.description) == new


def test_an_unknown_shear_limiter_is_one_clear_error():
    from lagrange2c.errors import SpecError
    from lagrange2c.simulate.scene_inputs import dissipation_from

    assert dissipation_from({"viscosity": {"shear_limiter": "balsara"}}).viscosity_shear_limiter == "balsara"
    with pytest.raises(SpecError, match="unknown shear limiter 'cullen'; available: none, balsara"):
        dissipation_from({"viscosity": {"shear_limiter": "cullen"}})
