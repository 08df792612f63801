"""Individual (block) time steps (lagrange2c/simulate/blocksteps.py) against the global step.

Oracles: the global-step run itself (one bin must be it, bit for bit; with bins the
Sedov result must stay close to it), conservation (momentum where the particles
share one bin), a full evaluation at the drifted state (the prediction of an
inactive particle's h and rho), and the limiter's own bound with a negative control.
"""

import dataclasses
import pathlib
import tempfile

import numpy as np
import pytest

from lagrange2c.errors import SpecError
from lagrange2c.simulate.blocksteps import BlockIntegrator
from lagrange2c.simulate.driver import run_scene
from lagrange2c.simulate.scenes import get

pytestmark = pytest.mark.xdist_group("test_block_steps")  # one worker builds the Sedov glass and runs once


def _run(scene, n, t_end, block_steps=None, integrator=None, snapshots=None, **kwargs):
    scene = get(scene) if snapshots is None else dataclasses.replace(get(scene), n_outputs=snapshots)
    return run_scene(scene, n=n, t_end=t_end, threads=1, write_files=False,
                     block_steps=block_steps, integrator=integrator, **kwargs)


@pytest.fixture(scope="module")
def sedov():
    """Sedov 2D, N = 24^2 to t = 0.05: global step, one bin, eight bins."""
    return {bins: _run("sedov_2d", 24, 0.05, bins) for bins in (None, 0, 8)}


def test_one_bin_is_the_global_step_bit_for_bit(sedov):
    glob, one = sedov[None]["_snapshots"], sedov[0]["_snapshots"]
    assert len(glob) == len(one) and sedov[0]["steps"] == sedov[None]["steps"]
    for a, b in zip(glob, one, strict=True):
        for key in ("x", "v", "h", "rho", "u", "energy"):
            if key in a:
                np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_eight_bins_evaluate_fewer_particles_than_the_global_step(sedov):
    stats = sedov[8]["block_steps"]
    global_evaluations = sedov[None]["steps"] * sedov[None]["n"]
    assert stats["particle_evaluations"] < 0.6 * global_evaluations
    assert stats["unresolved"] == 0  # every criterion within the cycle's smallest bin


def test_sedov_with_bins_stays_close_to_the_global_step(sedov):
    glob, bins = sedov[None], sedov[8]
    assert bins["errors"]["rho_l1"] == pytest.approx(glob["errors"]["rho_l1"], rel=0.05)
    dg, db = glob["diagnostics"], bins["diagnostics"]
    assert abs(db["shock_radius"] - dg["shock_radius"]) <= 0.05 * dg["shock_radius_exact"]
    assert db["rho_max"] == pytest.approx(dg["rho_max"], rel=0.05)
    # the energy error is reported against the global step's: within 3 times it
    assert bins["energy_rel_error"] < 3 * glob["energy_rel_error"] + 1e-3


def test_sedov_momentum_change_with_bins_is_small_against_the_momentum_scale(sedov):
    # not round-off: a pair's forces act over different steps on its two particles
    # (as in GADGET-2 and SWIFT); bounded against sum m|v|, the run's momentum scale
    final = sedov[8]["_snapshots"][-1]
    scale = float(np.sum(final["m"] * np.linalg.norm(final["v"], axis=1)))
    assert sedov[8]["momentum_abs_error"] < 1e-3 * scale
    assert sedov[None]["momentum_abs_error"] < 1e-14 * scale


def test_momentum_is_conserved_to_round_off_with_bins_where_the_criteria_share_one():
    glob = _run("sound_wave_1d", 64, 0.2)
    bins = _run("sound_wave_1d", 64, 0.2, block_steps=8)
    p_scale = float(np.sum(glob["_snapshots"][0]["m"] * np.abs(glob["_snapshots"][0]["v"])))
    assert bins["momentum_abs_error"] < 1e-13 * p_scale
    assert bins["energy_rel_error"] < 10 * glob["energy_rel_error"] + 1e-14
    assert bins["errors"]["rho_l1"] == pytest.approx(glob["errors"]["rho_l1"], rel=0.05)


class _Measured(BlockIntegrator):
    """BlockIntegrator with the neighbour step ratio measured at every sync point."""

    def __init__(self, *args, limiter=True, **kwargs):
        super().__init__(*args, limiter=limiter, **kwargs)
        self.check_ratio = True
        _Measured.last = self


@pytest.mark.parametrize("limiter", [True, False])
def test_the_limiter_keeps_neighbour_steps_within_a_factor_of_4_and_wakes_particles(limiter):
    def make(compiled, cols, **kw):
        return _Measured(compiled, cols, max_bins=8, limiter=limiter, **kw)

    # one snapshot interval: a cycle then spans up to 2^8 of the smallest steps
    _run("sedov_2d", 24, 0.05, integrator=make, snapshots=1)
    integ = _Measured.last
    if limiter:
        assert integ.max_ratio <= 4.0
        assert integ.woken > 0  # a cold particle woken early when its neighbour's bin dropped
    else:  # negative control: a cold particle beside the blast keeps its long step
        assert integ.max_ratio >= 16.0
        assert integ.woken == 0


def test_an_inactive_particles_predicted_h_and_rho_are_closer_to_a_full_evaluation():
    from lagrange2c.run.runtime import particle_state
    from lagrange2c.simulate.driver import scene_model

    scene = get("sedov_2d")
    state = scene.initial(24)  # (the glass of the fixture, held in memory)
    model = scene_model(scene, state)
    eqs, compiled = model.interface, model.compiled
    fields = {k: np.asarray(state[k], float) for k in state if k in {a.name for a in eqs.arrays}
              and k not in ("x", "v", "m", "h")}
    cols = particle_state(eqs, state["x"], state["v"], state["m"], state["h"], fields)
    integ = BlockIntegrator(compiled, cols, max_bins=4, threads=1)
    integ.advance(2e-3)  # a blast under way: drho_dt is not zero
    before = {k: integ.arrays[k].copy() for k in ("h", "rho")}
    dt = 2e-4
    integ._drift(dt, predict=True)
    predicted = {k: integ.arrays[k].copy() for k in ("h", "rho")}
    integ._evaluate(np.arange(len(integ.ids)))  # the truth at the drifted positions
    moved = np.abs(before["rho"] - integ.arrays["rho"]) > 1e-6
    assert moved.sum() >= 10
    for key in ("h", "rho"):
        stale = np.abs(before[key] - integ.arrays[key])[moved]
        pred = np.abs(predicted[key] - integ.arrays[key])[moved]
        assert np.median(pred) < 0.5 * np.median(stale), key


