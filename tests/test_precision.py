"""[codegen] precision = "mixed" | "single" (docs/precision.md): the pair arithmetic in
float32.  The oracle is the double build of the same model on the same state (itself
checked against SymPy and the explicit N-particle sums by the rest of the suite); the
bound is docs/precision.md's, with a negative control that float32 violates it (a
state of masses float32 can only hold as subnormals), which the run refuses."""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
from functools import cached_property

import numpy as np
import pytest
import test_vectorise as vectorise
from conftest import ROOT, run_cli

from lagrange2c.api import Model
from lagrange2c.errors import SpecError
from lagrange2c.front.spec import loads_spec
from lagrange2c.run import modelcache
from lagrange2c.run.jit import VECTOR_FLAGS, BuildOptions
from lagrange2c.run.precision import PrecisionError, check_state, state_problem
from lagrange2c.run.runtime import particle_state
from lagrange2c.verify.check import random_state

pytestmark = pytest.mark.xdist_group("test_precision")  # one worker derives each double model once

COMPILERS = [c for c in ("gcc", "clang") if shutil.which(c)]
#: the golden models a float32 build supports (the others are adaptive h: refused); the
#: default run checks the 3D vector loops of polytrope_3d, the slow run every one
FAST = ["polytrope_3d"]
SUPPORTED = FAST + ["pair_once_polytrope_3d", "polytrope_1d", "polytrope_2d", "gravity_column_2d",
                    "pressure_entropy_2d", "rotating_frame_2d"]
CASES = [m if m in FAST else pytest.param(m, marks=pytest.mark.slow) for m in SUPPORTED]
ADAPTIVE = ["adaptive_polytrope_3d", "entropy_gas_1d", "periodic_polytrope_2d", "self_gravitating_blob_3d"]
#: docs/precision.md: every output of a mixed build within this of the double build,
#: norm-wise (max |mixed - double| / max |double| per output)
BOUND = 1e-5
_DOUBLE: dict[str, Model] = {}


def double_model(stem: str) -> Model:
    """The double build of a golden model (derived once per module)."""
    if stem not in _DOUBLE:
        _DOUBLE[stem] = Model(loads_spec((ROOT / "examples" / f"{stem}.toml").read_text(),
                                         source=f"{stem}.toml"))
    return _DOUBLE[stem]


class AtPrecision(Model):
    """A golden model at another precision: the double model's derivation (the
    equations do not depend on the precision), emitted at this one."""

    def __init__(self, stem: str, precision: str, base: Model | None = None, defines: tuple[str, ...] = ()) -> None:
        self.base = base or double_model(stem)
        vector = self.base.spec.vector or precision == "single"  # ("single" needs the vector loops)
        opts = BuildOptions(extra_flags=tuple(f"-D{d}" for d in defines))
        super().__init__(dataclasses.replace(self.base.spec, precision=precision, vector=vector), opts)

    @cached_property
    def equations(self):
        return dataclasses.replace(self.base.equations, precision=self.spec.precision, vector=self.spec.vector)


def norm_error(got: dict, ref: dict) -> tuple[float, str]:
    out = (0.0, "")
    for name, r in ref.items():
        scale = float(np.max(np.abs(r)))
        err = float(np.max(np.abs(got[name] - r))) / scale if scale > 0 else float(np.max(np.abs(got[name])))
        out = max(out, (err if np.all(np.isfinite(got[name])) else np.inf, name))
    return out


def _state(model: Model, n: int, seed: int = 3, mass_scale: float = 1.0) -> dict:
    st = random_state(model.spec, n, seed=seed)
    return particle_state(model.equations, st["x"], st["v"], st["m"] * mass_scale, st["h"],
                          st["fields"] or None)


def _paths(model: Model, cols: dict) -> dict[str, dict]:
    """Every path through the C (tests/test_vectorise_equivalence.py's): the cell list
    with 1 and 2 threads, the host's neighbour lists (all pairs), the stages apart."""
    c, n = model.compiled, len(cols["m"])
    lists = (np.arange(n + 1, dtype=np.uintp) * n, np.tile(np.arange(n, dtype=np.uintp), n))
    out = {f"cells, {t} threads": c.evaluate_columns(cols, threads=t) for t in (1, 2)}
    out["host lists"] = c.evaluate_columns(cols, threads=2, neighbours=lists)
    out["stages"] = c.evaluate_columns(cols, stage="forces", outputs=c.evaluate_columns(cols, stage="density"))
    return out


