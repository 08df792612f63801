"""Host-supplied neighbour lists (CSR) give the same results as the built-in cell list."""

import numpy as np
import pytest
from conftest import example

from lagrange2c.api import load
from lagrange2c.errors import EvaluationError
from lagrange2c.verify.check import random_state


def csr_within(x, radius):
    """Brute-force candidate lists: every j within `radius` of i (i itself included)."""
    d = np.sqrt(((x[:, None, :] - x[None, :, :]) ** 2).sum(-1))
    rows = [np.flatnonzero(row < radius) for row in d]
    offsets = np.concatenate([[0], np.cumsum([len(r) for r in rows])])
    return offsets, np.concatenate(rows)


@pytest.mark.parametrize("name", ["polytrope_2d", "adaptive_polytrope_3d", "rotating_frame_2d"])
def test_csr_lists_match_the_cell_list(name):
    model = load(example(name)).compiled
    spec = load(example(name)).spec
    st = random_state(spec, 400, seed=3)
    cell = model.evaluate(st["x"], st["v"], st["m"], st["h"], h_tolerance=1e-14)
    # generous candidates: the largest reach the adaptive h can grow to, plus a margin
    reach = 2.5 * float(spec.kernel.support) * max(cell["h"].max(), st["h"].max())
    host = model.evaluate(st["x"], st["v"], st["m"], st["h"], h_tolerance=1e-14,
                          neighbours=csr_within(st["x"], reach))
    for key in ("rho", "a", "drho_dt", "h"):
        scale = np.abs(cell[key]).max()
        assert np.abs(host[key] - cell[key]).max() <= 1e-12 * scale, key


def test_malformed_lists_are_an_error_code():
    model = load(example("polytrope_2d")).compiled
    st = random_state(load(example("polytrope_2d")).spec, 10, seed=1)
    offsets = np.arange(11)
    indices = np.full(10, 99)  # out of range
    with pytest.raises(EvaluationError, match=r"neighbour lists are malformed \(offsets, indices, order, or i missing\) \(particle 0"):
        model.evaluate(st["x"], st["v"], st["m"], st["h"], neighbours=(offsets, indices))


@pytest.mark.parametrize("name", ["polytrope_2d", "adaptive_polytrope_3d"])
def test_density_and_force_stages_compose_to_evaluate(name):
    from lagrange2c.run.runtime import particle_state

    model = load(example(name))
    st = random_state(model.spec, 300, seed=2)
    cols = particle_state(model.equations, st["x"], st["v"], st["m"], st["h"])
    whole = model.compiled.evaluate_columns(cols, h_tolerance=1e-14)
    outs = model.compiled.evaluate_columns(cols, h_tolerance=1e-14, stage="density")
    outs = model.compiled.evaluate_columns(cols, h_tolerance=1e-14, stage="forces", outputs=outs)
    for key in whole:  # (adaptive: the force stage's cells follow the converged h: order differs)
        np.testing.assert_allclose(outs[key], whole[key], rtol=1e-12,
                                   atol=1e-12 * np.abs(whole[key]).max(), err_msg=key)
    # the force stage reads rho from the arrays (as after a host's halo exchange)
    outs["rho"] = outs["rho"] * 1.1
    again = model.compiled.evaluate_columns(cols, h_tolerance=1e-14, stage="forces", outputs=outs)
    assert not np.allclose(again["ax"], whole["ax"])


def test_strongly_varying_h_prunes_cells_and_stays_exact():
    """A dense clump in a sparse gas: h varies 10x, so the symmetric passes skip cells
    by their largest h; results must still equal brute-force candidate lists."""
    model = load(example("adaptive_polytrope_3d")).compiled
    rng = np.random.default_rng(5)
    sparse = rng.uniform(0, 1, (300, 3))
    dense = 0.5 + rng.normal(0, 0.02, (300, 3))
    x = np.vstack([sparse, dense])
    n = len(x)
    m = np.full(n, 1.0 / n)
    h0 = np.full(n, 0.1)
    cell = model.evaluate(x, np.zeros((n, 3)), m, h0, h_tolerance=1e-14)
    assert cell["h"].max() / cell["h"].min() > 8
    reach = 2.0 * cell["h"].max() * 1.01
    host = model.evaluate(x, np.zeros((n, 3)), m, h0, h_tolerance=1e-14,
                          neighbours=csr_within(x, reach))
    for key in ("rho", "a", "h"):
        scale = np.abs(cell[key]).max()
        assert np.abs(host[key] - cell[key]).max() <= 1e-12 * scale, key