@pytest.mark.parametrize("bins", [-1, 41, 2.5, True])
def test_a_bad_bin_count_is_refused_with_one_line(bins):
    with pytest.raises(SpecError, match="block_steps must be a whole number"):
        _run("sound_wave_1d", 16, 0.01, block_steps=bins)


def test_block_steps_under_mpi_are_refused_with_one_line():
    with pytest.raises(SpecError, match="not available under MPI"):
        _run("sound_wave_1d", 16, 0.01, block_steps=4, integrator=lambda *a, **k: None)


def test_the_cli_flag_runs_block_steps_and_records_them_in_the_summary(tmp_path, capsys):
    import json

    from lagrange2c.cli import main

    out = tmp_path / "run"
    assert main(["run", "sound_wave_1d", "--particles", "16", "--t-end", "0.02", "--block-steps", "4",
                 "--threads", "1", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["block_steps"]["max_bins"] == 4
    assert summary["block_steps"]["particle_evaluations"] > 0


def test_the_cli_refuses_a_bad_bin_count_with_one_line_and_exit_2(capsys):
    from lagrange2c.cli import main

    with pytest.raises(SystemExit) as stop:
        main(["run", "sound_wave_1d", "--block-steps", "41"])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "--block-steps" in err[-1] and "from 0 to 40" in err[-1]


def _sedov_integrator(n, max_bins=8, make=None, **kwargs):
    """A Sedov 2D integrator at n a side: a BlockIntegrator, or ``make``'s (a factory
    run_scene would use, its bins its own)."""
    from lagrange2c.run.runtime import particle_state
    from lagrange2c.simulate.driver import scene_model

    scene = get("sedov_2d")
    state = scene.initial(n)
    model = scene_model(scene, state)
    eqs = model.interface
    fields = {k: np.asarray(state[k], float) for k in state if k in {a.name for a in eqs.arrays}
              and k not in ("x", "v", "m", "h")}
    cols = particle_state(eqs, state["x"], state["v"], state["m"], state["h"], fields)
    if make is not None:
        return make(model.compiled, cols, threads=1, **kwargs)
    return BlockIntegrator(model.compiled, cols, max_bins=max_bins, threads=1, **kwargs)


def test_the_signal_velocity_criterion_shortens_a_cold_particle_beside_a_hot_one():
    integ = _sedov_integrator(16)
    integ._evaluate(np.arange(len(integ.ids)))  # at rest: the approach speeds are 0
    arr, courant = integ.arrays, integ.clock.courant if integ.clock.courant > 0 else 0.3
    c, h = arr["sound_speed"], arr["h"]
    crit = integ.criteria()
    # the oracle: v_sig,ij = c_i + c_j over the pairs within i's kernel reach (k-d tree), and
    # within either's: the C's pair set lies between them (to 5 %: it pairs at its own h)
    bounds = []
    i, j = integ._pairs(np.arange(len(c)))
    for i, j in ((i, j), (np.concatenate([i, j]), np.concatenate([j, i]))):
        vsig = np.zeros(len(c))
        np.maximum.at(vsig, i, c[i] + c[j])
        bounds.append(vsig)
    a = np.hypot(arr["ax"], arr["ay"])
    with np.errstate(divide="ignore"):
        force = np.where(a > 0, 0.25 * np.sqrt(h / a), np.inf)
    assert np.all(crit <= np.fmin(courant * h / bounds[0], force) * 1.05)
    assert np.all(crit >= np.fmin(courant * h / bounds[1], force) / 1.05)
    own = courant * h / c  # the particle's own Courant step (its own sound speed)
    hottest = np.zeros(len(c))
    np.maximum.at(hottest, i, c[j])
    cold_beside_hot = (hottest > 100 * c)  # a neighbour 100 times hotter
    calm = hottest < 1.5 * c  # negative control: no neighbour much hotter than itself
    assert cold_beside_hot.sum() >= 4 and calm.sum() > len(c) // 2
    # beside the blast the hot neighbour's c_j sets the step, far below its own
    assert np.all(crit[cold_beside_hot] < 1e-2 * own[cold_beside_hot])
    # among calm neighbours v_sig is c_i + c_j < 2.5 c_i: at least 0.4 of its own step (or the force's)
    assert np.all(crit[calm] >= np.fmin(0.4 * own[calm], force[calm]) * (1 - 1e-9))


def test_the_hot_gas_takes_the_smallest_criterion_and_the_cold_gas_its_own():
    integ = _sedov_integrator(16)
    integ.advance(2e-3)  # a blast under way: a hot interior, a shocked shell, cold gas
    vsig = integ._signal_speed()
    hot = vsig > integ.hot_fraction * vsig.max()
    _, worst, dt = integ._cycle_step()
    integ.hot_fraction = None  # negative control: every particle its own criterion
    _, worst_own, own = integ._cycle_step()
    assert worst == worst_own and 4 <= hot.sum() < len(vsig) // 2
    np.testing.assert_array_equal(dt[hot], np.full(hot.sum(), own.min()))
    np.testing.assert_array_equal(dt[~hot], own[~hot])
    assert np.count_nonzero(own[hot] > 2 * own.min()) >= 1  # the rule binds somewhere


@pytest.mark.parametrize("fraction", [0.0, 1.5, -0.2])
def test_a_bad_hot_fraction_is_refused(fraction):
    with pytest.raises(ValueError, match="hot_fraction must be in"):  # (before any model is read)
        BlockIntegrator(None, None, hot_fraction=fraction)


def test_the_limiters_neighbourhoods_hold_every_pair_and_not_the_whole_box_beside_a_large_h():
    from scipy.spatial import cKDTree

    from lagrange2c.simulate.blocksteps import _Geometry, _Grid, _Neighbourhoods

    rng = np.random.default_rng(3)
    geometry = _Geometry([-0.5, -0.5], [1.0, 1.0], [True, True], 2.0)
    x = rng.uniform(-0.5, 0.5, (3000, 2))
    r = np.hypot(x[:, 0], x[:, 1])
    reach = np.where(r < 0.1, 0.2, 0.03)  # a hot centre whose h is ~7 times the gas's, as a blast's
    active = np.flatnonzero(r < 0.2)  # the centre and a shell of the gas's h
    values = np.arange(1, len(active) + 1, dtype=np.int64)
    cap = _Neighbourhoods(geometry, x, reach).block_min(active, values)
    # the oracle: pairs within the larger reach of the two (k-d tree, periodic images)
    tree = cKDTree(x + 0.5, boxsize=1.0)
    found = cKDTree(x[active] + 0.5, boxsize=1.0).sparse_distance_matrix(
        tree, float(reach.max()), output_type="ndarray")
    i, j = active[found["i"]], found["j"]
    keep = found["v"] < np.maximum(reach[i], reach[j])
    want = np.full(len(x), _Grid.BIG)
    np.minimum.at(want, j[keep], values[found["i"][keep]])
    assert np.all(cap <= want)  # every pair is held (a superset: never a larger cap)
    # beyond the grids' slack: the centre's cells (1/14 of the box: at least a third of
    # its reach) and 3 more each way, along an axis
    far = np.abs(x).max(axis=1) > 0.1 + 4 / 14
    assert far.sum() > 1000 and np.all(cap[far] == _Grid.BIG)
    # negative control: one grid one largest reach wide puts the whole box beside the shell
    one = geometry.grid(x, float(reach.max())).block_min(active, values)
    assert np.all(one[far] < _Grid.BIG)


def test_the_cell_search_beside_a_blast_finds_every_pair_the_complete_host_lists_give(sedov):
    """The symmetric passes' layered search (beside the hot centre's larger reach)
    skips the cells no kernel reaches a block at a time: against complete host lists
    (every particle a candidate of every other: brute force) the results agree to
    round-off; negative control: lists within each particle's own reach alone miss
    the pairs that only the larger h of the two makes, and differ."""
    from scipy.spatial import cKDTree

    from lagrange2c.run.runtime import particle_state
    from lagrange2c.simulate.driver import scene_model

    scene = get("sedov_2d")
    final = sedov[8]["_snapshots"][-1]
    model = scene_model(scene, scene.initial(24))
    eqs, compiled = model.interface, model.compiled
    names = {a.name for a in eqs.arrays if a.role == "input"}
    fields = {k: np.asarray(final[k], float) for k in names if k in final and k not in ("x", "v", "m", "h")}
    cols = particle_state(eqs, final["x"], final["v"], final["m"], final["h"], fields)
    n, h = len(final["m"]), np.asarray(final["h"])
    # the layered branch runs where a block's reach is over twice a particle's own
    assert h.max() > 2.5 * h.min()
    cells = compiled.evaluate_columns(cols, threads=1)
    every = (np.arange(n + 1) * n, np.tile(np.arange(n), n))
    brute = compiled.evaluate_columns(cols, threads=1, neighbours=every)
    for key in ("ax", "ay", "rho", "vsig_max", "dA_dt"):
        # (the two sum in other orders, and h is solved to 1e-10: they agree to ~1e-10)
        scale = np.abs(brute[key]).max()
        np.testing.assert_allclose(cells[key], brute[key], rtol=0, atol=1e-8 * scale, err_msg=key)
    x = np.asarray(final["x"]) + 0.5
    tree = cKDTree(np.mod(x, 1.0), boxsize=1.0)
    reach = getattr(compiled.lib, f"{eqs.name}_kernel_reach")(1.0) * 1.2 * h  # (a margin for the h solve)
    own = [sorted(tree.query_ball_point(np.mod(x[i], 1.0), reach[i])) for i in range(n)]
    lists = (np.concatenate([[0], np.cumsum([len(o) for o in own])]), np.concatenate(own))
    partial = compiled.evaluate_columns(cols, threads=1, neighbours=lists)
    assert np.abs(partial["ax"] - brute["ax"]).max() > 1e-3 * np.abs(brute["ax"]).max()


def _brute_block_min(near, idx, values):
    """The limiter's neighbourhoods by their definition, pair by pair: receiver p and
    source a meet on the grid of the larger of their levels, where their cells are
    within its radius along every axis (around a periodic axis the shorter way)."""
    out = np.full(near.n, np.iinfo(np.int64).max)
    grids = {int(lev): (grid, radius) for lev, grid, radius in near.grids}
    for k, a in enumerate(idx):
        on = np.maximum(near.level, near.level[a])
        for lev, (grid, radius) in grids.items():
            meet = on == lev
            for axis, cells in enumerate(grid.shape):
                gap = np.abs(grid.coords[axis].astype(np.int64) - int(grid.coords[axis][a]))
                if grid.periodic[axis]:
                    gap = np.minimum(gap, cells - gap)
                meet &= gap <= radius
            out[meet] = np.minimum(out[meet], values[k])
    return out


@pytest.mark.parametrize("periodic", [(True, True), (False, True), (False, False, True)])
def test_the_limiters_block_minimum_over_boxes_equals_its_definition_pair_by_pair(periodic):
    """The block minimum is taken on the box of cells the sources cover, not the whole
    grid (a wrapped box, a box as wide as the axis, an open edge): against every pair
    tested one by one it is equal; negative control: the sources' own cells alone (the
    radius dropped) give a larger minimum somewhere."""
    from lagrange2c.simulate.blocksteps import _Geometry, _Grid, _Neighbourhoods

    rng = np.random.default_rng(7)
    d = len(periodic)
    geometry = _Geometry([-0.5] * d, [1.0] * d, list(periodic), 2.0)
    x = rng.uniform(-0.5, 0.5, (500 if d == 2 else 300, d))
    x[:40, 0] = rng.uniform(0.45, 0.5, 40)  # (a cluster at the edge: its box wraps when periodic)
    r = np.linalg.norm(x, axis=1)
    reach = np.where(r < 0.15, 0.25, 0.04) * rng.uniform(0.9, 1.1, len(x))  # a hot centre, as a blast's
    near = _Neighbourhoods(geometry, x, reach)
    assert len(near.grids) >= 3
    for active in (np.flatnonzero(r < 0.2), np.arange(40), rng.choice(len(x), 60, replace=False)):
        values = rng.integers(1, 1000, len(active)).astype(np.int64)
        want = _brute_block_min(near, active, values)
        np.testing.assert_array_equal(near.block_min(active, values), want)
        # the C's (limiter_c; no rounds: the block minimum of the steps as given, ratio 1)
        steps, cap = near.caps(active, values, 1, 0)
        np.testing.assert_array_equal(cap, want)
        np.testing.assert_array_equal(steps, values)
    # one grid (a single level), the box the whole axis wide where a source sits at each end
    grid = geometry.grid(x, 0.1)
    ends = np.array([int(np.argmin(x[:, 0])), int(np.argmax(x[:, 0]))])
    got = grid.block_min(ends, np.array([5, 3]), 2)
    want = np.full(len(x), _Grid.BIG)
    for k, a in enumerate(ends):
        meet = np.ones(len(x), bool)
        for axis, cells in enumerate(grid.shape):
            gap = np.abs(grid.coords[axis].astype(np.int64) - int(grid.coords[axis][a]))
            meet &= (np.minimum(gap, cells - gap) if periodic[axis] else gap) <= 2
        want[meet] = np.minimum(want[meet], [5, 3][k])
    np.testing.assert_array_equal(got, want)
    assert np.any(grid.block_min(ends, np.array([5, 3]), 0) > want)


def test_a_subset_beside_the_blast_gets_the_full_evaluations_results_bit_for_bit(sedov):
    """The subset evaluation computes the blocks' reach (l2c_block_reaches) only where
    its active particles lie: on the blast's state, with h varying by more than 2.5
    times, particles beside the large-h centre (whose search is that reach) get the
    full evaluation's outputs bit for bit, with one thread and two."""
    import types

    from test_codegen_subset import _converged, _host_arrays, _subset

    from lagrange2c.run.runtime import particle_state
    from lagrange2c.simulate.driver import scene_model

    scene = get("sedov_2d")
    final = sedov[8]["_snapshots"][-1]
    built = scene_model(scene, scene.initial(24))
    eqs = built.interface
    model = types.SimpleNamespace(compiled=built.compiled, name=eqs.name, equations=eqs)
    names = {a.name for a in eqs.arrays if a.role == "input"}
    fields = {k: np.asarray(final[k], float) for k in names if k in final and k not in ("x", "v", "m", "h")}
    cols = particle_state(eqs, final["x"], final["v"], final["m"], final["h"], fields)
    assert np.asarray(final["h"]).max() > 2.5 * np.asarray(final["h"]).min()
    # (the particles nearest the largest h, around the periodic box: the centre and beside it)
    x, h = np.asarray(final["x"]), np.asarray(final["h"])
    gap = x - x[np.argmax(h)]
    r = np.hypot(*(gap - np.round(gap)).T)
    for threads in (1, 2):
        full = _converged(model, cols, threads=threads)
        active = np.sort(np.argsort(r)[:120:2])
        out, _ = _host_arrays(model, full, active)
        inout = {a.name: cols[a.name].copy() for a in eqs.arrays_with_role("inout")}
        code, _ = _subset(model, {k: v for k, v in cols.items() if k not in inout}, {**out, **inout}, active,
                          threads=threads, h_tolerance=1e-6)
        assert code == 0
        for name in ("ax", "ay", "rho", "vsig_max", "dA_dt", "h"):
            assert np.array_equal({**out, **inout}[name][active], full[name][active]), name


def test_the_outputs_of_a_block_run_are_a_full_evaluations_at_the_final_state_without_one():
    """advance ends with the per-particle pass alone (NAME_evaluate_outputs): the energies,
    pressures and sound speeds of a full evaluation at the final x, v and A, to the h
    solve's round-off (a tight tolerance), with no full evaluation for them.  Control:
    the sync point's own values (before the pass, the kicked v) are far from them."""
    from lagrange2c.run.runtime import particle_state, totals
    from lagrange2c.simulate.driver import scene_model

    scene = get("sedov_2d")
    state = scene.initial(24)
    model = scene_model(scene, state)
    eqs, compiled = model.interface, model.compiled
    fields = {k: np.asarray(state[k], float) for k in state if k in {a.name for a in eqs.arrays}
              and k not in ("x", "v", "m", "h")}
    cols = particle_state(eqs, state["x"], state["v"], state["m"], state["h"], fields)
    integ = BlockIntegrator(compiled, cols, max_bins=8, threads=1, h_tolerance=1e-14)
    seen, real = [], integ._evaluate_outputs

    def spy():
        seen.append(integ.arrays["energy"].copy())
        real()

    integ._evaluate_outputs = spy
    integ.advance(2e-3)  # a blast under way
    assert integ._outputs is not None and integ.outputs_evaluations == 0 and len(seen) == 1
    # (one bin: the global step's full evaluation for the outputs, as the bit-for-bit test needs)
    assert BlockIntegrator(compiled, cols, max_bins=0, threads=1)._outputs is None
    got = {k: integ.arrays[k].copy() for k in ("energy", "pressure", "sound_speed", "u")}
    total = float(totals(eqs, integ.arrays, integ.arrays)["total_energy"])
    integ._evaluate(np.arange(len(integ.ids)))  # the truth: a full evaluation of the final state
    for key, value in got.items():
        np.testing.assert_allclose(value, integ.arrays[key], rtol=1e-12, atol=0, err_msg=key)
    truth = float(totals(eqs, integ.arrays, integ.arrays)["total_energy"])
    assert abs(total - truth) < 1e-13 * abs(truth)
    stale = float(np.sum(seen[0]))
    assert abs(stale - truth) > 1e-8 * abs(truth)  # (the sync point's energies: not the final state's)


def test_the_limiters_caps_are_the_fixed_point_of_the_block_minimum_recomputed_whole():
    """_limited recomputes the block minimum only from the sources whose step a cap
    lowered; the oracle recomputes it from every source until nothing changes (the
    definition).  A hot centre of short steps beside long ones: more than one round."""
    from lagrange2c.simulate.blocksteps import LIMITER_RATIO, _Geometry, _Neighbourhoods

    rng = np.random.default_rng(11)
    geometry = _Geometry([-0.5, -0.5], [1.0, 1.0], [True, True], 2.0)
    x = rng.uniform(-0.5, 0.5, (800, 2))
    r = np.linalg.norm(x, axis=1)
    h = np.where(r < 0.15, 0.06, 0.015) * rng.uniform(0.9, 1.1, len(x))
    integ = BlockIntegrator.__new__(BlockIntegrator)  # (the limiter reads only these)
    integ._geometry, integ.axes, integ.arrays = geometry, ("x", "y"), {"x": x[:, 0], "y": x[:, 1], "h": h}
    integ.limiter_pairs = False  # (the levels' blocks of cells: the superset kept as an option)
    rounds = 0
    for active in (np.flatnonzero(r < 0.3), np.union1d(np.flatnonzero(r < 0.05), np.arange(0, 800, 3))):
        new = np.where(r[active] < 0.05, 1, 256).astype(np.int64)
        new[rng.random(len(active)) < 0.3] = 64
        near = _Neighbourhoods(geometry, x, geometry.support * h)
        want = new.copy()
        while True:
            cap_want = near.block_min(active, LIMITER_RATIO * want)
            capped = np.minimum(want, cap_want[active])
            if np.array_equal(capped, want):
                break
            want, rounds = capped, rounds + 1
        got, cap = integ._limited(active, new)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(cap, cap_want)
        assert not np.array_equal(got, new)  # (control: the caps did lower steps)
    assert rounds >= 3  # (the chain of caps took more than one round)


def _pair_fixed_point(geometry, x, h, active, new):
    """The pair limiter's definition: the active particles' steps ``new`` capped at
    LIMITER_RATIO times the least step of an active particle within the larger kernel reach
    of the two (k-d tree pairs, _Geometry.pairs, both ways), the least recomputed from every
    source until nothing changes; returns those steps and each particle's cap."""
    from lagrange2c.simulate.blocksteps import LIMITER_RATIO

    big = np.iinfo(np.int64).max
    i, j = geometry.pairs(x, h, np.arange(len(x)))
    src, dst = np.concatenate([i, j]), np.concatenate([j, i])
    on = np.zeros(len(x), bool)
    on[active] = True
    keep = on[src]
    want, value = new.copy(), np.full(len(x), big, np.int64)
    while True:
        value[active] = LIMITER_RATIO * want
        cap = np.full(len(x), big, np.int64)
        np.minimum.at(cap, dst[keep], value[src[keep]])
        capped = np.minimum(want, cap[active])
        if np.array_equal(capped, want):
            return want, cap
        want = capped


@pytest.mark.parametrize("periodic", [(True, True), (True, False), (False, True, True)])
def test_the_pair_limiters_caps_are_the_fixed_point_over_the_pairs_within_the_larger_reach(periodic):
    """The pair limiter (limiter_c.pairs): the oracle is the definition, the pairs within
    the larger kernel reach of the two from a k-d tree (_Geometry.pairs, each particle's
    own reach, both ways), its least recomputed from every source until nothing changes.
    With a bound (each particle's step, or ticks to its step's end) the steps are the
    same and the caps the same wherever one binds (below the bound: what lowers a step or
    wakes a particle), at least the bound elsewhere.  Control: the levels' blocks of
    cells (the superset) cap more particles."""
    from lagrange2c.simulate.blocksteps import LIMITER_RATIO, _Geometry

    big = np.iinfo(np.int64).max
    rng = np.random.default_rng(5)
    d = len(periodic)
    geometry = _Geometry([-0.5] * d, [1.0] * d, list(periodic), 2.0)
    x = rng.uniform(-0.5, 0.5, (900, d))
    r = np.linalg.norm(x, axis=1)
    # (3D: h three times the 2D one, as many neighbours at 900 particles)
    h = np.where(r < 0.15, 0.06, 0.015) * rng.uniform(0.9, 1.1, len(x)) * (3.0 if d == 3 else 1.0)
    integ = BlockIntegrator.__new__(BlockIntegrator)
    integ._geometry, integ.axes = geometry, ("x", "y", "z")[:d]
    integ.arrays = {**{a: x[:, k] for k, a in enumerate(integ.axes)}, "h": h}
    integ._median_reach = None  # (the cell width: taken at the first call, as at a cycle's opening)
    for active in (np.flatnonzero(r < 0.3), np.union1d(np.flatnonzero(r < 0.05), np.arange(0, 900, 3))):
        new = np.where(r[active] < 0.05, 1, 256).astype(np.int64)
        new[rng.random(len(active)) < 0.3] = 64
        want, cap_want = _pair_fixed_point(geometry, x, h, active, new)
        integ.limiter_pairs = True
        got, cap = integ._limited(active, new)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(cap, cap_want)
        assert not np.array_equal(got, new)  # (the caps did lower steps)
        bound = rng.integers(1, 300, len(x))
        bound[active] = new
        got_b, cap_b = integ._limited(active, new, bound)
        np.testing.assert_array_equal(got_b, want)
        # a cap binds where it is below the bound (a step lowered, an idle particle woken):
        # there it is the definition's; elsewhere at least the bound (a source whose value
        # is at or above every receiver's bound is skipped: 4 * 256 here)
        binds = cap_want < bound
        np.testing.assert_array_equal(cap_b[binds], cap_want[binds])
        assert np.all(cap_b[~binds] >= bound[~binds]) and binds.sum() > 10
        assert np.count_nonzero(cap_b != cap_want) > 0  # (the skipped sources' caps: none binds)
        could = bound > LIMITER_RATIO * new.min()
        assert np.all(cap_b[~could] == big) and (~could).sum() > 0
        integ.limiter_pairs = False  # control: the superset
        got_cells, cap_cells = integ._limited(active, new)
        assert np.all(cap_cells <= cap_want) and np.count_nonzero(cap_cells < cap_want) > 10


def test_the_limiters_c_source_is_c99_and_warning_free_alone():
    """The C of limiter_c, compiled alone as the project's C must be (cffi's glue, which
    its module adds, is not -pedantic clean, so the module itself is built without)."""
    import shutil
    import subprocess

    from lagrange2c.simulate import limiter_c

    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    with tempfile.TemporaryDirectory() as tmp:
        for name, text in limiter_c.SOURCES.items():
            pathlib.Path(tmp, name).write_text(text)
        done = subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-Wshadow", "-Werror", "-pedantic", "-O2",
                               "-c", "l2c_limiter.c", "-o", "l2c_limiter.o"], cwd=tmp, capture_output=True,
                              text=True)
    assert done.returncode == 0, done.stderr