@pytest.mark.parametrize("stem", CASES)
def test_a_mixed_build_is_within_the_documented_bound_of_the_double_build(stem):
    """On every path through the C, each path's double result the oracle."""
    double, mixed = double_model(stem), AtPrecision(stem, "mixed")
    assert "sqrtf(" in mixed.source.source or "fabsf(" in mixed.source.source
    cols = _state(double, 300)
    got, ref = _paths(mixed, cols), _paths(double, cols)
    for path in ref:
        err, where = norm_error(got[path], ref[path])
        assert err <= BOUND, f"{stem}, {path}: mixed vs double {err:.2e} at {where}"
        assert err > 0.0, f"{path}: the mixed build computed in double"  # (float32, not a copy of double)


def test_a_state_float32_cannot_hold_is_refused_and_would_break_the_bound(monkeypatch):
    """Masses of 2^-140 are subnormal in float32 (a few bits left): the double build
    evaluates them, the mixed build refuses them (PrecisionError, naming m); with the
    refusal bypassed, its result is far outside the bound (the negative control)."""
    double, mixed = double_model("polytrope_3d"), AtPrecision("polytrope_3d", "mixed")
    cols = _state(double, 300, mass_scale=2.0**-140)
    ref = double.compiled.evaluate_columns(cols)
    with pytest.raises(PrecisionError, match=r"^polytrope_3d\.toml: m has a value of magnitude"):
        mixed.compiled.evaluate_columns(cols)
    monkeypatch.setattr(mixed.compiled, "check_precision", lambda cols: None)
    err, where = norm_error(mixed.compiled.evaluate_columns(cols), ref)
    assert err > 100 * BOUND, f"{err:.2e} at {where}"


def _far_flung(cols: dict, far: float) -> dict:
    """``cols`` with particle 0 moved ``far`` below the others along x: the C's cells,
    at most 8n + 16 of them (CELL_BUDGET), grow ~far / 1200 wide, and the others' offsets from their
    cell's corner with them."""
    out = {k: v.copy() for k, v in cols.items()}
    out["x"][0] -= far
    return out


def test_the_float32_scan_refuses_far_flung_particles_and_would_break_the_bound(monkeypatch):
    """A 3D mixed build decides which candidates are within reach on float32 copies of
    the positions relative to their cell (docs/precision.md).  One particle 1.6e10 below
    the others makes the cells ~1.3e7 wide: the others' offsets lose a few reaches
    in float32, and the run is refused in one line; with the refusal bypassed the
    result is far outside the bound (the negative control).  1e5 below (cells ~80
    wide: a loss of 3.5e-4 of the reach, within SCAN_TOL) is evaluated, within the
    bound of the double build's result."""
    double, mixed = double_model("polytrope_3d"), AtPrecision("polytrope_3d", "mixed")
    cols = _state(double, 300)
    near, far = _far_flung(cols, 1e5), _far_flung(cols, 1.6e10)
    err, where = norm_error(mixed.compiled.evaluate_columns(near), double.compiled.evaluate_columns(near))
    assert 0.0 < err <= BOUND, f"{err:.2e} at {where}"
    with pytest.raises(PrecisionError, match=r"^polytrope_3d\.toml: the float32 scan would place") as e:
        mixed.compiled.evaluate_columns(far)
    assert "\n" not in str(e.value)
    monkeypatch.setattr(mixed.compiled, "check_precision", lambda cols: None)
    err, where = norm_error(mixed.compiled.evaluate_columns(far), double.compiled.evaluate_columns(far))
    assert err > 100 * BOUND, f"{err:.2e} at {where}"


def test_the_scan_check_knows_the_vector_cells_and_refuses_h_varying_by_thousands():
    """Its error on a distance is ~2^-24 (2 reach + 2 W + 3 g) / reach_min, W the cells'
    width across x: here (1000 particles, 5 x 5 cells across x, W = 2 reach) SCAN_TOL =
    1e-3 of the smallest reach is passed at h_max / h_min ~ 2600."""
    from lagrange2c.ir.layout import CELL_SHAPE
    from lagrange2c.run import precision
    from lagrange2c.run.precision import scan_problem

    assert precision.CELL_SHAPE is CELL_SHAPE  # (one table, ir/layout.py: no copy to drift)
    pos = [np.random.default_rng(a).uniform(0.0, 1.0, 1000) for a in range(3)]
    assert scan_problem(pos, np.full(1000, 0.05), 2.0) is None
    for spread, refused in ((1000.0, False), (2000.0, False), (5000.0, True)):
        h = np.full(1000, 0.05)
        h[0] /= spread
        why = scan_problem(pos, h, 2.0)
        assert (why is not None) == refused, (spread, why)
    assert scan_problem(pos, h, 2.0).startswith("the float32 scan would place candidates to")


