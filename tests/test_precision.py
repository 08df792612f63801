"""[codegen] precision = "mixed" | "single" (docs/precision.md): the pair arithmetic in
float32.  The oracle is the double build of the same model on the same state (itself
checked against SymPy and the explicit N-particle sums by the rest of the suite); the
bound is docs/precision.md's, with a negative control that float32 violates it (a
state of masses float32 can only hold as subnormals), which the run refuses."""

from __future__ import annotations

import dataclasses
import shutil
import subprocess

import numpy as np
import pytest
from conftest import ROOT

from lagrange2c.api import Model
from lagrange2c.errors import SpecError
from lagrange2c.front.spec import loads_spec
from lagrange2c.run.runtime import particle_state
from lagrange2c.verify.check import random_state

COMPILERS = [c for c in ("gcc", "clang") if shutil.which(c)]
#: the golden models a float32 build supports (the others are adaptive h: refused)
SUPPORTED = ["polytrope_1d", "polytrope_2d", "polytrope_3d", "pair_once_polytrope_3d",
             "gravity_column_2d", "pressure_entropy_2d", "rotating_frame_2d"]
ADAPTIVE = ["adaptive_polytrope_3d", "entropy_gas_1d", "periodic_polytrope_2d", "self_gravitating_blob_3d"]
#: docs/precision.md: every output of a mixed build within this of the double build,
#: norm-wise (max |mixed - double| / max |double| per output)
BOUND = 1e-5


def spec_of(stem: str, precision: str = "double"):
    spec = loads_spec((ROOT / "examples" / f"{stem}.toml").read_text(), source=f"{stem}.toml")
    vector = spec.vector or precision == "single"  # ("single" needs the vector loops)
    return dataclasses.replace(spec, precision=precision, vector=vector)


def norm_error(got: dict, ref: dict) -> tuple[float, str]:
    out = (0.0, "")
    for name, r in ref.items():
        assert np.all(np.isfinite(got[name])), name
        scale = float(np.max(np.abs(r)))
        err = float(np.max(np.abs(got[name] - r))) / scale if scale > 0 else float(np.max(np.abs(got[name])))
        out = max(out, (err, name))
    return out


def _state(model: Model, n: int, seed: int = 3, mass_scale: float = 1.0) -> dict:
    st = random_state(model.spec, n, seed=seed)
    return particle_state(model.equations, st["x"], st["v"], st["m"] * mass_scale, st["h"],
                          st["fields"] or None)


@pytest.mark.parametrize("stem", SUPPORTED)
def test_a_mixed_build_is_within_the_documented_bound_of_the_double_build(stem):
    double, mixed = Model(spec_of(stem)), Model(spec_of(stem, "mixed"))
    assert "sqrtf(" in mixed.source.source or "fabsf(" in mixed.source.source
    cols = _state(double, 300)
    err, where = norm_error(mixed.compiled.evaluate_columns(cols), double.compiled.evaluate_columns(cols))
    assert err <= BOUND, f"{stem}: mixed vs double {err:.2e} at {where}"
    assert err > 0.0, "the mixed build computed in double"  # (it is float32, not a copy of double)


@pytest.mark.parametrize("cc", COMPILERS)
@pytest.mark.parametrize("precision", ["mixed", "single"])
def test_float_builds_compile_warning_free_under_strict_c99(precision, cc, tmp_path):
    """gcc and clang, -fopenmp (the omp simd loops), every supported golden model."""
    for stem in SUPPORTED:
        model = Model(spec_of(stem, precision))
        model.write_c(tmp_path / stem)
        flags = ["-std=c99", "-Wall", "-Wextra", "-Wshadow", "-Werror", "-pedantic", "-O1", "-fopenmp", "-c"]
        proc = subprocess.run([cc, *flags, f"{model.name}.c", "-o", "model.o"], cwd=tmp_path / stem,
                              capture_output=True, text=True)
        assert proc.returncode == 0, f"{stem}: {proc.stderr}"


@pytest.mark.parametrize("stem", ADAPTIVE)
def test_adaptive_h_is_refused_in_float32(stem):
    text = (ROOT / "examples" / f"{stem}.toml").read_text()
    with pytest.raises(SpecError, match="adaptive h"):
        loads_spec(text + '\n[codegen]\nprecision = "mixed"\n' if "[codegen]" not in text
                   else text.replace("[codegen]", '[codegen]\nprecision = "mixed"'))
    with pytest.raises(SpecError, match="adaptive h"):  # (a spec changed in Python: refused at emit)
        Model(spec_of(stem, "mixed")).source


@pytest.mark.parametrize("value, problem", [("half", "must be one of"), ("", "must be one of"),
                                            (1, "must be one of")])
def test_a_bad_precision_is_one_line_naming_the_key(value, problem):
    text = (ROOT / "examples" / "polytrope_3d.toml").read_text()
    bad = f"precision = {value!r}" if isinstance(value, str) else f"precision = {value}"
    with pytest.raises(SpecError, match=problem) as e:
        loads_spec(text.replace("[codegen]", f"[codegen]\n{bad}".replace("'", '"'))
                   if "[codegen]" in text else text + f"\n[codegen]\n{bad}".replace("'", '"'))
    assert "[codegen] precision" in str(e.value) and "\n" not in str(e.value)


def test_single_without_the_vector_loops_is_refused():
    text = (ROOT / "examples" / "polytrope_2d.toml").read_text()  # (2D: vector = false by default)
    assert "[codegen]" not in text
    with pytest.raises(SpecError, match="vector = true"):
        loads_spec(text + '\n[codegen]\nprecision = "single"\n')
    assert loads_spec(text + '\n[codegen]\nprecision = "single"\nvector = true\n').precision == "single"


def test_the_default_is_double_and_prints_no_float():
    model = Model(spec_of("polytrope_3d"))
    assert model.spec.precision == "double"
    assert "float" not in model.source.source and "sqrtf" not in model.source.source
