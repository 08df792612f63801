"""The tile entry points (NAME_tiles_begin, NAME_tile, NAME_tile_finish; emit/tiles.py,
docs/embedding.md "Tiles for task-based hosts") compute what NAME_evaluate computes.

The host here is a task-based one in miniature (numpy): cells at least the kernel
reach wide, the particles sorted into them, and for each stage every ordered pair of
neighbouring cells (the periodic images with their shift), then every cell's finish.
The oracle is NAME_evaluate of the same state (itself checked against SymPy and the
explicit N-particle sums by the rest of the suite); negative controls: a host that
leaves out one tile, or that calls the images without their shift, disagrees.
"""

from __future__ import annotations

import dataclasses
import itertools
import shutil
import subprocess

import numpy as np
import pytest

from lagrange2c.api import Model
from lagrange2c.front.spec import loads_spec
from lagrange2c.run.runtime import particle_state
from lagrange2c.simulate.driver import with_integrator
from lagrange2c.verify.check import random_state
from lagrange2c.verify.golden import ROOT

TOL = 1e-12
DISSIPATION = {"viscosity": {"alpha": 1.0, "beta": 2.0}, "conductivity": {"alpha": 1.0}}


def model_of(stem: str, vector: bool | None = None, box: str | None = None, integrator=None) -> Model:
    text = (ROOT / "examples" / f"{stem}.toml").read_text()
    if box:
        d = box.count(",") + 1
        text += f"\n[box]\nsize = [{', '.join(['1.0'] * d)}]\nperiodic = {box}\n"
    spec = loads_spec(text, source=f"examples/{stem}.toml")
    if vector is not None:
        spec = dataclasses.replace(spec, vector=vector)
    model = Model(spec)
    return with_integrator(model, integrator) if integrator is not None else model


def state(model: Model, n: int, seed: int = 1) -> dict:
    st = random_state(model.spec, n, seed=seed)
    return particle_state(model.equations, st["x"], st["v"], st["m"], st["h"], st["fields"] or None)


