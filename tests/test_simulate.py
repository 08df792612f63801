"""The time integrator in C: conservation, dt^2 energy error, time reversal,
convergence, dissipation that conserves energy, and safe failure."""

import dataclasses

import numpy as np
import pytest
import sympy as sp

from lagrange2c.api import Model, loads
from lagrange2c.errors import EvaluationError
from lagrange2c.front.builder import SpecBuilder
from lagrange2c.ir.model import Dissipation, Simulation
from lagrange2c.run.runtime import Integrator, landed_step, particle_state
from lagrange2c.simulate.driver import run_scene, scene_model
from lagrange2c.simulate.scenes.base import Scene

WAVE_MODEL = SpecBuilder("wave_1d", 1, "rho*v2/2 - rho*u",
                         {"u": "rho**(gamma - 1)/(gamma*(gamma - 1))"}, {"gamma": 5 / 3},
                         "quintic_spline", smoothing="fixed", box=([0.0], [1.0], True))
A, K = 1e-4, 2 * np.pi


def wave_initial(n):
    dx = 1.0 / n
    x0 = (np.arange(n) + 0.5) * dx
    return dict(x=(x0 + A / K * np.cos(K * x0))[:, None], v=(A * np.sin(K * x0))[:, None],
                m=np.full(n, dx), h=np.full(n, dx))


def wave_exact(s):
    x, t = s["x"][:, 0], s["t"]
    return {"rho": 1 + A * np.sin(K * (x - t)), "vx": A * np.sin(K * (x - t))}


WAVE = Scene(name="wave_1d", description="test wave", model=WAVE_MODEL, t_end=1.0,
             initial=wave_initial, default_n=64, dimension=1, exact=wave_exact, n_outputs=2)


def test_sound_wave_converges_at_second_order_and_conserves():
    errors = []
    for n in (32, 64, 128):
        s = run_scene(WAVE, n=n, write_files=False)
        assert "failed" not in s
        assert s["momentum_abs_error"] < 1e-15
        errors.append(s["errors"]["vx_l1"])
    order = np.log2(errors[0] / errors[1]), np.log2(errors[1] / errors[2])
    assert min(order) > 1.8, (errors, order)


def _integrator(scene, n, dt):
    state = scene.initial(n)
    model = scene_model(scene, state)
    cols = particle_state(model.equations, state["x"], state["v"], state["m"], state["h"],
                          {k: v for k, v in state.items() if k not in ("x", "v", "m", "h")})
    return Integrator(model.compiled, cols, dt_fixed=dt)


BLAST = dataclasses.replace(WAVE, initial=lambda n: {**wave_initial(n), "v": np.where(
    np.abs(wave_initial(n)["x"] - 0.5) < 0.1, 0.3, 0.0) * 1.0})


def test_energy_error_scales_as_dt_squared():
    drift = []
    for dt in (4e-3, 2e-3, 1e-3):
        integ = _integrator(BLAST, 64, dt)
        integ.advance(0.0)
        e0 = float(integ.state()["total_energy"])
        worst = 0.0
        for t in np.linspace(0.05, 0.5, 10):
            integ.advance(t)
            worst = max(worst, abs(float(integ.state()["total_energy"]) - e0) / abs(e0))
        drift.append(worst)
    ratios = drift[0] / drift[1], drift[1] / drift[2]
    assert all(3.2 < r < 4.8 for r in ratios), (drift, ratios)


def test_energy_error_stays_bounded_over_a_long_run():
    integ = _integrator(BLAST, 64, 2e-3)
    integ.advance(0.0)
    e0 = float(integ.state()["total_energy"])
    errs = []
    for t in np.linspace(0.5, 10.0, 20):
        integ.advance(t)
        errs.append(abs(float(integ.state()["total_energy"]) - e0) / abs(e0))
    assert max(errs) < 3 * max(errs[:4])  # no secular growth


def test_time_reversal_returns_to_the_initial_state():
    integ = _integrator(BLAST, 64, 1e-3)
    x0 = integ.state()["x"].copy()
    integ.advance(0.2)
    integ.arrays["vx"] *= -1  # reverse the velocities in place, then run as long again
    integ.clock.initialised = 0
    integ.advance(0.4)
    assert np.abs(integ.state()["x"] - x0).max() < 1e-13