def test_a_3d_float32_build_evaluates_each_group_of_cells_from_its_tile():
    """docs/precision.md, "Tiles": both passes read the tiles (their pair functions
    called by their loop over the tile's buffer, one function a pass, which runs at the
    flush and at the end), within the bound of the double build; the
    tiles do not depend on the threads (a group's tile is the same whichever thread
    makes it): 1 and 2 threads agree bit for bit."""
    mixed, double = AtPrecision("polytrope_3d", "mixed"), double_model("polytrope_3d")
    for stage in ("density", "force"):
        assert mixed.source.source.count(f"polytrope_3d_{stage}_pass_tile_pair(j_k,") == 1
        assert mixed.source.source.count(f"polytrope_3d_{stage}_pass_tile_pairs(tile_held,") == 2
    cols = _state(double, 1000)
    tiled = mixed.compiled.evaluate_columns(cols, threads=1)
    err, where = norm_error(tiled, double.compiled.evaluate_columns(cols))
    assert 0.0 < err <= BOUND, f"{err:.2e} at {where}"
    two = mixed.compiled.evaluate_columns(cols, threads=2)
    for name, values in tiled.items():
        assert np.array_equal(two[name], values), name


def test_a_bulk_flow_costs_the_tiles_no_digits_of_the_velocity_differences():
    """A tile holds the velocities relative to one particle of it (docs/precision.md,
    "Tiles"): with a bulk flow 1e4 times the velocity differences (float32 alone would
    keep ~1e-3 of each difference), drho/dt is still within the bound of the double
    build's."""
    mixed, double = AtPrecision("polytrope_3d", "mixed"), double_model("polytrope_3d")
    cols = _state(double, 1000)
    cols["vx"] = cols["vx"] + 1e4 * float(np.max(np.abs(cols["vx"])))
    err, where = norm_error(mixed.compiled.evaluate_columns(cols), double.compiled.evaluate_columns(cols))
    assert 0.0 < err <= BOUND, f"{err:.2e} at {where}"


def test_a_tile_holds_an_array_relative_only_where_the_pair_reads_it_in_differences_alone():
    """emit/vector_tiles.py: v_j relative to the tile's reference only if v_i and v_j
    appear in (v_i - v_j) alone; an array read otherwise is copied as it is, and one
    read other than by one load line makes no tile."""
    from lagrange2c.emit.loopir import PairFunction, Param
    from lagrange2c.emit.vector_tiles import tile_arrays

    def fn(*body):
        params = (Param("const size_t", "j"), Param("const double", "vx_i"),
                  Param("const double *const", "p_vx"), Param("const double *const", "p_m"),
                  Param("double *const", "s", True))
        return PairFunction("f_pair", params, ("const double vx_j = p_vx[j];", "const double m_j = p_m[j];",
                                               *body), ())

    diffs = tile_arrays(fn("*s += ((float)m_j)*((float)(vx_i - vx_j));"))
    assert [(a.pointer, a.relative_to) for a in diffs] == [("p_vx", "vx_i"), ("p_m", None)]
    alone = tile_arrays(fn("*s += ((float)m_j)*((float)(vx_i - vx_j))*((float)vx_i);"))
    assert [a.relative_to for a in alone] == [None, None]  # (vx_i also alone: absolute copies)
    assert tile_arrays(fn("*s += ((float)m_j)*((float)p_vx[j]);")) is None


