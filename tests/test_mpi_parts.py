"""The pieces of a distributed run that need no MPI: the curve, the cut and the
list of what each stage reads of a ghost."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lagrange2c.parallel import curve

ROOT = Path(__file__).resolve().parent.parent


def grid(side, d):
    return np.stack(np.meshgrid(*[np.arange(side)] * d, indexing="ij"), axis=-1).reshape(-1, d)


def morton_keys(cells, bits):
    key = np.zeros(len(cells), dtype=np.uint64)
    for b in range(bits - 1, -1, -1):
        for k in range(cells.shape[1]):
            key = (key << np.uint64(1)) | ((cells[:, k].astype(np.uint64) >> np.uint64(b)) & np.uint64(1))
    return key


def steps_along(keys, cells):
    """|cell difference| summed over axes between consecutive cells of the curve."""
    walk = cells[np.argsort(keys)]
    return np.abs(np.diff(walk, axis=0)).sum(axis=1)


@pytest.mark.parametrize("d, bits", [(2, 4), (3, 3)])
def test_consecutive_hilbert_cells_are_face_neighbours_and_every_cell_has_one_key(d, bits):
    cells = grid(1 << bits, d)
    keys = curve.hilbert_keys(cells, bits)
    assert len(np.unique(keys)) == len(cells) and keys.max() == len(cells) - 1
    assert np.all(steps_along(keys, cells) == 1)
    # the negative control: Morton order jumps (which is why the curve is Hilbert's)
    assert steps_along(morton_keys(cells, bits), cells).max() > 1


def test_a_cut_balances_the_weights_to_within_one_bin():
    rng = np.random.default_rng(3)
    top = 2 ** curve.key_bits(2)
    keys = rng.integers(0, top, 20000, dtype=np.uint64)
    weights = np.where(keys < top // 4, 10.0, 1.0)  # the work concentrated at one end
    cuts = curve.cut_points(keys, weights, 3, 2, lambda h: h)
    owner = curve.owners(keys, cuts)
    shares = np.bincount(owner, weights=weights, minlength=3)
    bins = (keys >> np.uint64(curve.key_bits(2) - 16)).astype(np.int64)
    largest_bin = np.bincount(bins, weights=weights).max()
    assert shares.max() - shares.min() <= 2 * largest_bin + 1e-9, shares
    counts = np.bincount(owner, minlength=3)
    assert counts[0] < counts[2]  # fewer of the heavy particles on the rank that holds them


def test_each_stage_reads_of_a_ghost_what_the_passes_say():
    from lagrange2c.parallel.fields import ghost_fields
    from lagrange2c.simulate.driver import scene_model
    from lagrange2c.simulate.scenes import get

    scene = get("sod_classic")
    fields = ghost_fields(scene_model(scene, scene.initial(8)).equations)
    assert fields.density == ("m", "vx", "x")  # the density sum of j: its mass, position, velocity
    # the force stage: the density stage's results and what the pressure is made of
    assert {"rho", "omega", "h", "A", "m", "x", "vx"} <= set(fields.forces)
    assert set(fields.forces) <= set(fields.inputs) | set(fields.density_outputs)
    assert {"rho", "omega", "h", "drho_dt"} <= set(fields.density_outputs)


def test_a_gradient_of_the_force_stage_read_at_j_deepens_the_halo_to_two_kernel_reaches():
    """The default sod's reconstructed viscosity reads a gradient pass of the force
    stage at j: the ghosts of the first layer compute it again, from a second."""
    from lagrange2c.parallel.fields import ghost_fields

    eqs = _sod_equations()
    fields = ghost_fields(eqs)
    assert fields.recomputed == ("grad_vx_x",) and fields.layers == 2
    # what the gradient reads of i and j on a ghost: inputs and the density stage's results
    assert {"vx", "x", "m", "rho", "omega", "h"} <= set(fields.forces)
    assert set(fields.forces) <= set(fields.inputs) | set(fields.density_outputs)


def test_a_gradient_made_of_another_gradient_read_at_j_is_refused_for_distributed_runs():
    """A second gradient pass that reads the first at j would need a halo three
    kernels deep: refused up front.  (Built from sod's own passes: a copy of its
    gradient pass reading grad_vx_x_j where the original reads vx_j.)"""
    import dataclasses

    from lagrange2c.errors import NotSupportedError
    from lagrange2c.parallel.fields import ghost_fields

    eqs = _sod_equations()
    k = next(i for i, ps in enumerate(eqs.passes) if ps.name == "gradient_pass")
    grad = eqs.passes[k]
    vx_j = next(s for a in grad.pair + grad.sums for s in a.expr.free_symbols if s.name == "vx_j")
    grad_j = vx_j.func("grad_vx_x_j", **vx_j.assumptions0)

    def swapped(assignments):
        return tuple(dataclasses.replace(a, expr=a.expr.subs(vx_j, grad_j)) for a in assignments)

    nested = dataclasses.replace(grad, name="gradient_of_gradient_pass", pair=swapped(grad.pair),
                                 sums=swapped(grad.sums))
    assert "grad_vx_x_j" in {s.name for a in nested.pair + nested.sums for s in a.expr.free_symbols}
    deeper = dataclasses.replace(eqs, passes=eqs.passes[:k + 1] + (nested,) + eqs.passes[k + 1:])
    with pytest.raises(NotSupportedError, match="one such level"):
        ghost_fields(deeper)


def _sod_equations():
    from lagrange2c.simulate.driver import scene_model
    from lagrange2c.simulate.scenes import get

    scene = get("sod")
    return scene_model(scene, scene.initial(8)).equations


def test_a_model_with_an_all_pairs_potential_is_refused_for_distributed_runs():
    import lagrange2c
    from lagrange2c.errors import NotSupportedError
    from lagrange2c.parallel.fields import ghost_fields

    model = lagrange2c.load(ROOT / "examples" / "self_gravitating_blob_3d.toml")
    with pytest.raises(NotSupportedError, match="every particle"):
        ghost_fields(model.equations)


def test_a_serial_process_runs_scenes_serially_and_a_rank_without_mpi4py_says_what_to_install(monkeypatch):
    import sys

    from lagrange2c.errors import NotSupportedError
    from lagrange2c.parallel.launch import launched_size, scene_runner

    def serial():
        pass

    for var in ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "PMI_RANK"):
        monkeypatch.delenv(var, raising=False)
    assert launched_size() == 1 and scene_runner(serial) is serial
    monkeypatch.setenv("OMPI_COMM_WORLD_SIZE", "4")
    assert launched_size() == 4
    monkeypatch.setitem(sys.modules, "mpi4py", None)  # (import mpi4py now fails)
    with pytest.raises(NotSupportedError, match=r"pip install 'lagrange2c\[mpi\]'"):
        scene_runner(serial)


def test_the_header_lists_what_each_stage_reads_of_a_ghost_as_ghost_fields_does():
    import re

    from lagrange2c.emit.codegen import emit
    from lagrange2c.parallel.fields import ghost_fields
    from lagrange2c.simulate.driver import scene_model
    from lagrange2c.simulate.scenes import get

    for scene_name, layers in (("sod", 2), ("sod_classic", 1)):
        scene = get(scene_name)
        eqs = scene_model(scene, scene.initial(8)).equations
        header, f = emit(eqs).header, ghost_fields(eqs)
        macros = {m[0]: tuple(re.findall(r"X\((\w+)\)", m[1]))
                  for m in re.findall(r"#define SOD_GHOST_(\w+)\(X\)(.*)", header)}
        assert macros == {"INPUTS": f.inputs, "DENSITY_READS": f.density, "DENSITY_OUTPUTS": f.density_outputs,
                          "FORCE_READS": f.forces, "RECOMPUTED": f.recomputed}
        assert f"#define SOD_HALO_LAYERS {layers}\n" in header and f.layers == layers


def test_a_model_a_halo_cannot_serve_says_so_in_its_header_with_zero_layers():
    import lagrange2c
    from lagrange2c.emit.codegen import emit

    header = emit(lagrange2c.load(ROOT / "examples" / "self_gravitating_blob_3d.toml").equations).header
    assert "#define SELF_GRAVITATING_BLOB_3D_HALO_LAYERS 0\n" in header
    assert "_GHOST_INPUTS" not in header


def test_the_c_answers_the_kernel_reach_and_the_box_a_host_builds_its_halo_from():
    from lagrange2c.parallel.halo import Geometry
    from lagrange2c.simulate.driver import scene_model
    from lagrange2c.simulate.scenes import get

    scene = get("sound_wave_2d")  # (periodic on both axes)
    model = scene_model(scene, scene.initial(8))
    eqs, lib, ffi = model.equations, model.compiled.lib, model.compiled.ffi
    assert lib.sound_wave_2d_kernel_reach(0.25) == float(eqs.kernel_support) * 0.25
    geo = Geometry.of_compiled(model.compiled)
    assert list(geo.periodic) == list(eqs.periodic) == [True, True]
    assert list(geo.lower) == list(eqs.box_lower) and list(geo.size) == list(eqs.box_size)
    assert geo.support == float(eqs.kernel_support)
    out = ffi.new("double[]", 2)
    assert lib.sound_wave_2d_box(out, out, ffi.NULL) == lib.SOUND_WAVE_2D_ERR_NULL


def test_half_a_periodic_box_sorts_into_the_cells_of_the_whole_and_an_eighth_into_coarser_ones():
    """A rank's particles fill a part of a periodic box, whose cells tile all of it: the
    C's cell list over them must not be coarsened for holding fewer particles (capped
    at 2 cells a particle, the sound wave's locals and ghosts at 2 ranks got cells 2/3
    of a reach wide, twice the candidates of the serial run's 1/3).  The serial cell
    order restricted to the half is already the half's own (None: no permutation); an
    eighth of the box, 10 cells a particle, is over the cap of 8 (the control)."""
    from test_mpi import columns

    from lagrange2c.simulate.driver import scene_model
    from lagrange2c.simulate.scenes import get

    scene = get("sound_wave_2d")  # (73 x 73 cells for 64 x 64 particles: 1.3 a particle)
    state = scene.initial(64)
    model = scene_model(scene, state)
    cols = columns(state, model, 1.0)
    order = model.compiled.cell_order(cols)
    whole = {k: np.asarray(v)[order] for k, v in cols.items()} if order is not None else cols
    for part, coarser in (((whole["x"] < 0.5), False), ((whole["x"] < 0.25) & (whole["y"] < 0.5), True)):
        subset = {k: np.ascontiguousarray(v[part]) for k, v in whole.items()}
        assert (model.compiled.cell_order(subset) is not None) == coarser, int(part.sum())


def brute_force_lists(geo, x, reach):
    """CSR lists of every pair within the larger of the two reaches (minimum image)."""
    d = np.abs(x[:, None, :] - x[None, :, :])
    d = np.where(geo.periodic, np.minimum(d, geo.size - d), d)
    need = np.sqrt((d * d).sum(-1)) <= np.maximum(reach[:, None], reach[None, :])
    offsets = np.concatenate([[0], np.cumsum(need.sum(axis=1))]).astype(np.uintp)
    return offsets, np.nonzero(need)[1].astype(np.uintp)


@pytest.mark.parametrize("lists", ["cells", "host"])
@pytest.mark.parametrize("scene_name", ["sod", "sound_wave_2d"])
def test_each_stage_of_a_subset_gives_the_active_their_full_results_and_leaves_the_rest(scene_name, lists):
    """NAME_density_subset and NAME_forces_subset on the first k particles against
    both stages on all of them (the C's cell list, as the runner calls them, or the
    same host lists): equal for the active ones, the others' outputs untouched (a
    sentinel stays)."""
    from test_mpi import columns

    from lagrange2c.parallel.halo import Geometry
    from lagrange2c.parallel.stages import Stages
    from lagrange2c.simulate.driver import scene_model
    from lagrange2c.simulate.scenes import get

    scene = get(scene_name)
    state = scene.initial(12 if scene.dimension == 2 else 40)
    model = scene_model(scene, state)
    cols, eqs = columns(state, model, 1.0), model.equations
    stages = Stages(model.compiled, 1, 1e-14)
    n = len(cols["m"])
    k = n // 3
    geo = Geometry.of_compiled(model.compiled)
    x = np.stack([cols[a] for a in "xyz"[:eqs.dimension]], axis=1)
    host = brute_force_lists(geo, x, geo.support * np.asarray(cols["h"]) * 1.3) if lists == "host" else None
    outputs = [a.name for a in eqs.arrays if a.role == "output"]
    runs = []
    for n_active in (None, k):
        arrays = {a: np.array(cols[a], float) if a in cols else np.zeros(n) for a in stages.arrays}
        for name in outputs:
            arrays[name][:] = -1.0
        p, keep = stages.particles(arrays, n)
        nb, keep_nb = stages.neighbours(*host) if host else (None, None)
        assert stages.run("density", p, nb, n_active) == (0, -1)
        if n_active:  # (the passive ones' density results, as a host's exchange gives them)
            for name in ("rho", "drho_dt", "omega", "h"):
                if name in arrays:
                    arrays[name][k:] = runs[0][name][k:]
        assert stages.run("forces", p, nb, n_active) == (0, -1)
        runs.append(arrays)
    full, part = runs
    for name in outputs:
        np.testing.assert_allclose(part[name][:k], full[name][:k], rtol=1e-13, atol=1e-13, err_msg=name)
        if name not in ("rho", "drho_dt", "omega"):
            assert np.all(part[name][k:] == -1.0), name


@pytest.mark.parametrize("periodic", [(True, True), (False, True)])
def test_domains_are_neighbours_exactly_when_their_boxes_lie_within_reach_on_both_sides(periodic):
    """``touching`` on the boxes of random domains against every particle pair (minimum
    image on the periodic axes): two domains with a pair within reach are neighbours
    (no ghost is lost), the relation is symmetric bit for bit (each rank decides
    alone, and a graph communicator needs both ends), and domains far apart are not
    (the negative control: the relation is not everyone)."""
    from lagrange2c.parallel.halo import Geometry, touching

    rng = np.random.default_rng(5)
    geo = Geometry(2, periodic, [0.0, 0.0], [1.0, 1.0], 2.0)
    ranks = 9
    centres = rng.uniform(0, 1, (ranks, 2))
    x = [np.mod(c + rng.normal(0, 0.04, (30, 2)), 1.0) for c in centres]
    reach = [np.full(30, r) for r in rng.uniform(0.01, 0.06, ranks)]
    boxes = np.array([np.concatenate([p.min(axis=0), p.max(axis=0), [r.max()]]) for p, r in zip(x, reach)])
    boxes = np.vstack([boxes, np.concatenate([np.full(2, np.inf), np.full(2, -np.inf), [0.0]])])  # (no particle)
    near = [touching(geo, boxes, me) for me in range(ranks + 1)]
    for a in range(ranks):
        for b in range(ranks):
            diff = np.abs(x[a][:, None, :] - x[b][None, :, :])
            diff = np.where(geo.periodic, np.minimum(diff, 1.0 - diff), diff)
            within = np.sqrt((diff * diff).sum(-1)) <= np.maximum(reach[a][:, None], reach[b][None, :])
            if a != b and within.any():
                assert b in near[a]
            assert (b in near[a]) == (a in near[b])
        assert ranks not in near[a]
    assert near[ranks] == []
    assert 0 < sum(map(len, near)) < ranks * (ranks - 1)
    # a domain across the periodic edge: its box is the short arc, not the whole axis
    from lagrange2c.parallel.halo import extent

    lo, hi = extent(geo, np.array([[0.5, 0.02], [0.6, 0.97], [0.4, 0.99]]))
    assert list(lo) == [0.4, 0.97] and hi[0] == 0.6 and hi[1] == pytest.approx(1.02, abs=1e-15)


def test_the_agreement_combines_failure_and_step_by_min_flag_and_slowest_by_max_times_by_sum():
    """The user operation of a step's one Allreduce, on two ranks' records (first
    failing rank, time step, flag, slowest time, summed time, summed cost), against
    the reductions written out; MPI calls it the same way on each pair of records."""
    from lagrange2c.parallel.checks import SLOTS, _combine

    mine = np.array([2.0, 0.5, 0.0, 0.3, 0.3, 10.0])  # (rank 2 failed; no flag)
    theirs = np.array([4.0, 0.25, 1.0, 0.2, 0.2, 7.0])  # (4 = the size: no failure; a flag)
    out = theirs.copy()
    _combine(memoryview(mine), memoryview(out), None)
    assert len(out) == SLOTS
    assert list(out) == [min(2.0, 4.0), min(0.5, 0.25), max(0.0, 1.0), max(0.3, 0.2), 0.3 + 0.2, 10.0 + 7.0]
    assert list(mine) == [2.0, 0.5, 0.0, 0.3, 0.3, 10.0]  # (the input record is left as it was)


def _rank_of_eight(side):
    """The sound wave's particles and what a rank of 8 holds, as the runner builds it: a
    quarter of the box in x by a half in y, across the box's x boundary (x in [-1/8,
    1/8): wrapped, its two ends), then the ghosts within a reach of it (minimum image),
    and the stages' inputs as ``_opened`` makes them (``halo.unwrapped`` about the arc of
    the locals)."""
    from test_mpi import columns

    from lagrange2c.parallel.halo import Geometry, arc_centres, unwrapped
    from lagrange2c.simulate.driver import scene_model
    from lagrange2c.simulate.scenes import get

    scene = get("sound_wave_2d")
    state = scene.initial(side)
    model = scene_model(scene, state)
    cols, geo = columns(state, model, 1.0), Geometry.of_compiled(model.compiled)
    x = geo.wrapped(np.stack([cols["x"], cols["y"]], axis=1))
    centre, half = np.array([0.0, 0.5]) * geo.size + geo.lower, np.array([0.125, 0.25]) * geo.size
    gap = np.abs(x - centre)
    gap = np.minimum(gap, geo.size - gap) - half
    reach = geo.support * float(np.max(cols["h"])) * 1.01
    local = np.all(gap < 0, axis=1)
    ghost = ~local & (np.sqrt((np.maximum(gap, 0.0) ** 2).sum(axis=1)) < reach)
    rows = np.concatenate([np.flatnonzero(local), np.flatnonzero(ghost)])
    held = {k: np.ascontiguousarray(np.asarray(v, float)[rows]) for k, v in cols.items()}
    held["x"], held["y"] = x[rows, 0].copy(), x[rows, 1].copy()
    mask, moved = unwrapped(geo, arc_centres(geo, x[local]), [held["x"], held["y"]], reach)
    return model, cols, held, dict(x=moved[0], y=moved[1]), mask, int(local.sum()), rows


def _evaluated(model, arrays, n_active, open_axes, ghosts=None):
    """The locals' results of both stages (the subsets, as the runner calls them; the
    ghosts' density results between them from ``ghosts``, as their owners send them), and the
    cells the C built: its workspace's first buffer is the cell list's starts (n + 1 of
    them; read through the slots' layout, {pointer, size}: the one place a test looks
    inside the opaque workspace)."""
    from lagrange2c.parallel.stages import Stages

    stages = Stages(model.compiled, 1, 1e-14)  # (a fresh workspace: its buffers sized by this call)
    stages.opt.open_axes = open_axes
    arrays = {a: np.array(arrays[a], float) if a in arrays else np.zeros(len(arrays["m"])) for a in stages.arrays}
    p, keep = stages.particles(arrays, len(arrays["m"]))
    assert stages.run("density", p, None, n_active) == (0, -1)
    for k, v in (ghosts or {}).items():
        arrays[k][n_active:] = v
    assert stages.run("forces", p, None, n_active) == (0, -1)
    slot = 1 if model.equations.adaptive else 0  # (an adaptive model's first: the unconverged flags)
    cells = int(stages.ffi.cast("size_t *", stages._workspace)[2 * slot + 1]) // stages.ffi.sizeof("size_t") - 1
    del keep
    return {k: v[:n_active] for k, v in arrays.items()}, cells


def _ghosts_of(model, whole, rows):
    """The ghosts' density results (what their owners send between the stages)."""
    from lagrange2c.parallel.fields import ghost_fields

    return {k: whole[k][rows] for k in ghost_fields(model.equations).density_outputs}