def test_the_limiters_c_refuses_a_grid_index_out_of_range():
    from lagrange2c.simulate import limiter_c

    t = [np.array([0.1, 0.5]), np.array([0.2, 0.7])]
    grids = [((4, 4), (4.0, 4.0), 1)]
    with pytest.raises(ValueError, match="bad arguments"):
        limiter_c.caps(t, (True, True), np.array([0, 1]), grids, np.array([0]), np.array([1]), 4, 1)
    steps, cap = limiter_c.caps(t, (True, True), np.array([0, 0]), grids, np.array([0]), np.array([2]), 4, 1)
    assert list(cap) == [8, np.iinfo(np.int64).max]  # (control: one grid index in range runs)


def test_a_subsets_per_particle_pass_over_its_windows_alone_reads_no_stale_neighbour():
    """A subset runs the per-particle pass only over its active particles' windows
    (l2c_subset_window), not every particle: on a workspace whose per-particle results
    are another state's (a full evaluation with other v and A before it), the active
    particles' outputs are the full evaluation's at this state bit for bit, for cold
    particles far from the blast (small windows) and hot ones beside it.  Control: the
    other state's A given to the subset changes those outputs (what is compared is
    sensitive to the per-particle pass)."""
    made = []

    def keep(compiled, cols, **kw):
        made.append(BlockIntegrator(compiled, cols, max_bins=8, **kw))
        return made[-1]

    run_scene(get("sedov_2d"), n=32, t_end=0.02, threads=1, write_files=False, integrator=keep)
    integ = made[-1]
    arr, n = integ.arrays, len(integ.ids)
    everyone = np.arange(n)
    integ.opt.h_tolerance = 1e-6  # (Newton from the converged h then keeps it: test_codegen_subset)
    for _ in range(4):
        h0 = arr["h"].copy()
        integ._evaluate(everyone)
        if np.array_equal(arr["h"], h0):
            break
    assert np.array_equal(arr["h"], h0)
    ref = {k: v.copy() for k, v in arr.items()}
    r = np.hypot(arr["x"], arr["y"])
    outputs = ("ax", "ay", "dA_dt", "vsig_max", "pressure", "rho", "h")

    def subset(active, stale_A=None):
        for k in ("vx", "vy"):  # another state's per-particle results in the workspace
            arr[k] *= 1.7
        arr["A"] *= 1.3
        integ._evaluate(everyone)
        for k, v in ref.items():
            np.copyto(arr[k], v)
        if stale_A is not None:
            arr["A"][:] = stale_A
        integ._evaluate(active)
        return {k: arr[k][active].copy() for k in outputs}

    for active in (np.sort(np.argsort(-r)[:40]), np.sort(np.argsort(r)[:30])):
        got = subset(active)
        for k in outputs:
            np.testing.assert_array_equal(got[k], ref[k][active], err_msg=k)
    other = subset(active, stale_A=1.3 * ref["A"])
    assert not np.array_equal(other["ax"], ref["ax"][active])