@pytest.mark.slow
def test_a_3d_mixed_build_with_the_integrator_and_dissipation_tiles_every_pass_within_the_bound():
    """Viscosity and conductivity add a pass whose pairs read velocities, sound speeds
    and densities at j (and a max reduction): its loops run by tiles too, within the
    bound of the double build, 1 and 2 threads bit for bit."""
    from lagrange2c.simulate.driver import with_integrator

    dissipation = {"viscosity": {"alpha": 1.0, "beta": 2.0}, "conductivity": {"alpha": 1.0}}
    spec = double_model("polytrope_3d").spec
    double, mixed = (with_integrator(Model(dataclasses.replace(spec, precision=p, vector=True)), dissipation)
                     for p in ("double", "mixed"))
    assert mixed.source.source.count("_tile_pair(j_k,") == 3  # (3 passes, each pair loop printed once)
    st = random_state(double.spec, 1500, seed=2)
    cols = particle_state(double.equations, st["x"], st["v"], st["m"], st["h"], st["fields"] or None)
    one = mixed.compiled.evaluate_columns(cols, threads=1)
    err, where = norm_error(one, double.compiled.evaluate_columns(cols))
    assert 0.0 < err <= BOUND, f"{err:.2e} at {where}"
    two = mixed.compiled.evaluate_columns(cols, threads=2)
    assert all(np.array_equal(two[k], v) for k, v in one.items())


@pytest.mark.slow
def test_the_tiles_change_the_round_off_of_the_per_particle_scan_not_the_bound():
    """A build whose tiles never hold (TILE_TOL 0: every particle scans its rows as
    before the tiles) gives other round-off than the tiled one, both within the bound:
    the tiles are used, and they are what changed."""
    double = double_model("polytrope_3d")
    cols = _state(double, 1000)
    ref = double.compiled.evaluate_columns(cols)
    tiled = AtPrecision("polytrope_3d", "mixed").compiled.evaluate_columns(cols)
    scanned = AtPrecision("polytrope_3d", "mixed", defines=("POLYTROPE_3D_TILE_TOL=0.0",)).compiled \
        .evaluate_columns(cols)
    for got in (tiled, scanned):
        err, where = norm_error(got, ref)
        assert 0.0 < err <= BOUND, f"{err:.2e} at {where}"
    assert not np.array_equal(tiled["ax"], scanned["ax"])


@pytest.mark.slow
def test_a_group_whose_tile_would_exceed_its_capacity_scans_per_particle():
    """Particles all within reach of each other: at 3000 every tile would hold them all,
    more than NAME_TILE_CAP (2048), so every group scans per particle: the result is the
    tiles-off build's (TILE_TOL 0) bit for bit, and within the bound of the double
    build; at 1000 (within the capacity: the control) the tiles are used, and it is not."""
    double = double_model("polytrope_3d")
    mixed = AtPrecision("polytrope_3d", "mixed")
    off = AtPrecision("polytrope_3d", "mixed", defines=("POLYTROPE_3D_TILE_TOL=0.0",))
    for n, scanned in ((3000, True), (1000, False)):
        cols = _state(double, n)
        cols["h"] = np.full_like(cols["h"], 2.0 * float(np.ptp(cols["x"])))
        got, without = mixed.compiled.evaluate_columns(cols), off.compiled.evaluate_columns(cols)
        assert all(np.array_equal(got[k], without[k]) for k in got) == scanned, n
        err, where = norm_error(got, double.compiled.evaluate_columns(cols))
        assert 0.0 < err <= BOUND, f"{n}: {err:.2e} at {where}"


@pytest.mark.slow
def test_a_tile_whose_offsets_float32_cannot_hold_is_scanned_per_particle():
    """One particle 1e5 below 300 others: the cells grow ~80 wide, and a tile's offsets
    from its centre with them (float32 holds them to ~5e-6, against a reach of ~0.2).
    The tile steps aside there (TILE_TOL: those groups scan per particle, their
    separations formed in double) and the result is within the bound; with the guard
    off (TILE_TOL huge) it is far outside it (the negative control)."""
    double = double_model("polytrope_3d")
    near = _far_flung(_state(double, 300), 1e5)
    ref = double.compiled.evaluate_columns(near)
    err, where = norm_error(AtPrecision("polytrope_3d", "mixed").compiled.evaluate_columns(near), ref)
    assert 0.0 < err <= BOUND, f"{err:.2e} at {where}"
    unguarded = AtPrecision("polytrope_3d", "mixed", defines=("POLYTROPE_3D_TILE_TOL=1e30",))
    err, where = norm_error(unguarded.compiled.evaluate_columns(near), ref)
    assert err > 10 * BOUND, f"{err:.2e} at {where}"


