"""The vector build ([codegen] vector = true) computes what the scalar build computes:
every output within 1e-13 of it, norm-wise (max |vector - scalar| / max |scalar| per
output: the sums are only reassociated across SIMD lanes, and an acceleration near
zero has no relative digits of its own), along every path through the C (the cell
list with 1 and 2 threads, the host's neighbour lists, the stages one at a time).
The oracle is the scalar build, itself checked against SymPy and the explicit
N-particle sums by the rest of the suite.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lagrange2c.api import Model
from lagrange2c.front.spec import loads_spec
from lagrange2c.run.runtime import particle_state
from lagrange2c.simulate.driver import with_integrator
from lagrange2c.verify.check import random_state
from lagrange2c.verify.golden import ROOT, example_specs

TOL = 1e-13
DISSIPATION = {"viscosity": {"alpha": 1.0, "beta": 2.0}, "conductivity": {"alpha": 1.0}}
#: adaptive h: the Newton iteration stops within its tolerance (1e-10 by default), so a
#: round-off difference in the sums may move h, and every output, by up to that much;
#: driven to 1e-14, h (and the outputs) agree to round-off
H_TOLERANCE = 1e-14


def variants(text: str, source: str, integrator: dict | None = None) -> dict[bool, Model]:
    spec = loads_spec(text, source=source)
    out = {}
    for vector in (True, False):
        model = Model(dataclasses.replace(spec, vector=vector))
        out[vector] = with_integrator(model, integrator) if integrator is not None else model
    return out


def all_pairs(n: int):
    return np.arange(n + 1, dtype=np.uintp) * n, np.tile(np.arange(n, dtype=np.uintp), n)


def runs(model: Model, cols: dict, h_tolerance: float | None = None) -> dict[str, dict]:
    c, n, tol = model.compiled, len(cols["m"]), h_tolerance
    out = {f"cells, {t} threads": c.evaluate_columns(cols, threads=t, h_tolerance=tol) for t in (1, 2)}
    out["host lists"] = c.evaluate_columns(cols, threads=2, neighbours=all_pairs(n), h_tolerance=tol)
    density = c.evaluate_columns(cols, stage="density", h_tolerance=tol)
    out["stages"] = c.evaluate_columns(cols, stage="forces", outputs=density, h_tolerance=tol)
    return out


def worst(vector: dict, scalar: dict) -> tuple[float, str]:
    """The largest norm-wise difference over the paths and outputs, and where."""
    out = (0.0, "")
    for path, outputs in scalar.items():
        for name, ref in outputs.items():
            got = vector[path][name]
            assert np.all(np.isfinite(ref)) and np.all(np.isfinite(got)), (path, name)
            scale = np.max(np.abs(ref))
            err = float(np.max(np.abs(got - ref)) / scale) if scale > 0 else float(np.max(np.abs(got)))
            out = max(out, (err, f"{path}: {name}"))
    return out


def check(models: dict[bool, Model], n: int = 600, seed: int = 1) -> None:
    vec, sca = models[True], models[False]
    assert "_SIMD(" in vec.source.source and "_SIMD(" not in sca.source.source
    st = random_state(vec.spec, n, seed=seed)
    cols = particle_state(vec.equations, st["x"], st["v"], st["m"], st["h"], st["fields"] or None)
    tol = H_TOLERANCE if vec.equations.adaptive else None
    err, where = worst(runs(vec, cols, tol), runs(sca, cols, tol))
    assert err <= TOL, f"{vec.name}: vector vs scalar {err:.2e} at {where}"


def _periodic(stem: str, flags: str) -> str:
    d = flags.count(",") + 1
    return (ROOT / "examples" / f"{stem}.toml").read_text() + (
        f"\n[box]\nsize = [{', '.join(['1.0'] * d)}]\nperiodic = {flags}\n")


#: the two fast 3D tests build the same pair of models: one worker builds them once
SAME_MODELS = pytest.mark.xdist_group("test_vectorise_equivalence_3d")


@SAME_MODELS
def test_the_3d_vector_build_computes_what_the_scalar_build_computes_and_the_comparison_can_fail():
    """polytrope_3d along every path; negative control: the same comparison fails outputs
    changed by 1e-12 relative."""
    path = ROOT / "examples" / "polytrope_3d.toml"
    models = variants(path.read_text(), "examples/polytrope_3d.toml")
    st = random_state(models[True].spec, 343, seed=1)
    cols = particle_state(models[True].equations, st["x"], st["v"], st["m"], st["h"])
    scalar = runs(models[False], cols)
    nudged = {p: {k: v * (1 + 1e-12) for k, v in o.items()} for p, o in scalar.items()}
    assert worst(nudged, scalar)[0] > TOL
    assert worst(runs(models[True], cols), scalar)[0] <= TOL


@SAME_MODELS
def test_the_3d_vector_build_finds_every_pair_of_a_lattice_whose_neighbours_sit_on_cell_bounds():
    """A lattice of spacing dx with h = dx (reach 2 dx): the vector build's cells (a reach
    wide across x, an eighth along x: ir/layout.py, CELL_SHAPE) have particles exactly on
    their bounds, and pairs at exactly the reach (left out).  Every output equals the
    scalar build's (other cells) to round-off; negative control: the comparison fails
    when one particle's pairs weigh twice what they do (its mass doubled)."""
    path = ROOT / "examples" / "polytrope_3d.toml"
    models = variants(path.read_text(), "examples/polytrope_3d.toml")
    assert "1, 8, 0 /* cells" in models[True].source.source  # (the cells this is about)
    side, dx = 7, 0.125
    grid = np.stack(np.meshgrid(*[np.arange(side) * dx] * 3, indexing="ij"), axis=-1).reshape(-1, 3)
    n = len(grid)
    v = np.sin(np.arange(3 * n, dtype=float)).reshape(n, 3)
    m, h = np.full(n, dx**3), np.full(n, dx)
    cols = particle_state(models[True].equations, grid, v, m, h)
    scalar = runs(models[False], cols)
    assert worst(runs(models[True], cols), scalar)[0] <= TOL
    m2 = m.copy()
    m2[n // 2] *= 2.0  # (each of its pairs counted twice: what a pair missed would move)
    other = runs(models[False], particle_state(models[True].equations, grid, v, m2, h))
    assert worst(other, scalar)[0] > TOL


@pytest.mark.slow
@pytest.mark.parametrize("spec_path", example_specs(), ids=lambda p: p.stem)
def test_every_example_model_vector_build_computes_what_its_scalar_build_computes(spec_path):
    check(variants(spec_path.read_text(), f"examples/{spec_path.name}"))


@pytest.mark.slow
@pytest.mark.parametrize("stem, flags", [("polytrope_2d", "[true, false]"),
                                         ("polytrope_3d", "[true, false, true]"),
                                         ("adaptive_polytrope_3d", "[true, true, true]")])
def test_periodic_vector_builds_compute_what_their_scalar_builds_compute(stem, flags):
    check(variants(_periodic(stem, flags), f"examples/{stem}.toml"))


@pytest.mark.slow
@pytest.mark.parametrize("stem", ["polytrope_3d", "entropy_gas_1d"])
def test_vector_builds_with_the_integrator_and_dissipation_compute_what_scalar_builds_compute(stem):
    path = ROOT / "examples" / f"{stem}.toml"
    check(variants(path.read_text(), f"examples/{path.name}", DISSIPATION))


@pytest.mark.slow
@pytest.mark.parametrize("stem", ["polytrope_3d", "polytrope_2d"])
def test_the_vector_build_runs_clean_under_asan_and_ubsan_in_the_c_host(stem, tmp_path):
    """The example C host (examples/embed/host.c), its 20-step leapfrog against the same
    in Python, the model built vectorised (-O3 -march=x86-64-v3 and the vector flags, so
    that the SIMD loops and their buffers are what runs) with -fsanitize=address,undefined."""
    import shutil
    import subprocess

    from test_embed import (
        EMBED,
        SANITIZE,
        WARN,
        check_against_python,
        lattice_state,
        leapfrog,
        run_host,
        write_state,
    )

    from lagrange2c.run.jit import VECTOR_FLAGS

    if shutil.which("gcc") is None:
        pytest.skip("needs gcc")
    spec = loads_spec((ROOT / "examples" / f"{stem}.toml").read_text(), source=f"examples/{stem}.toml")
    model = Model(dataclasses.replace(spec, vector=True))
    model.write_c(tmp_path)
    assert "_SIMD(" in (tmp_path / f"{stem}.c").read_text()
    state = lattice_state(model.dimension)
    write_state(tmp_path / "state.txt", *state)
    flags = ["-std=c99", *WARN, *SANITIZE, "-O3", "-march=x86-64-v3", *VECTOR_FLAGS]
    obj, exe = tmp_path / "model.o", tmp_path / "host"
    subprocess.run(["gcc", *flags, "-c", str(tmp_path / f"{stem}.c"), "-o", str(obj)], check=True)
    subprocess.run(["gcc", *flags, f"-I{EMBED}", f"-I{tmp_path}", f"-DMODEL_NAME={stem}",
                    f"-DMODEL_UPPER={stem.upper()}", str(EMBED / "host.c"), str(obj), "-o", str(exe), "-lm"],
                   check=True)
    proc = run_host(exe, tmp_path)
    assert proc.returncode == 0 and "runtime error" not in proc.stderr and "Sanitizer" not in proc.stderr, \
        proc.stderr[-3000:]
    check_against_python(proc.stdout, model.dimension, leapfrog(model, *(a.copy() for a in state)))