# -- outputs inside a cycle (session 14) ---------------------------------------------------


def _final(summary):
    return summary["_snapshots"][-1]


def test_more_output_times_leave_the_final_state_bit_for_bit_and_forced_syncs_do_not():
    """The cycles run through the output times (each snapshot the state drifted and
    predicted, the integration's arrays put back after it): a run with 7 snapshot
    intervals ends in the state of one with a single interval, bit for bit.  Control:
    with every output time a forced sync point the trajectory differs."""
    one = _run("sedov_2d", 24, 0.05, block_steps=8, snapshots=1, block_sync_outputs=False)
    seven = _run("sedov_2d", 24, 0.05, block_steps=8, snapshots=7, block_sync_outputs=False)
    scene = dataclasses.replace(get("sedov_2d"), n_outputs=7)
    synced = run_scene(scene, n=24, t_end=0.05, threads=1, write_files=False, block_steps=8,
                       block_sync_outputs=True)
    assert seven["block_steps"]["outputs"] == "predicted" and synced["block_steps"]["outputs"] == "synced"
    assert len(seven["_snapshots"]) == 8 and seven["t_end"] == one["t_end"] == 0.05
    assert seven["block_steps"]["particle_evaluations"] == one["block_steps"]["particle_evaluations"]
    keys = [k for k in _final(one) if isinstance(_final(one)[k], np.ndarray)]
    assert {"x", "v", "h", "rho", "A", "energy", "pressure"} <= set(keys)
    for key in keys:
        np.testing.assert_array_equal(_final(seven)[key], _final(one)[key], err_msg=key)
    assert not np.array_equal(_final(synced)["x"], _final(one)["x"])
    assert synced["block_steps"]["particle_evaluations"] != one["block_steps"]["particle_evaluations"]


