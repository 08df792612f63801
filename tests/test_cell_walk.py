"""The layered cell walk of the symmetric passes where h varies strongly (emit/cprint.py
``_layers``, ``_row_cells``; templates/l2c_runtime.h.j2 ``l2c_row_runs_at``,
``l2c_row_within``): per row of blocks the runs of cells some kernel of theirs
reaches, the cells within the particle's own reach as one range of j.  It must find
the pairs the test per cell alone finds, in the same order: the oracle is the same C
built with -DL2C_WALK_EVERY_CELL (no run skipped, no range: every cell of the range
tested), whose outputs must be equal bit for bit, on blast-like states (a sparse,
large-h centre in a dense gas) in 2D and 3D, periodic and open boxes, through the full
and the subset evaluation, the scalar and the vector builds.  The cells it visits are
counted in a build of the same C with a counter at the test per cell and at each
range (a test-only copy of the source); the walk must visit fewer.  (3D keeps the walk
of before, a test per run in each row, ``_layers_by_rows``: the same oracle holds.)
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
from test_adaptive_cells import PERIODIC_ADAPTIVE_3D

from lagrange2c.api import Model
from lagrange2c.front.spec import loads_spec
from lagrange2c.run.jit import BuildOptions, build
from lagrange2c.run.runtime import CompiledModel

EVERY_CELL = ("-DL2C_WALK_EVERY_CELL",)


def spec(d: int, periodic: bool, vector: bool = False):
    """test_adaptive_cells's periodic adaptive model (grad-h SPH, Wendland C4), in d
    dimensions, periodic or open (no box)."""
    text = PERIODIC_ADAPTIVE_3D.replace("dimension = 3", f"dimension = {d}")
    kind = "periodic" if periodic else "open"
    text = text.replace('"periodic_adaptive_3d"', f'"walk_{d}d_{kind}"')
    box = text[text.index("[box]"):]
    text = text.replace(box, "") if not periodic else text.replace(box, box.replace("[1.0, 1.0, 1.0]", str([1.0] * d)))
    return dataclasses.replace(loads_spec(text), vector=vector)


def blast(d: int, side: int, seed: int = 3):
    """A jittered lattice in [0, 1)^d whose centre (r < 0.22) keeps one particle in
    ~12: there h is ~2.3 times the rest's, and the centre's reach spans many cells of
    the dense gas, as beside a blast's centre."""
    rng = np.random.default_rng(seed)
    grid = np.stack(np.meshgrid(*[np.arange(side)] * d, indexing="ij"), axis=-1).reshape(-1, d)
    x = (grid + 0.5 + 0.3 * rng.uniform(-1, 1, grid.shape)) / side
    r = np.linalg.norm(x - 0.5, axis=1)
    x = x[(r > 0.22) | (rng.uniform(size=len(x)) < 1 / 12)]
    n = len(x)
    v = rng.normal(0.0, 0.1, (n, d))
    m = np.full(n, 1.0 / n) * (1.0 + 0.05 * rng.uniform(-1, 1, n))
    return x, v, m, np.full(n, 1.3 / side)


def outputs_equal(a: dict, b: dict) -> bool:
    """Every output equal bit for bit (as bytes: -0.0 and NaN included)."""
    return a.keys() == b.keys() and all(np.asarray(a[k]).tobytes() == np.asarray(b[k]).tobytes() for k in a)


COUNT = "l2c_test_walk"


def counting(text: str) -> str:
    """The model's C with a counter of the cells the layered walk visits: each test per
    cell, and each range of cells within the particle's own reach."""
    out = []
    for line in text.splitlines():
        out.append(line)
        s = line.strip()
        if s.startswith("const double d2_0 = ") or s.startswith("if (o[0] >= within_first"):
            out.append(f"{COUNT}[0] += 1;")
    assert any(COUNT in line for line in out), "the walk's lines were not found"
    return f"long {COUNT}[1];\n" + "\n".join(out) + "\n"


def counted(model: Model, flags: tuple[str, ...] = ()) -> CompiledModel:
    em = model.emitted
    files = dict(em.files)
    files[em.main] = counting(files[em.main])
    header = f"{model.name}.h"
    files[header] += f"\nextern long {COUNT}[1];\n"
    cdef = em.cdef + f"\nextern long {COUNT}[1];\n"
    lib = build(f"{model.name}_counted", files, cdef, BuildOptions(extra_flags=flags), main=em.main)
    return CompiledModel(em.interface, lib)


def visits(compiled: CompiledModel, state) -> int:
    compiled.lib.l2c_test_walk[0] = 0
    compiled.evaluate(*state)
    return int(compiled.lib.l2c_test_walk[0])