PERIODIC_ADAPTIVE = """
name = "periodic_adaptive_2d"
dimension = 2
[lagrangian]
density = "rho*v2/2 - rho*u"
[lagrangian.definitions]
u = "rho**(2/3)/(2/3)"
[kernel]
name = "cubic_spline"
[smoothing]
mode = "adaptive"
eta = 1.2
tolerance = 1e-14
[box]
size = [1.0, 1.0]
periodic = true
"""


def assert_cells_match_brute_force(model, x, v, m, h0, out, keys=("rho", "a", "h", "drho_dt")):
    """The cell list's result ``out`` equals the one with every pair a candidate."""
    n = len(x)
    everyone = (np.arange(n + 1) * n, np.tile(np.arange(n), n))
    host = model.evaluate(x, v, m, h0, neighbours=everyone)
    for key in keys:
        assert np.abs(host[key] - out[key]).max() <= 1e-12 * np.abs(out[key]).max(), key


def test_pruned_cells_across_a_periodic_boundary_conserve_momentum():
    """A dense clump straddling the box corner in a sparse periodic gas: the cell
    pruning must measure distances to the nearest image, as the pair loop does."""
    from lagrange2c.api import loads

    model = loads(PERIODIC_ADAPTIVE).compiled
    rng = np.random.default_rng(2)
    # few sparse particles: h so large that a clump particle scans every cell
    x = np.vstack([rng.uniform(0, 1, (40, 2)), np.mod(rng.normal(0, 0.03, (40, 2)), 1.0)])
    n = len(x)
    v = rng.normal(0, 0.1, (n, 2))
    m = np.full(n, 1.0 / n)
    out = model.evaluate(x, v, m, np.full(n, 0.1))
    assert out["h"].max() / out["h"].min() > 5
    force = m[:, None] * out["a"]
    assert np.abs(force.sum(axis=0)).max() < 1e-13 * np.abs(force).sum()
    assert_cells_match_brute_force(model, x, v, m, np.full(n, 0.1), out, keys=("rho", "a", "h"))


def test_block_reaches_across_a_periodic_boundary_with_a_partial_block():
    """Many cells, so the symmetric passes search each block's incoming reach rather
    than the largest one; the periodic axes' last blocks are partial (cells per axis
    not a multiple of the block), and a clump straddles the corner, so reaches cross
    the wrap.  Brute force (every pair a candidate) must agree."""
    from lagrange2c.api import loads

    model = loads(PERIODIC_ADAPTIVE).compiled
    rng = np.random.default_rng(9)
    x = np.vstack([rng.uniform(0, 1, (1500, 2)), np.mod(rng.normal(0, 0.02, (200, 2)), 1.0)])
    n = len(x)
    v = rng.normal(0, 0.1, (n, 2))
    m = np.full(n, 1.0 / n)
    out = model.evaluate(x, v, m, np.full(n, 0.02))
    assert out["h"].max() / np.median(out["h"]) > 1.5  # the largest reach is far from typical
    assert_cells_match_brute_force(model, x, v, m, np.full(n, 0.02), out)


@pytest.mark.parametrize("name", ["polytrope_2d", "adaptive_polytrope_3d"])
def test_cell_order_sorts_by_cell_and_evaluates_the_same(name):
    from lagrange2c.run.runtime import particle_state
    model = load(example(name))
    st = random_state(model.spec, 500, seed=8)
    cols = particle_state(model.equations, st["x"], st["v"], st["m"], st["h"])
    order = model.compiled.cell_order(cols)
    assert sorted(order) == list(range(500))  # a permutation
    permuted = {k: v[order] for k, v in cols.items()}
    assert model.compiled.cell_order(permuted) is None  # already in cell order now
    a = model.compiled.evaluate_columns(cols, h_tolerance=1e-14)
    b = model.compiled.evaluate_columns(permuted, h_tolerance=1e-14)
    for k in ("rho", "ax", "ay", "drho_dt"):
        np.testing.assert_allclose(b[k], a[k][order], rtol=1e-11, atol=1e-13 * np.abs(a[k]).max())


def test_cell_order_names_a_bad_particle():
    from lagrange2c.run.runtime import particle_state
    model = load(example("polytrope_2d"))
    st = random_state(model.spec, 50, seed=8)
    cols = particle_state(model.equations, st["x"], st["v"], st["m"], st["h"])
    cols["y"] = cols["y"].copy()
    cols["y"][7] = np.nan
    with pytest.raises(EvaluationError, match="particle 7,"):
        model.compiled.cell_order(cols)