def test_a_subset_evaluation_of_a_mixed_build_is_its_full_evaluation_bit_for_bit():
    """The subset path sorts into the same cells and scans the same float32 copies."""
    mixed = AtPrecision("polytrope_3d", "mixed")
    cols = _state(double_model("polytrope_3d"), 300)
    full = mixed.compiled.evaluate_columns(cols, threads=1)
    active = np.arange(0, 300, 7)
    sub = mixed.compiled.evaluate_subset_columns(cols, active, full, threads=1)
    for name, values in full.items():
        assert np.array_equal(sub[name][active], values[active]), name


@pytest.mark.slow
def test_a_run_refuses_when_its_state_leaves_the_window():
    """Integrator.advance checks the state each call: the masses scaled out of the
    window after the start are refused before the C runs, the state left as it was."""
    from lagrange2c.run.runtime import Integrator
    from lagrange2c.simulate.driver import with_integrator

    base = with_integrator(double_model("polytrope_1d"))
    mixed = AtPrecision("polytrope_1d", "mixed", base=base)
    cols = _state(base, 200)
    integ = Integrator(mixed.compiled, cols, threads=1, dt_fixed=1e-4)
    integ.advance(1e-3)
    assert integ.steps == 10
    integ.arrays["m"] *= 2.0**-140
    x = integ.arrays["x"].copy()
    with pytest.raises(PrecisionError, match="m has a value"):
        integ.advance(2e-3)
    assert integ.steps == 10 and np.array_equal(integ.arrays["x"], x)


def test_the_window_is_checked_on_every_input_but_the_positions():
    assert state_problem({"h": np.array([0.1, 2.0**-41])}).startswith("h has a value of magnitude")
    assert state_problem({"vx": np.array([0.0, -(2.0**41)])}).startswith("vx has")
    assert state_problem({"vx": np.zeros(3), "m": np.array([2.0**-40, 2.0**40])}) is None
    check_state("double", {"m": np.array([1e-300])}, ["m"])  # (a double build takes anything)
    with pytest.raises(PrecisionError):
        check_state("single", {"m": np.array([1e-300])}, ["m"])


def test_a_cached_float32_model_keeps_its_precision(tmp_path, monkeypatch):
    """A warm run loads the interface from the model cache: it must still refuse."""
    monkeypatch.setenv("LAGRANGE2C_CACHE_DIR", str(tmp_path))
    mixed = AtPrecision("polytrope_3d", "mixed")
    iface = modelcache.interface_of(mixed.equations)
    assert iface.precision == "mixed"
    em = modelcache.EmittedModel(mixed.source.files(), mixed.source.cdef, "polytrope_3d.c", iface)
    assert modelcache.store("k" * 64, em)
    assert modelcache.load("k" * 64, "polytrope_3d").interface.precision == "mixed"