def test_a_snapshot_inside_a_cycle_is_the_predicted_state_near_a_fresh_evaluation_of_it():
    """A snapshot time inside a cycle: the state drifted to it, v and fields predicted,
    rho and h predicted by the density rate, energies from the per-particle pass.  Its
    total energy against a full evaluation of the same x, v, A (the oracle): within
    2e-3 relative (Sedov 2D n = 24 measured 4e-5 to 8e-4 over its snapshots, the run's
    own energy error 7e-3), its rho closer to that evaluation's than the last sync
    point's (unpredicted) rho.  Control: with forced syncs the snapshot is a sync point
    and agrees with the fresh evaluation to the h solve's round-off (h_tolerance 1e-14).  Then the run goes on from the
    arrays put back, the fresh evaluation on the snapshot's arrays notwithstanding, to
    the final state of a run never stopped there, bit for bit."""
    from lagrange2c.run.runtime import totals

    t_out, t_end = 0.0123, 0.03
    integ = _sedov_integrator(24, horizon=t_end, sync_outputs=False)
    eqs = integ.eqs
    integ.advance(t_out)
    assert integ._cyc is not None and integ.clock.t == t_out  # (inside a cycle, at the output time)
    saved, t_sync = integ._parked
    assert t_sync < t_out
    energy = float(totals(eqs, integ.arrays, integ.arrays)["total_energy"])
    predicted_rho = integ.arrays["rho"].copy()
    integ._evaluate(np.arange(len(integ.ids)))  # the oracle: a full evaluation of the snapshot's state
    fresh = float(totals(eqs, integ.arrays, integ.arrays)["total_energy"])
    off = abs(energy - fresh) / abs(fresh)
    assert 1e-6 < off < 2e-3
    moved = np.abs(saved["rho"] - integ.arrays["rho"]) > 1e-6
    assert moved.sum() >= 10
    assert np.median(np.abs(predicted_rho - integ.arrays["rho"])[moved]) \
        < 0.5 * np.median(np.abs(saved["rho"] - integ.arrays["rho"])[moved])
    integ.advance(t_end)
    straight = _sedov_integrator(24, horizon=t_end, sync_outputs=False)
    straight.advance(t_end)
    for key in ("x", "v", "h", "rho", "A"):
        np.testing.assert_array_equal(integ.state()[key], straight.state()[key], err_msg=key)

    synced = _sedov_integrator(24, horizon=t_end, sync_outputs=True, h_tolerance=1e-14)
    synced.advance(t_out)
    assert synced._cyc is None and synced.clock.t == pytest.approx(t_out, rel=1e-12)
    energy = float(totals(eqs, synced.arrays, synced.arrays)["total_energy"])
    synced._evaluate(np.arange(len(synced.ids)))
    assert abs(energy - float(totals(eqs, synced.arrays, synced.arrays)["total_energy"])) < 1e-12 * abs(energy)


