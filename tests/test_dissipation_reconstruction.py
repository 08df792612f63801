"""Reconstructed, limited dissipation (Rosswog 2020; ``reconstruction = "limited_linear"``):
a linear velocity field reconstructs to no viscosity at all (the gradients are linearly
exact), while the plain viscosity acts on it (negative control); with a non-linear field
the reconstructed viscosity and conductivity still conserve momentum and energy exactly
(at the rate level), and only ever weaken the plain dissipation."""

import numpy as np
import pytest

import lagrange2c
from lagrange2c.errors import SpecError
from lagrange2c.front.builder import SpecBuilder
from lagrange2c.simulate.driver import with_integrator
from lagrange2c.simulate.scene_inputs import dissipation_from

RECON = "limited_linear"


def gas(d):
    return SpecBuilder(f"recon_{d}d", d, "rho*v2/2 - rho*u", {"u": "A*rho**(gamma - 1)/(gamma - 1)"},
                       {"gamma": 5 / 3}, "wendland_c4", smoothing="adaptive", eta=1.2,
                       fields=["A"])


_MODELS = {}


def model(d, reconstruction=None):
    """Viscosity and conductivity with this reconstruction (None: no dissipation); three
    models per dimension in all, shared by the tests (each is a compile)."""
    config = {} if reconstruction is None else {
        "viscosity": {"alpha": 1.0, "beta": 2.0, "reconstruction": reconstruction},
        "conductivity": {"alpha": 1.0, "reconstruction": reconstruction}}
    key = (d, reconstruction)
    if key not in _MODELS:
        _MODELS[key] = with_integrator(lagrange2c.Model(gas(d).spec(source=f"<recon {d}d>")),
                                       config)
    return _MODELS[key]


def state(d, n, seed=1):
    """A jittered lattice in the open unit cube, n per side (open edges: the gradients
    must be exact there too)."""
    rng = np.random.default_rng(seed)
    g = (np.arange(n) + 0.5) / n
    x = np.stack([a.ravel() for a in np.meshgrid(*([g] * d), indexing="ij")], axis=1)
    x += rng.uniform(-0.2, 0.2, x.shape) / n
    m = np.full(len(x), 1.0 / n**d)
    return x, m, np.full(len(x), 1.2 / n), rng


def run(mdl, x, v, m, h, A):
    return mdl.evaluate(x, v, m, h, fields={"A": A}, threads=1)


DIMENSIONS = [1, pytest.param(2, marks=pytest.mark.slow)]  # 2D: three more compiles, ~20 s


@pytest.mark.parametrize("d", DIMENSIONS)
def test_a_linear_velocity_field_reconstructs_to_no_viscosity(d):
    n = {1: 40, 2: 12}[d]
    x, m, h, rng = state(d, n)
    grad = rng.uniform(-1, 1, (d, d)) - 2 * np.eye(d)  # compressive: pairs approach
    v = x @ grad.T + rng.uniform(-1, 1, d)
    A = np.ones(len(m))
    ref = run(model(d), x, v, m, h, A)  # no dissipation at all
    rec = run(model(d, RECON), x, v, m, h, A)
    scale = np.abs(ref["a"]).max()  # (the conductivity changes du/dt only, not a)
    assert np.abs(rec["a"] - ref["a"]).max() < 1e-9 * scale
    # negative control: a non-linear part of the flow is dissipated (well above round-off;
    # the jittered lattice's pressure noise sets the scale of a)
    bent = v + 0.3 * np.sin(7 * x)
    ref, rec = run(model(d), x, bent, m, h, A), run(model(d, RECON), x, bent, m, h, A)
    assert np.abs(rec["a"] - ref["a"]).max() > 1e-4 * scale


def rough_flow(d):
    x, m, h, rng = state(d, {1: 40, 2: 12}[d], seed=2)
    v = np.sin(5 * x) + 0.3 * rng.normal(size=x.shape)  # shocks and smooth parts
    return x, v, m, h, 1 + 0.5 * rng.uniform(size=len(m))


@pytest.mark.parametrize("d", DIMENSIONS)
def test_reconstructed_dissipation_conserves_momentum_and_energy(d):
    x, v, m, h, A = rough_flow(d)
    rec = run(model(d, RECON), x, v, m, h, A)
    force = m[:, None] * rec["a"]
    assert np.abs(force.sum(axis=0)).max() < 1e-12 * np.abs(force).sum()
    power = m * ((v * rec["a"]).sum(axis=1) + rec["du_dt"])
    assert abs(power.sum()) < 1e-12 * np.abs(power).sum()


@pytest.mark.slow  # one more compile per dimension
@pytest.mark.parametrize("d", [1, 2])
def test_reconstructed_dissipation_heats_less_than_the_plain_one_but_still_heats(d):
    x, v, m, h, A = rough_flow(d)
    none = run(model(d), x, v, m, h, A)
    heat = {k: (m * (run(model(d, k), x, v, m, h, A)["du_dt"] - none["du_dt"])).sum()
            for k in (RECON, "none")}
    assert 0 < heat[RECON] < heat["none"], heat


def test_an_unknown_reconstruction_is_one_clear_error():
    with pytest.raises(SpecError, match="viscosity.reconstruction: unknown reconstruction 'cubic'; "
                                        "available: none, limited_linear, limited_minmod"):
        dissipation_from({"viscosity": {"reconstruction": "cubic"}})
    with pytest.raises(SpecError, match="conductivity.signal: unknown conductivity signal"):
        dissipation_from({"conductivity": {"signal": "sound"}})