SHOCK = """
name = "shock_1d"
dimension = 1
[lagrangian]
density = "rho*v2/2 - rho*u"
[lagrangian.definitions]
u = "A*rho**(gamma - 1)/(gamma - 1)"
[parameters]
gamma = 1.4
[particles]
fields = ["A"]
[kernel]
name = "cubic_spline"
[smoothing]
mode = "adaptive"
eta = 1.2
[box]
lower = [-1.0]
size = [2.0]
periodic = true
"""


def shock_model(switch=True, walls=False):
    spec = loads(SHOCK).spec
    diss = Dissipation(viscosity_alpha=sp.Integer(1), conductivity_alpha=sp.Integer(1),
                       switch_alpha_min=sp.Rational(1, 10) if switch else None)
    return Model(dataclasses.replace(spec, simulation=Simulation(
        dissipation=diss, heat_field="A", walls=walls)))


def test_dissipation_conserves_energy_at_the_rate_level():
    model = shock_model()
    rng = np.random.default_rng(0)
    n = 200
    x = np.sort(rng.uniform(-1, 1, n))[:, None]
    v = rng.normal(size=(n, 1))
    m = np.full(n, 2.0 / n)
    fields = {"A": rng.uniform(0.5, 2, n), "alpha": rng.uniform(0.1, 1, n)}
    out = model.evaluate(x, v, m, np.full(n, 0.02), fields)
    power = (m * v[:, 0] * out["a"][:, 0]).sum()
    heating = (m * out["du_dt"]).sum()
    assert abs(power + heating) < 1e-12 * abs(power)
    assert (out["dA_dt"] >= -1e-12 * np.abs(out["dA_dt"]).max()).sum() > 0.5 * n


def test_a_collapsing_time_step_is_an_error_code():
    integ = _integrator(WAVE, 32, 0.0)
    integ.clock.dt_min = 1.0  # any step is "collapsed"
    with pytest.raises(EvaluationError, match="time step collapsed"):
        integ.advance(0.1)


def test_a_step_that_would_leave_a_sliver_before_the_output_time_takes_it():
    assert landed_step(0.5, 0.25, 1.0, 0.0) == 0.25  # well short: unchanged
    assert landed_step(0.9, 0.25, 1.0, 0.0) == pytest.approx(0.1)  # past it: what is left
    assert landed_step(1.0 - 0.25 - 1e-17, 0.25, 1.0, 0.0) == 0.25 + 1e-17  # round-off: stretched
    assert landed_step(0.5, 0.25, 1.0, 0.3) == 0.5  # less than dt_min would be left


@pytest.mark.parametrize("block_steps", [None, 2])
def test_fixed_steps_summing_to_just_below_t_end_land_on_it_instead_of_collapsing(block_steps):
    t = 0.0
    for _ in range(31):
        t += 1 / 31
    assert t < 1.0  # the case: 31 steps of 1/31 leave a sliver of round-off (< dt_min) to t = 1
    s = run_scene(dataclasses.replace(WAVE, n_outputs=1), n=16, dt_fixed=1 / 31, write_files=False,
                  block_steps=block_steps)
    assert "failed" not in s, s.get("failed")
    assert s["t_end"] == 1.0


def test_a_failing_run_keeps_the_last_good_snapshot(tmp_path, monkeypatch):
    """The C fails mid-run (here: the time step collapses after two outputs); the runner
    stops, says so in summary.json and keeps the snapshots it had."""
    original = Integrator.advance

    def advance(self, t_stop, max_steps=2**62):
        if t_stop > 0.5:
            self.clock.dt_min = 1.0
        return original(self, t_stop, max_steps)
    monkeypatch.setattr(Integrator, "advance", advance)
    scene = dataclasses.replace(WAVE, n_outputs=4)
    s = run_scene(scene, n=32, out=tmp_path)
    assert "collapsed" in s["failed"] and s["last_good_snapshot"] == "snapshot_0002.hdf5"
    assert (tmp_path / "snapshot_0002.hdf5").exists() and not (tmp_path / "snapshot_0003.hdf5").exists()
    assert "failed" in (tmp_path / "summary.json").read_text()


def test_an_invalid_initial_state_is_a_clear_error():
    def initial(n):
        st = wave_initial(n)
        st["v"][3] = 1e300  # kinetic energy overflows
        return st
    with pytest.raises(EvaluationError, match="initial state is not valid.*not finite"):
        run_scene(dataclasses.replace(WAVE, initial=initial), n=32, write_files=False)