def test_a_rank_of_eight_gets_cells_as_fine_as_the_serial_runs_over_its_open_axes_and_coarser_without():
    """At 8 ranks a rank's held particles (an eighth of the box and its ghosts) want as
    many cells as the serial run if its cells tile the whole periodic box: over the cell
    list's budget (8 a particle), every axis is halved.  With the axes it holds a part
    of opened (``open_axes``, the positions unwrapped) its cells cover that part, at the
    serial run's width.  Cell area: the box's (or the held extent's) over the count."""
    model, cols, held, moved, mask, nl, rows = _rank_of_eight(128)
    assert mask == 0b11  # (a quarter in x and a half in y: both leave a gap of more than two reaches)
    whole, serial = _evaluated(model, cols, len(cols["m"]), 0)
    ghosts = _ghosts_of(model, whole, rows[nl:])
    _, closed = _evaluated(model, held, nl, 0, ghosts)
    _, opened = _evaluated(model, {**held, **moved}, nl, mask, ghosts)
    box = float(np.prod(np.array(model.equations.box_size, float)))
    held_extent = float(np.prod([np.ptp(moved["x"]), np.ptp(moved["y"])]))
    area = {"serial": box / serial, "closed": box / closed, "opened": held_extent / opened}
    assert area["opened"] < 1.25 * area["serial"], area
    assert area["closed"] > 3.0 * area["serial"], area  # (the control: the coarsened cells of today's default)