def test_a_cycle_ends_early_where_the_hot_gass_criterion_has_doubled(monkeypatch):
    """In a long cycle the hot gas would keep the step of the cycle's start while the blast
    cools (its criterion grows): the cycle ends, re-planned, once the smallest fresh
    criterion is twice that step.  Control: without that rule (RENEW infinite) the same
    run takes over 1.3 times the evaluations (Sedov 2D n = 48 to t = 0.04, 120 940
    against 88 657 measured)."""
    from lagrange2c.simulate import blocksteps

    renewed = _run("sedov_2d", 48, 0.04, block_steps=8, block_sync_outputs=False)["block_steps"]
    monkeypatch.setattr(blocksteps, "RENEW", np.inf)
    stale = _run("sedov_2d", 48, 0.04, block_steps=8, block_sync_outputs=False)["block_steps"]
    assert renewed["renewed"] >= 1 and stale["renewed"] == 0
    assert stale["particle_evaluations"] > 1.3 * renewed["particle_evaluations"]
    assert renewed["unresolved"] == stale["unresolved"] == 0


def test_the_cli_flag_syncs_the_block_runs_outputs(tmp_path):
    import json

    from lagrange2c.cli import main

    for flag, outputs in (([], "synced"), (["--block-through-outputs"], "predicted")):
        out = tmp_path / outputs
        assert main(["run", "sound_wave_1d", "--particles", "16", "--t-end", "0.02", "--block-steps", "4",
                     "--threads", "1", "--out", str(out), *flag]) == 0
        assert json.loads((out / "summary.json").read_text())["block_steps"]["outputs"] == outputs