@pytest.mark.parametrize("pair_loop", ["gather", "once"])
def test_positions_outside_a_periodic_box_are_their_images(pair_loop):
    """The cell list's copies are moved into the box, and its pair loops then take the
    minimum image with one compare per axis (valid only for positions inside): a
    state with particles several boxes away must evaluate as its wrapped images."""
    from lagrange2c.api import loads

    text = PERIODIC_ADAPTIVE + (f'[codegen]\npair_loop = "{pair_loop}"\n' if pair_loop == "once" else "")
    model = loads(text).compiled
    rng = np.random.default_rng(11)
    n = 400
    x = rng.uniform(0, 1, (n, 2))
    v = rng.normal(0, 0.1, (n, 2))
    m = np.full(n, 1.0 / n) * rng.uniform(0.8, 1.2, n)
    inside = model.evaluate(x, v, m, np.full(n, 0.05), h_tolerance=1e-14)
    shifted = x + rng.integers(-3, 4, (n, 2))  # whole boxes away, in both directions
    assert (np.abs(shifted - x) > 0.5).mean() > 0.5
    away = model.evaluate(shifted, v, m, np.full(n, 0.05), h_tolerance=1e-14)
    for key in ("rho", "a", "h", "drho_dt"):
        assert np.abs(away[key] - inside[key]).max() <= 1e-11 * np.abs(inside[key]).max(), key


@pytest.mark.parametrize("pair_loop", ["gather", "once"])
def test_particles_on_the_seam_of_a_periodic_box(pair_loop):
    """Each cell is visited as the image of the box nearest the particle, so a
    particle's cell and the position the pair loop sees must agree at the seam: at
    lower and lower + size, a hair either side of them, and boxes away.  Brute force
    (every pair a candidate, minimum image per pair) must agree."""
    from lagrange2c.api import loads

    text = PERIODIC_ADAPTIVE + (f'[codegen]\npair_loop = "{pair_loop}"\n' if pair_loop == "once" else "")
    model = loads(text).compiled
    rng = np.random.default_rng(12)
    n = 600
    x = rng.uniform(0, 1, (n, 2))
    tiny = np.finfo(float).eps
    seam = np.array([0.0, 1.0, -tiny, 1.0 - tiny / 2, 1.0 + tiny, -1e-300, 3.0, -2.0 - tiny])
    x[:len(seam), 0] = seam
    x[len(seam):2 * len(seam), 1] = seam
    v = rng.normal(0, 0.1, (n, 2))
    m = np.full(n, 1.0 / n)
    out = model.evaluate(x, v, m, np.full(n, 0.05))
    assert_cells_match_brute_force(model, x, v, m, np.full(n, 0.05), out)


def _state(model, n, seed):
    from lagrange2c.run.runtime import particle_state
    st = random_state(model.spec, n, seed=seed)
    return particle_state(model.equations, st["x"], st["v"], st["m"], st["h"], st["fields"] or None)


@pytest.mark.parametrize("name", ["polytrope_3d", "entropy_gas_1d"])
@pytest.mark.parametrize("threads", [1, 2])
def test_every_output_of_a_shuffled_evaluation_is_the_cell_ordered_ones_at_its_input_index(name, threads):
    """With the cell list the passes store their outputs in cell order and the driver
    stores them at the input indices after the passes (emit/driver.py, staged outputs).
    The same particles given in cell order, where every result is stored at the index
    it was computed at, build the same cells with the same order within each: every
    output must be the same bit for bit, moved by the permutation."""
    model = load(example(name))
    cols = _state(model, 600, seed=3)
    order = model.compiled.cell_order(cols)
    assert order is not None and not np.array_equal(order, np.arange(600))  # shuffled to begin with
    permuted = {k: v[order] for k, v in cols.items()}
    a = model.compiled.evaluate_columns(cols, threads=threads)
    b = model.compiled.evaluate_columns(permuted, threads=threads)
    assert len(a) >= 8
    for k in a:
        np.testing.assert_array_equal(b[k], a[k][order], err_msg=k)
    assert not np.array_equal(a["rho"], a["rho"][order])  # (the comparison sees a misplaced store)


def test_a_stage_run_alone_leaves_the_other_stages_outputs_as_the_host_had_them():
    """Only the outputs of the stages that ran are stored back from the cell order: the
    density stage leaves the force stage's arrays as given (a sentinel), and the force
    stage the density stage's (the host's rho, which it reads)."""
    model = load(example("polytrope_3d"))
    c = model.compiled
    cols = _state(model, 500, seed=4)
    whole = c.evaluate_columns(cols)
    density = {"rho", "drho_dt"}
    sentinel = {k: np.full(500, 7.0) for k in whole}
    got = c.evaluate_columns(cols, stage="density", outputs=sentinel)
    for k in whole:
        np.testing.assert_array_equal(got[k], whole[k] if k in density else 7.0, err_msg=k)
    given = {k: whole[k].copy() if k in density else np.full(500, 7.0) for k in whole}
    got = c.evaluate_columns(cols, stage="forces", outputs=given)
    for k in whole:
        np.testing.assert_array_equal(got[k], whole[k], err_msg=k)