def test_an_unwrapped_rank_with_open_axes_evaluates_its_particles_as_the_periodic_whole_does():
    """With the axes opened (positions unwrapped about the held arc) the locals' results
    are the periodic evaluation of the same positions bit for bit, and the serial
    periodic evaluation of the whole box's to round-off (the unwrapped positions round
    differently: 2e-13 in ax, whose pair terms cancel to 6e-4); opening the axes without
    unwrapping loses the pairs across the box's boundary (the control)."""
    model, cols, held, moved, mask, nl, rows = _rank_of_eight(32)
    whole, _ = _evaluated(model, cols, len(cols["m"]), 0)
    ghosts = _ghosts_of(model, whole, rows[nl:])
    outputs = [a.name for a in model.equations.arrays if a.role in ("output", "inout")]
    reference = {k: whole[k][rows[:nl]] for k in outputs}

    def error(results):  # (relative, with a floor for the outputs that vanish: ay of a wave along x)
        return max(float(np.max(np.abs(results[k] - reference[k])) / max(np.max(np.abs(reference[k])), 1e-3))
                   for k in outputs)

    opened = _evaluated(model, {**held, **moved}, nl, mask, ghosts)[0]
    periodic = _evaluated(model, {**held, **moved}, nl, 0, ghosts)[0]
    assert all(np.array_equal(opened[k], periodic[k]) for k in outputs)
    assert error(opened) < 1e-9
    assert error(_evaluated(model, held, nl, 0, ghosts)[0]) < 1e-12  # (the harness: the held set as given)
    assert error(_evaluated(model, held, nl, mask, ghosts)[0]) > 1e-3