def layered(model: Model) -> bool:
    return "h varies strongly" in model.source.source


CASES = [(2, True, 40), (2, False, 40), (3, True, 14), (3, False, 14)]


@pytest.mark.parametrize("d,periodic,side", CASES, ids=["2d-periodic", "2d-open", "3d-periodic", "3d-open"])
def test_the_walk_gives_the_outputs_of_the_test_per_cell_bit_for_bit_and_visits_fewer_cells(d, periodic, side):
    state = blast(d, side)
    model = Model(spec(d, periodic))
    assert layered(model)
    every = Model(spec(d, periodic), BuildOptions(extra_flags=EVERY_CELL)).compiled
    got, ref = model.compiled.evaluate(*state), every.evaluate(*state)
    assert outputs_equal(got, ref)
    # (control: the comparison sees one particle moved by 1e-9 of the box)
    x, v, m, h = state
    moved = every.evaluate(x + np.where(np.arange(len(m)) == 0, 1e-9, 0.0)[:, None], v, m, h)
    assert not outputs_equal(moved, ref)
    walk, test_per_cell = visits(counted(model), state), visits(counted(model, EVERY_CELL), state)
    assert 0 < walk < 0.7 * test_per_cell, (walk, test_per_cell)


def test_a_uniform_state_takes_no_layered_walk_so_the_counts_are_equal():
    """Negative control of the count: with every h alike the passes take the rows of
    cells (reach_i <= 2 support h_i), and neither build visits a cell layer by layer."""
    rng = np.random.default_rng(2)
    side = 12
    grid = np.stack(np.meshgrid(*[np.arange(side)] * 2, indexing="ij"), axis=-1).reshape(-1, 2)
    x = (grid + 0.5 + 0.05 * rng.uniform(-1, 1, grid.shape)) / side
    n = len(x)
    state = (x, np.zeros((n, 2)), np.full(n, 1.0 / n), np.full(n, 1.3 / side))
    model = Model(spec(2, True))
    assert visits(counted(model), state) == visits(counted(model, EVERY_CELL), state) == 0


def test_the_subset_evaluation_through_the_walk_gives_the_test_per_cells_outputs():
    """The block steps' entry point: the active particles' results through the walk
    (the blocks' reaches computed only at the active ones' blocks) equal bit for bit
    those of the build that tests every cell; the others' are previous's."""
    state = blast(2, 40)
    model = Model(spec(2, True))
    every = Model(spec(2, True), BuildOptions(extra_flags=EVERY_CELL)).compiled
    previous = every.evaluate(*state, h_tolerance=1e-14)
    x, v, m, _ = state
    r = np.linalg.norm(x - 0.5, axis=1)
    active = np.flatnonzero((r > 0.2) & (r < 0.3))  # (beside the centre: the centre's reach)
    got = model.compiled.evaluate_subset(x, v, m, previous["h"], active, previous)
    ref = every.evaluate_subset(x, v, m, previous["h"], active, previous)
    assert outputs_equal(got, ref)
    assert not outputs_equal(ref, previous)  # (control: the subset's results are new ones)


def test_a_row_of_blocks_with_more_runs_than_its_room_falls_back_to_every_cell():
    """With room for one run a row of blocks (-DL2C_ROW_RUNS=1) every row of blocks with
    two falls back to the test per cell: the same outputs, more cells visited."""
    state = blast(2, 40)
    model = Model(spec(2, False))
    one = ("-DL2C_ROW_RUNS=1",)
    narrow = Model(spec(2, False), BuildOptions(extra_flags=one)).compiled
    assert outputs_equal(narrow.evaluate(*state), model.compiled.evaluate(*state))
    assert visits(counted(model), state) < visits(counted(model, one), state)


@pytest.mark.parametrize("d,side", [(2, 40), (3, 14)], ids=["2d", "3d"])
def test_the_vector_build_of_the_walk_gives_its_every_cell_builds_outputs_bit_for_bit(d, side):
    """The vector build (emit/vector.py rewrites each loop over j, the own reach's range
    too, into a scan and a vector loop) adds the same pairs in the same order through the
    walk as through the test per cell."""
    state = blast(d, side)
    model = Model(spec(d, True, vector=True))
    assert layered(model) and re.search(r'_SIMD\("omp simd', model.source.source)
    assert d == 3 or "within_first" in model.source.source
    every = Model(spec(d, True, vector=True), BuildOptions(extra_flags=EVERY_CELL)).compiled
    assert outputs_equal(model.compiled.evaluate(*state), every.evaluate(*state))