@pytest.mark.parametrize("cc", COMPILERS)
@pytest.mark.parametrize("precision", ["mixed", pytest.param("single", marks=pytest.mark.slow)])
@pytest.mark.parametrize("stem", CASES)
def test_float_builds_compile_warning_free_under_strict_c99(stem, precision, cc, tmp_path):
    """gcc and clang, with -fopenmp (the omp simd loops)."""
    model = AtPrecision(stem, precision)
    model.write_c(tmp_path)
    flags = ["-std=c99", "-Wall", "-Wextra", "-Wshadow", "-Werror", "-pedantic", "-O1", "-fopenmp", "-c"]
    proc = subprocess.run([cc, *flags, f"{model.name}.c", "-o", "model.o"], cwd=tmp_path,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


@pytest.mark.parametrize("stem", ADAPTIVE)
def test_adaptive_h_is_refused_in_float32_at_spec_load(stem):
    text = (ROOT / "examples" / f"{stem}.toml").read_text()
    assert "[codegen]" not in text
    with pytest.raises(SpecError, match=r"\[codegen\] precision: .mixed. is not supported with adaptive h"):
        loads_spec(text + '\n[codegen]\nprecision = "mixed"\n')


def test_adaptive_h_is_refused_in_float32_at_emit_for_a_spec_built_in_python():
    spec = loads_spec((ROOT / "examples" / "entropy_gas_1d.toml").read_text())
    with pytest.raises(SpecError, match="adaptive h"):
        Model(dataclasses.replace(spec, precision="single", vector=True)).source


@pytest.mark.parametrize("value", ['"half"', '""', "1", "true", '["mixed"]'])
def test_a_bad_precision_is_one_line_naming_the_key(value):
    text = (ROOT / "examples" / "polytrope_3d.toml").read_text()
    with pytest.raises(SpecError, match="must be one of 'double', 'mixed', 'single'") as e:
        loads_spec(text + f"\n[codegen]\nprecision = {value}\n")
    assert "[codegen] precision" in str(e.value) and "\n" not in str(e.value)


def test_the_cli_refuses_a_float32_adaptive_model_in_one_line_with_exit_2(tmp_path):
    spec = tmp_path / "adaptive.toml"
    spec.write_text((ROOT / "examples" / "entropy_gas_1d.toml").read_text()
                    + '\n[codegen]\nprecision = "mixed"\n')
    code, out, err = run_cli("emit", spec, "-o", tmp_path / "c")
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "[codegen] precision" in err and "adaptive h" in err
    assert not (tmp_path / "c").exists()  # (nothing written)


def test_single_without_the_vector_loops_is_refused():
    text = (ROOT / "examples" / "polytrope_2d.toml").read_text()  # (2D: vector = false by default)
    assert "[codegen]" not in text
    with pytest.raises(SpecError, match="vector = true"):
        loads_spec(text + '\n[codegen]\nprecision = "single"\n')
    assert loads_spec(text + '\n[codegen]\nprecision = "single"\nvector = true\n').precision == "single"


def test_the_default_is_double_and_prints_no_float():
    model = double_model("polytrope_3d")
    assert model.spec.precision == "double"
    assert "float" not in model.source.source and "sqrtf" not in model.source.source


def test_a_3d_float32_build_scans_float32_copies_relative_to_the_cells():
    """docs/precision.md, "The float32 scan": the rows of cells read the float32
    copies (2 scans: density and forces), the host lists and the tiles the double ones."""
    c = AtPrecision("polytrope_3d", "mixed").source.source
    assert c.count("const float dx = (rel_x_i_hi - rel_x_hi[j]) + (rel_x_i_lo - rel_x_lo[j]);") == 2
    assert "const double dx = x_i - p_x[j];" in c  # (the host lists' scan)
    assert "rel_x_hi" not in AtPrecision("polytrope_2d", "mixed").source.source  # (2D: double copies)


@pytest.mark.parametrize("precision", ["mixed", pytest.param("single", marks=pytest.mark.slow)])
def test_every_pair_loop_of_a_float32_build_is_reported_vectorised(precision, tmp_path):
    """tests/test_vectorise.py's criterion (gcc's and clang's own reports) on the 3D
    golden model built in float32: the narrowing leaves no pair loop scalar."""
    model = AtPrecision("polytrope_3d", precision)
    model.write_c(tmp_path)
    c_file = tmp_path / "polytrope_3d.c"
    # (8 as the double build: 2 pair loops, one function a pass, 4 scans, the tiles' 2; and the
    # cell tiles' 10, per pass the smallest h of the tile, the copy into it, its scan, its
    # compaction (those two for gcc alone), its pair loop (one function, called at the flush
    # and at the end).  Before session 15: 18 + 12, each pair loop printed where it ran.  A
    # single build's public tile kernels (emit/tiles.py, docs/embedding.md) print their own pair
    # loop a pass, float pairs into double sums (NAME_PASS_pairs_double): 2 more for both)
    gcc_loops, clang_loops = (18, 14) if precision == "mixed" else (20, 16)
    assert len(vectorise.expected(c_file)) == gcc_loops
    assert len(vectorise.expected(c_file, clang=True)) == clang_loops
    if shutil.which("gcc"):
        vectorise.assert_gcc_vectorises_every_pair_loop(c_file)
    if shutil.which("clang"):
        vectorise.assert_clang_vectorises_every_pair_loop(c_file)


def _fused_multiply_adds(model: Model, tmp_path) -> int:
    """The FMA instructions in the object gcc makes of ``model`` (AVX2 + FMA)."""
    out = tmp_path / model.spec.precision
    model.write_c(out)
    flags = ["-std=c99", "-O2", "-march=x86-64-v3", *VECTOR_FLAGS, "-c"]  # (-O1 fuses nothing)
    subprocess.run(["gcc", *flags, f"{model.name}.c", "-o", "m.o"], cwd=out, check=True)
    asm = subprocess.run(["objdump", "-d", "m.o"], cwd=out, capture_output=True, text=True, check=True).stdout
    return sum(asm.count(op) for op in ("vfmadd", "vfmsub", "vfnmadd", "vfnmsub"))


@pytest.mark.slow  # (two -O2 builds: ~7 s)
@pytest.mark.skipif(not (shutil.which("gcc") and shutil.which("objdump")), reason="needs gcc and objdump")
def test_a_float32_build_fuses_its_multiply_adds_and_the_double_build_does_not(tmp_path):
    """emit/precision.py's contract_pragma: gcc under -std=c99 contracts nothing, so the
    double build (its C unchanged, the negative control) has no FMA at all."""
    assert _fused_multiply_adds(double_model("polytrope_3d"), tmp_path) == 0
    assert _fused_multiply_adds(AtPrecision("polytrope_3d", "mixed"), tmp_path) > 50


def test_a_float32_build_raises_a_name_to_the_fifth_or_sixth_power_in_three_multiplies():
    """emit/precision.py FloatPrinter._print_Pow: by squaring; the double printer (the
    negative control: its C unchanged) keeps the chain, and a cube is a chain in both."""
    import sympy as sp

    from lagrange2c.emit.precision import FloatPrinter
    from lagrange2c.emit.printer import SPHCodePrinter

    s = sp.Symbol("s0")
    f, d = FloatPrinter("m"), SPHCodePrinter("m")
    for n in range(4, 9):  # (n factors of s0 in all, against the double printer's chain)
        assert f.doprint(s**n).count("s0") == n and d.doprint(s**n) == "(" + "*".join(["s0"] * n) + ")"
    # (the repeated (s0*s0) is one product: s0^2, s0^4, and the last)
    assert f.doprint(s**5) == "(((s0*s0)*(s0*s0))*s0)" and f.doprint(s**6) == "(((s0*s0)*(s0*s0))*(s0*s0))"
    assert f.doprint(s**3) == d.doprint(s**3) == "(s0*s0*s0)"
    assert "(((s0*s0)*(s0*s0))*(s0*s0))" in AtPrecision("polytrope_3d", "mixed").source.source


def test_the_cuda_target_refuses_a_float32_model():
    from lagrange2c.emit.cuda.printer import context
    from lagrange2c.errors import NotSupportedError

    with pytest.raises(NotSupportedError, match="CUDA target is double only"):
        context(AtPrecision("polytrope_3d", "mixed").equations)



@pytest.mark.slow
def test_the_mixed_3d_build_runs_clean_under_asan_and_ubsan_in_the_c_host(tmp_path):
    """The example C host (examples/embed/host.c), 20 leapfrog steps, with the mixed
    build's float32 scan (its padded copies: every block of 16 read whole, past the
    row's end) under -fsanitize=address,undefined at -O3 -march=x86-64-v3; the state
    it ends in within the documented bound of the double build's in Python."""
    from test_embed import EMBED, SANITIZE, WARN, lattice_state, leapfrog, parse, run_host, write_state

    from lagrange2c.run.jit import VECTOR_FLAGS

    if shutil.which("gcc") is None:
        pytest.skip("needs gcc")
    mixed = AtPrecision("polytrope_3d", "mixed")
    mixed.write_c(tmp_path)
    assert "rel_x_hi[j]" in (tmp_path / "polytrope_3d.c").read_text()
    state = lattice_state(3)
    write_state(tmp_path / "state.txt", *state)
    flags = ["-std=c99", *WARN, *SANITIZE, "-O3", "-march=x86-64-v3", *VECTOR_FLAGS]
    obj, exe = tmp_path / "model.o", tmp_path / "host"
    subprocess.run(["gcc", *flags, "-c", str(tmp_path / "polytrope_3d.c"), "-o", str(obj)], check=True)
    subprocess.run(["gcc", *flags, f"-I{EMBED}", f"-I{tmp_path}", "-DMODEL_NAME=polytrope_3d",
                    "-DMODEL_UPPER=POLYTROPE_3D", str(EMBED / "host.c"), str(obj), "-o", str(exe), "-lm"],
                   check=True)
    proc = run_host(exe, tmp_path)
    assert proc.returncode == 0 and "runtime error" not in proc.stderr and "Sanitizer" not in proc.stderr, \
        proc.stderr[-3000:]
    reference = leapfrog(double_model("polytrope_3d"), *(a.copy() for a in state))
    for name, got, ref in zip(("x", "v", "rho", "a"), parse(proc.stdout, 3), reference):
        ref = np.asarray(ref).reshape(got.shape)
        err = float(np.max(np.abs(got - ref))) / float(np.max(np.abs(ref)))
        assert 0.0 < err <= BOUND, f"{name}: {err:.2e}"