def cells(model: Model, cols: dict):
    """The host's cells: the particles' order (sorted by cell), each cell's range, and
    the cells' grid (lower corner, width, count per axis, periodic flags)."""
    c = model.compiled
    d, name = model.dimension, model.name
    lower, size, periodic = c.ffi.new("double[]", d), c.ffi.new("double[]", d), c.ffi.new("int[]", d)
    getattr(c.lib, f"{name}_box")(lower, size, periodic)
    reach = getattr(c.lib, f"{name}_kernel_reach")(float(np.max(cols["h"])))
    pos = np.stack([cols[a] for a in "xyz"[:d]], axis=1)
    lo, count, width = np.empty(d), np.empty(d, dtype=int), np.empty(d)
    for k in range(d):
        if periodic[k]:
            lo[k], count[k] = lower[k], int(size[k] // reach)
            assert count[k] >= 3, "a periodic axis needs 3 cells: the images would repeat"
            width[k] = size[k] / count[k]
        else:
            lo[k], count[k] = pos[:, k].min(), max(1, int((pos[:, k].max() - pos[:, k].min()) // reach))
            width[k] = max((pos[:, k].max() - lo[k]) / count[k], reach) * (1 + 1e-12)
    where = np.minimum(((pos - lo) // width).astype(int), count - 1)
    flat = np.ravel_multi_index(where.T, count)
    order = np.argsort(flat, kind="stable")
    start = np.searchsorted(flat[order], np.arange(np.prod(count) + 1))
    return order, start, count, [bool(periodic[k]) for k in range(d)], [size[k] for k in range(d)]


def tile_outputs(model: Model, cols: dict, leave_out: int = -1, no_shift: bool = False) -> dict:
    """Every output by the tiles, in the order of ``cols``."""
    c, name, eqs = model.compiled, model.name, model.equations
    lib, ffi = c.lib, c.ffi
    order, start, count, periodic, size = cells(model, cols)
    sorted_cols = {k: np.ascontiguousarray(v[order]) for k, v in cols.items()}
    n = len(order)
    outputs = {a.name: np.zeros(n) for a in eqs.arrays_with_role("output")}
    keep: list = []
    p = c._particles(sorted_cols, outputs, keep)
    t = ffi.gc(getattr(lib, f"{name}_tiles_new")(n), getattr(lib, f"{name}_tiles_free"))
    bad = ffi.new("size_t *", 0)
    assert getattr(lib, f"{name}_tiles_begin")(t, p, c._options(1, None, None), bad) == 0
    tile, finish = getattr(lib, f"{name}_tile"), getattr(lib, f"{name}_tile_finish")
    d, ncell = len(count), int(np.prod(count))
    shift = ffi.new("double[]", d)
    calls = 0
    for stage in range(getattr(lib, f"{name.upper()}_TILE_STAGES")):
        for a in range(ncell):
            ia = np.unravel_index(a, count)
            for off in itertools.product((-1, 0, 1), repeat=d):
                ib, ok = [], True
                for k in range(d):
                    m = ia[k] + off[k]
                    shift[k] = 0.0
                    if periodic[k] and not 0 <= m < count[k]:
                        shift[k] = 0.0 if no_shift else (size[k] if m >= count[k] else -size[k])
                        m %= count[k]
                    ok &= 0 <= m < count[k]
                    ib.append(m)
                if not ok:
                    continue
                b = int(np.ravel_multi_index(ib, count))
                calls += 1
                if calls == leave_out:
                    continue
                assert tile(t, stage, start[a], start[a + 1], start[b], start[b + 1], shift) == 0
        for a in range(ncell):
            assert finish(t, stage, start[a], start[a + 1], bad) == 0, bad[0]
    back = np.empty(n, dtype=int)
    back[order] = np.arange(n)
    return {k: v[back] for k, v in outputs.items()}


def worst(got: dict, ref: dict) -> tuple[float, str]:
    out = (0.0, "")
    for k, r in ref.items():
        scale = np.max(np.abs(r))
        err = float(np.max(np.abs(got[k] - r)) / scale) if scale > 0 else float(np.max(np.abs(got[k])))
        out = max(out, (err, k))
    return out


def check(model: Model, n: int = 400) -> None:
    cols = state(model, n)
    for threads in (1, 2):
        ref = model.compiled.evaluate_columns(cols, threads=threads)
        err, where = worst(tile_outputs(model, cols), ref)
        assert err <= TOL, f"{model.name}, {threads} threads: tiles vs evaluate {err:.2e} at {where}"


@pytest.mark.slow
def test_the_3d_tiles_compute_what_evaluate_computes_and_a_missing_tile_is_seen():
    model = model_of("polytrope_3d")
    check(model)
    cols = state(model, 400)
    ref = model.compiled.evaluate_columns(cols)
    assert worst(tile_outputs(model, cols, leave_out=5), ref)[0] > 1e-6


def test_periodic_tiles_need_their_shift_and_with_it_compute_what_evaluate_computes():
    model = model_of("polytrope_2d", box="[true, true]")
    check(model, 300)
    cols = state(model, 300)
    ref = model.compiled.evaluate_columns(cols)
    assert worst(tile_outputs(model, cols, no_shift=True), ref)[0] > 1e-6


@pytest.mark.parametrize("vector", [True, False])
def test_tiles_of_the_vector_and_scalar_builds_agree_with_evaluate(vector):
    check(model_of("polytrope_1d", vector=vector), 200)


@pytest.mark.slow
def test_a_model_with_a_dissipation_stage_has_three_tile_stages_that_agree_with_evaluate():
    model = model_of("polytrope_3d", integrator=DISSIPATION)
    assert getattr(model.compiled.lib, "POLYTROPE_3D_TILE_STAGES") == 3
    check(model, 300)


def test_adaptive_h_and_self_gravity_models_have_no_tiles_and_say_so():
    for stem in ("adaptive_polytrope_3d", "self_gravitating_blob_3d"):
        header = model_of(stem).source.header
        assert f"#define {stem.upper()}_HAS_TILES 0" in header
        assert f"{stem}_tile(" not in header
    assert "#define POLYTROPE_3D_HAS_TILES 1" in model_of("polytrope_3d").source.header


def test_a_tile_refuses_ranges_and_stages_out_of_range_with_bad_active():
    model = model_of("polytrope_1d")
    c, name = model.compiled, "polytrope_1d"
    cols = state(model, 50)
    outputs = {a.name: np.zeros(50) for a in model.equations.arrays_with_role("output")}
    keep: list = []
    p = c._particles(cols, outputs, keep)
    t = c.ffi.gc(getattr(c.lib, f"{name}_tiles_new")(50), getattr(c.lib, f"{name}_tiles_free"))
    bad = c.ffi.new("size_t *", 0)
    tile = getattr(c.lib, f"{name}_tile")
    assert tile(t, 0, 0, 50, 0, 50, c.ffi.NULL) == 1  # ERR_NULL: begin not called
    assert getattr(c.lib, f"{name}_tiles_begin")(t, p, c.ffi.NULL, bad) == 0
    assert tile(t, 0, 0, 50, 0, 50, c.ffi.NULL) == 0
    assert tile(t, 0, 0, 51, 0, 50, c.ffi.NULL) == 14
    assert tile(t, 0, 10, 5, 0, 50, c.ffi.NULL) == 14
    assert tile(t, 2, 0, 50, 0, 50, c.ffi.NULL) == 14
    assert getattr(c.lib, f"{name}_tile_finish")(t, -1, 0, 50, bad) == 14
    cols["m"][7] = -1.0
    assert getattr(c.lib, f"{name}_tiles_begin")(t, p, c.ffi.NULL, bad) == 4 and bad[0] == 7


@pytest.mark.slow
@pytest.mark.parametrize("stem, box, n", [
    ("polytrope_2d", None, 400), ("pressure_entropy_2d", None, 400), ("rotating_frame_2d", None, 400),
    ("gravity_column_2d", None, 400), ("pair_once_polytrope_3d", None, 400),
    ("polytrope_3d", "[true, true, true]", 3000),  # (3 cells a side at least: h below 1/6)
])
def test_every_fixed_h_example_model_tiles_compute_what_evaluate_computes(stem, box, n):
    check(model_of(stem, box=box), n)


TILE_HOST = ROOT / "examples" / "tile_host"


@pytest.mark.parametrize("stem, box", [pytest.param("polytrope_3d", None, marks=pytest.mark.slow),
                                       ("polytrope_2d", "[true, true]")])
def test_the_example_c_tile_host_agrees_with_evaluate(stem, box, tmp_path):
    """examples/tile_host/tile_host.c (its own cells, the tiles) against NAME_evaluate,
    -Wall -Wextra -Werror; its negative control (one tile left out) must fail."""
    if shutil.which("gcc") is None:
        pytest.skip("needs gcc")
    model = model_of(stem, box=box)
    model.write_c(tmp_path)
    exe = tmp_path / "tile_host"
    flags = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Wshadow", "-Werror", "-pedantic"]
    subprocess.run(["gcc", *flags, f"-I{tmp_path}", f"-DMODEL_NAME={stem}", f"-DMODEL_UPPER={stem.upper()}",
                    str(TILE_HOST / "tile_host.c"), str(tmp_path / f"{stem}.c"), "-o", str(exe), "-lm"],
                   check=True)
    good = subprocess.run([str(exe), "2000"], capture_output=True, text=True)
    assert good.returncode == 0, good.stdout + good.stderr
    assert "agree" in good.stdout
    bad = subprocess.run([str(exe), "2000", "--leave-out-one"], capture_output=True, text=True)
    assert bad.returncode == 1 and "DISAGREE" in bad.stdout, bad.stdout + bad.stderr


def test_tiles_of_a_model_with_run_time_parameters_declare_only_those_they_read(tmp_path):
    """The tile functions declare a run-time parameter's local only where their lines
    read it (emit/tiles.py keeps what the IR says is read): strict C99 under -Werror
    (an unused local fails it), and the tiles still compute what evaluate computes."""
    text = (ROOT / "examples" / "polytrope_1d.toml").read_text()
    spec = loads_spec(text, source="examples/polytrope_1d.toml")
    spec = dataclasses.replace(spec, runtime_parameters=("K", "gamma"))
    model = Model(spec)
    model.write_c(tmp_path)
    source = (tmp_path / "polytrope_1d.c").read_text()
    tiles = source[source.index("_tile(const polytrope_1d_context"):source.index("struct polytrope_1d_tiles {")]
    assert "param_K = ctx->parameters.K;" in tiles and "param_gamma = ctx->parameters.gamma;" in tiles
    for cc in [c for c in ("gcc", "clang") if shutil.which(c)]:
        subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-Wshadow", "-Werror", "-pedantic",
                        "-fsyntax-only", "-I", str(tmp_path), str(tmp_path / "polytrope_1d.c")], check=True)
    check(model, 200)