# -- the pair limiter as a run option (session 15) -----------------------------------------


def _block(made, **kwargs):
    """An integrator factory for run_scene's ``integrator`` that keeps what it made."""
    def make(compiled, cols, **kw):
        made.append(BlockIntegrator(compiled, cols, max_bins=8, **kwargs, **kw))
        return made[-1]
    return make


def test_run_scenes_pair_limiter_option_gives_the_integrators_own_trajectory_bit_for_bit(sedov):
    """``run_scene(block_pair_limiter=...)`` against a BlockIntegrator built by hand with
    ``limiter_pairs`` (the oracle: the class the option must reach), every array of the
    final state and the evaluations the same; the option absent is the default's run
    (the module's fixture: blocksteps.LIMITER_PAIRS).  Control: the two limiters'
    trajectories differ (the pairs cap fewer cold particles)."""
    from lagrange2c.simulate.blocksteps import LIMITER_PAIRS

    finals = {}
    for pairs in (True, False):
        made = []
        option = _run("sedov_2d", 24, 0.05, block_steps=8, block_pair_limiter=pairs)
        by_hand = _run("sedov_2d", 24, 0.05, integrator=_block(made, horizon=0.05, limiter_pairs=pairs))
        assert option["block_steps"]["limiter_pairs"] is pairs and made[-1].limiter_pairs is pairs
        assert option["block_steps"]["particle_evaluations"] == made[-1].evaluations
        for key in ("x", "v", "h", "rho", "A"):
            np.testing.assert_array_equal(_final(option)[key], _final(by_hand)[key], err_msg=key)
        finals[pairs] = option
    default = sedov[8]
    assert default["block_steps"]["limiter_pairs"] is LIMITER_PAIRS
    for key in ("x", "v", "h", "rho", "A"):
        np.testing.assert_array_equal(_final(default)[key], _final(finals[LIMITER_PAIRS])[key], err_msg=key)
    assert not np.array_equal(_final(finals[True])["x"], _final(finals[False])["x"])
    assert finals[True]["block_steps"]["particle_evaluations"] != finals[False]["block_steps"]["particle_evaluations"]


def test_the_pair_limiter_option_gives_a_blast_states_caps_of_the_pairs_definition():
    """On a Sedov 2D n = 16 state under way (a hot centre, cold gas around), the
    integrator run_scene builds with the option on (blocksteps.block_integrator) caps
    the steps as the definition over the k-d tree's pairs does (_pair_fixed_point), steps
    and caps alike.  Control: with the option off the levels' blocks of cells cap more."""
    from lagrange2c.simulate.blocksteps import block_integrator

    def fail(problem):
        return SpecError(problem)

    caps = {}
    for pairs in (True, False):
        integ = _sedov_integrator(16, make=block_integrator(8, None, "cpu", fail, horizon=0.01,
                                                            limiter_pairs=pairs))
        assert integ.limiter_pairs is pairs
        integ.advance(2e-3)  # (the blast under way)
        vsig = integ._signal_speed()
        hot = vsig > 0.05 * vsig.max()
        active = np.union1d(np.flatnonzero(hot), np.arange(0, len(vsig), 5))
        new = np.where(hot[active], 1, 256).astype(np.int64)
        new[active % 3 == 0] = 64
        x = np.column_stack([integ.arrays[a] for a in integ.axes])
        want, cap_want = _pair_fixed_point(integ._geometry, x, integ.arrays["h"], active, new)
        got, caps[pairs] = integ._limited(active, new)
        if pairs:
            np.testing.assert_array_equal(got, want)
            np.testing.assert_array_equal(caps[pairs], cap_want)
            assert not np.array_equal(got, new) and 4 <= hot.sum() < len(vsig) // 2
    assert np.all(caps[False] <= caps[True]) and np.count_nonzero(caps[False] < caps[True]) > 10


def test_the_cli_flags_choose_the_block_runs_limiter(tmp_path):
    import json

    from lagrange2c.cli import main
    from lagrange2c.simulate.blocksteps import LIMITER_PAIRS

    for flag, pairs in (([], LIMITER_PAIRS), (["--block-pair-limiter"], True), (["--no-block-pair-limiter"], False)):
        out = tmp_path / (flag[0][2:] if flag else "absent")
        assert main(["run", "sound_wave_1d", "--particles", "16", "--t-end", "0.02", "--block-steps", "4",
                     "--threads", "1", "--out", str(out), *flag]) == 0
        assert json.loads((out / "summary.json").read_text())["block_steps"]["limiter_pairs"] is pairs


class _DefinitionLimiter(BlockIntegrator):
    """The pair limiter's caps from its definition over the k-d tree's pairs
    (_pair_fixed_point: every source, every cap exact), in place of limiter_c.pairs."""

    def _pair_caps(self, active, new, bound=None):
        x = np.column_stack([self.arrays[a] for a in self.axes])
        return _pair_fixed_point(self._geometry, x, self.arrays["h"], np.asarray(active), np.asarray(new))