def test_fixed_wall_particles_do_not_move():
    model = shock_model(switch=False, walls=True)
    n = 100
    x = np.linspace(-1, 1, n, endpoint=False)[:, None]
    fixed = (np.abs(x[:, 0]) > 0.8).astype(float)
    cols = particle_state(model.equations, x, np.where(fixed[:, None] > 0, 0.0, 0.5), np.full(n, 0.02),
                          np.full(n, 0.024), {"A": np.ones(n), "fixed": fixed})
    integ = Integrator(model.compiled, cols)
    integ.advance(0.05)
    moved = np.abs(integ.state()["x"][:, 0] - x[:, 0])
    assert moved[fixed > 0].max() == 0 and moved[fixed == 0].min() > 0


ADAPTIVE_WAVE = dataclasses.replace(
    WAVE, model=dataclasses.replace(WAVE_MODEL, smoothing="adaptive", eta=1.0),
    initial=lambda n: {**BLAST.initial(n)})


def _reversal_error(tolerance):
    state = ADAPTIVE_WAVE.initial(64)
    model = scene_model(ADAPTIVE_WAVE, state)
    cols = particle_state(model.equations, state["x"], state["v"], state["m"], state["h"])
    integ = Integrator(model.compiled, cols, dt_fixed=1e-3, h_tolerance=tolerance)
    x0 = integ.state()["x"].copy()
    integ.advance(0.2)
    integ.arrays["vx"] *= -1
    integ.clock.initialised = 0
    integ.advance(0.4)
    return np.abs(integ.state()["x"] - x0).max()


def test_h_tolerance_sets_the_reversibility_of_adaptive_runs():
    loose, tight = _reversal_error(1e-4), _reversal_error(1e-14)
    assert tight < 1e-12 and loose > 100 * tight, (loose, tight)


def test_coincident_initial_particles_are_reported():
    def initial(n):
        st = wave_initial(n)
        st["x"][5] = st["x"][4]
        return st
    s = run_scene(dataclasses.replace(WAVE, initial=initial, t_end=0.01), n=32,
                  write_files=False)
    assert "never separate" in s["warnings"][0] and "particle 4" in s["warnings"][0]
    assert "warnings" not in run_scene(WAVE, n=32, t_end=0.01, write_files=False)


def _shuffled_blast(n, seed=3):
    state = BLAST.initial(n)
    perm = np.random.default_rng(seed).permutation(n)
    return {k: v[perm] for k, v in state.items()}


def test_particles_kept_in_cell_order_run_the_same_and_come_back_in_order():
    state = _shuffled_blast(64)
    model = scene_model(BLAST, state)
    cols = particle_state(model.equations, state["x"], state["v"], state["m"], state["h"])
    sorted_run = Integrator(model.compiled, cols, dt_fixed=1e-3)
    plain_run = Integrator(model.compiled, cols, dt_fixed=1e-3)
    plain_run.keep_cell_order = False
    for t in (0.05, 0.1, 0.2):
        sorted_run.advance(t)
        plain_run.advance(t)
    assert not np.array_equal(sorted_run.ids, np.arange(64))  # it did reorder
    sorted_run.advance(0.2)  # no step (t is 0.2), but the particles are sorted again
    assert model.compiled.cell_order(sorted_run.arrays) is None
    assert np.array_equal(plain_run.ids, np.arange(64))
    a, b = sorted_run.state(), plain_run.state()
    for k in ("x", "v", "rho", "a", "energy"):  # only the order of the sums differs
        # (its round-off, grown over 200 steps; a particle out of place would be O(1))
        np.testing.assert_allclose(a[k], b[k], rtol=0, atol=1e-11 * np.abs(b[k]).max())
    assert a["total_energy"] == pytest.approx(b["total_energy"], rel=1e-14)


def test_a_failing_particle_is_named_by_its_original_index():
    state = _shuffled_blast(64)
    model = scene_model(BLAST, state)
    cols = particle_state(model.equations, state["x"], state["v"], state["m"], state["h"])
    integ = Integrator(model.compiled, cols, dt_fixed=1e-3)
    integ.advance(0.05)
    where = np.empty(64, dtype=int)
    where[integ.ids] = np.arange(64)
    integ.arrays["vx"][where[17]] = np.nan  # original particle 17, wherever it is now
    integ.clock.initialised = 0
    with pytest.raises(EvaluationError, match=r"particle 17\b"):
        integ.advance(0.1)