def test_the_pair_limiters_run_is_its_definitions_run_bit_for_bit(monkeypatch):
    """A Sedov 2D block run with the pair limiter in C (which skips the sources that bind
    no receiver, and leaves a cap that binds nothing as it falls) against the same run with
    every cap from the definition over the k-d tree's pairs: every final array, the
    evaluations and the woken particles the same, bit for bit (the woken: a cap binds an
    idle particle where it is below the ticks to its step's end).  Control: a limiter
    ratio of 2 changes the run (so the comparison sees the caps)."""
    from lagrange2c.simulate import blocksteps

    runs = {}
    for label, cls in (("c", BlockIntegrator), ("definition", _DefinitionLimiter)):
        made = []

        def make(compiled, cols, cls=cls, made=made, **kw):
            made.append(cls(compiled, cols, max_bins=8, horizon=0.05, limiter_pairs=True, **kw))
            return made[-1]

        runs[label] = (_run("sedov_2d", 32, 0.05, integrator=make), made[-1])
    (c_run, c_integ), (d_run, d_integ) = runs["c"], runs["definition"]
    assert c_integ.woken > 10 and c_integ.woken == d_integ.woken
    assert c_integ.evaluations == d_integ.evaluations
    for key in ("x", "v", "h", "rho", "A"):
        np.testing.assert_array_equal(_final(c_run)[key], _final(d_run)[key], err_msg=key)
    made = []
    monkeypatch.setattr(blocksteps, "LIMITER_RATIO", 2)  # control: a tighter limiter changes the run
    control = _run("sedov_2d", 32, 0.05, integrator=_block(made, horizon=0.05, limiter_pairs=True))
    assert made[-1].evaluations != c_integ.evaluations
    assert not np.array_equal(_final(control)["x"], _final(c_run)["x"])


def test_the_idle_particles_are_evaluated_predicted_and_put_back_the_active_ones_as_they_were():
    """At a sync point of a Sedov 2D n = 16 blast, the evaluation sees each idle particle's
    velocity and heat field moved by its rate to the sync point (value + shift * rate, the
    oracle written here from GADGET's VelPred), every active one's exactly as it was (-0.0
    included: what x + -0.0 leaves), and afterwards every idle value is back bit for bit.
    Control: the shift is not zero for the idle (so the comparison sees the prediction)."""
    integ = _sedov_integrator(16, max_bins=8, horizon=0.01)
    integ.advance(2e-3)  # (the blast under way: the rates are not zero)
    n = len(integ.ids)
    active = np.arange(0, n, 7)
    idle = np.ones(n, bool)
    idle[active] = False
    integ.arrays["vx"][active[:3]] = -0.0  # (a signed zero at an active particle must stay one)
    start, end, s = np.zeros(n, np.int64), np.full(n, 8, np.int64), 3
    end[active] = s
    tick = 1e-4
    before = {f: integ.arrays[f].copy() for f, _ in integ.kicked}
    shift = ((s - start) - 0.5 * (end - start)) * tick
    want = {f: np.where(idle, before[f] + shift * integ.arrays[rate], before[f]) for f, rate in integ.kicked}
    seen = {}

    def spy(act):
        seen.update({f: integ.arrays[f].copy() for f, _ in integ.kicked})
        seen["active"] = np.array(act)

    integ._evaluate = spy  # (the C left out: only what it would read)
    integ._evaluate_predicted(active, idle, s, start, end, tick)
    np.testing.assert_array_equal(seen["active"], active)
    for f, _ in integ.kicked:
        np.testing.assert_array_equal(seen[f], want[f], err_msg=f)
        np.testing.assert_array_equal(integ.arrays[f], before[f], err_msg=f)
        assert np.count_nonzero(seen[f][idle] != before[f][idle]) > n // 4, f  # control
    assert np.all(np.signbit(seen["vx"][active[:3]]))


def test_the_drift_moves_h_by_its_growth_and_leaves_it_where_the_growth_is_out_of_bounds():
    """h *= 1 - dt drho_dt / (d rho) for every particle whose factor is within (0.5, 2), h
    unchanged elsewhere (oracle: the factor computed here).  Control: some factors are out
    of bounds and some h move, so both branches are seen."""
    integ = _sedov_integrator(16, max_bins=8, horizon=0.01)
    integ.advance(2e-3)
    arr = integ.arrays
    arr["drho_dt"][:5] = arr["rho"][:5] * 1e6  # (factors far below 0.5)
    arr["drho_dt"][5:8] = np.nan  # (a NaN factor: no move either)
    h, dt = arr["h"].copy(), 1e-4
    grow = 1.0 - dt * arr["drho_dt"] / (2.0 * arr["rho"])
    with np.errstate(invalid="ignore"):
        inside = (grow > 0.5) & (grow < 2.0)
    want = np.where(inside, h * grow, h)
    integ._drift(dt, predict=False)
    np.testing.assert_array_equal(arr["h"], want)
    assert np.count_nonzero(~inside) >= 8 and np.count_nonzero(arr["h"] != h) > 10


def test_the_pair_limiters_binding_caps_do_not_depend_on_its_cell_width():
    """Why the pair limiter's cell width is taken once a cycle (at its opening call) and
    not at each call: on a Sedov 2D n = 16 blast state the steps and every cap below its
    bound are the same on grids of cells 0.3, 1 and 3 times the median reach (the oracle:
    the pairs' definition, _pair_fixed_point, for the steps).  Control: a limiter ratio of 2
    gives other steps."""
    from lagrange2c.simulate import limiter_c
    from lagrange2c.simulate.blocksteps import LIMITER_RATIO, MAX_BINS

    integ = _sedov_integrator(16, max_bins=8, horizon=0.01)
    integ.advance(2e-3)
    g, x = integ._geometry, [integ.arrays[a] for a in integ.axes]
    reach = g.support * integ.arrays["h"]
    vsig = integ._signal_speed()
    hot = vsig > 0.05 * vsig.max()
    active = np.union1d(np.flatnonzero(hot), np.arange(0, len(vsig), 5))
    new = np.where(hot[active], 1, 256).astype(np.int64)
    bound = np.full(len(reach), 512, np.int64)
    bound[active] = new

    def caps(width, ratio=LIMITER_RATIO):
        return limiter_c.pairs(x, g.lower, g.size, g.periodic, reach, width, active, new, ratio,
                               MAX_BINS + 1, bound)

    median = float(np.median(reach))
    steps, cap = caps(median)
    want, _ = _pair_fixed_point(g, np.column_stack(x), integ.arrays["h"], active, new)
    np.testing.assert_array_equal(steps, want)
    binding = cap < bound
    assert 10 < np.count_nonzero(binding) < len(reach)
    for factor in (0.3, 3.0):
        other_steps, other_cap = caps(factor * median)
        np.testing.assert_array_equal(other_steps, steps)
        np.testing.assert_array_equal(other_cap < bound, binding)
        np.testing.assert_array_equal(other_cap[binding], cap[binding])
    assert not np.array_equal(caps(median, ratio=2)[0], steps)  # control
