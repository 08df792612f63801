"""The vectorised CPU lowering ([codegen] vector): the compilers' own reports say
that every pair loop it emits is vectorised, and the scalar loops are not.

gcc's ``loop vectorized`` remark at an ``omp simd`` line is not enough on its own:
gcc also reports the small loops over the reductions' per-lane copies there, and
does so when the pair loop itself failed.  A loop counts as vectorised when gcc
reports ``loop vectorized`` within it and ``couldn't vectorize loop`` nowhere in
it (the control test below builds without -fno-trapping-math, which gcc needs, and
checks that the criterion then fails).  clang: ``vectorized loop`` at the loop.
"""

from __future__ import annotations

import dataclasses
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from lagrange2c.api import Model
from lagrange2c.front.spec import loads_spec
from lagrange2c.run.jit import VECTOR_FLAGS
from lagrange2c.verify.golden import ROOT, example_specs

FLAGS = ["-std=c99", "-O3", "-march=x86-64-v3", "-fopenmp", "-I", str(ROOT / "generated"), "-c", "-o", "/dev/null"]


def emitted(tmp_path: Path, spec_path: Path, vector: bool) -> Path:
    """The model's C written into tmp_path, built with [codegen] vector as given."""
    spec = loads_spec(spec_path.read_text(), source=str(spec_path.relative_to(ROOT)))
    model = Model(dataclasses.replace(spec, vector=vector))
    out = tmp_path / ("vector" if vector else "scalar")
    out.mkdir()
    for name, text in model.source.files().items():
        (out / name).write_text(text)
    return out / f"{model.name}.c"


def simd_loops(c_file: Path) -> list[tuple[int, int, str]]:
    """(first, last line, pragma) of each loop marked NAME_SIMD("omp simd ..."): the
    macro's line to the closing brace of the for below it."""
    return simd_loops_of(c_file.read_text())


def simd_loops_of(text: str) -> list[tuple[int, int, str]]:
    """simd_loops of the C text."""
    lines = text.splitlines()
    out = []
    for k, line in enumerate(lines):
        if '_SIMD("omp simd' not in line:
            continue
        depth, end = 0, k + 1
        for end in range(k + 1, len(lines)):
            depth += lines[end].count("{") - lines[end].count("}")
            if depth == 0 and "}" in lines[end]:
                break
        out.append((k + 1, end + 1, line.strip()))
    return out


#: libm functions with no vector form gcc or clang uses without -ffast-math (-fveclib):
#: a pair loop that calls one stays scalar (docs/vectorisation.md)
SCALAR_LIBM = re.compile(r"\b(pow|exp|expm1|log|log1p|cbrt|sin|cos|tan|atan2?|sinh|cosh|tanh|erf)\(")


def pair_function_calls_libm(c_file: Path, first: int, last: int) -> bool:
    """Whether the pair function the loop of lines first..last calls uses such a function
    (no: a loop that calls none, the scan of the candidates within reach)."""
    text = c_file.read_text()
    lines = text.splitlines()[first - 1:last]
    names = {m[1] for line in lines for m in [re.search(r"(\w+_pair)\(", line)] if m}
    if not names:
        return False
    (name,) = names
    body = text[text.index(f"void {name}("):]
    return bool(SCALAR_LIBM.search(body[:body.index("\n}\n")]))


def expected(c_file: Path, clang: bool = False) -> list[tuple[int, int]]:
    """The omp simd loops a compiler must vectorise: all but those whose pair function
    calls a scalar-only libm function, and (clang 14) those with a max reduction and
    those marked for gcc alone (NAME_GCC_SIMD: the float32 tiles' compaction and min)."""
    return [(a, b) for a, b, pragma in simd_loops(c_file)
            if not pair_function_calls_libm(c_file, a, b)
            and not (clang and ("reduction(max:" in pragma or "_GCC_SIMD(" in pragma))]


def scalar_pair_loops(c_file: Path) -> list[int]:
    """The line of each for loop that directly contains a call of a pair function."""
    lines = c_file.read_text().splitlines()
    out = []
    for k, line in enumerate(lines):
        if re.match(r"\s*\w+_pass_pair\(", line):
            j = k - 1
            while not lines[j].lstrip().startswith("for ("):
                j -= 1
            out.append(j + 1)
    return out


def gcc_report(c_file: Path, *extra: str) -> list[tuple[int, str]]:
    proc = subprocess.run(["gcc", *FLAGS, *extra, "-fopt-info-vec-all", c_file.name],
                          capture_output=True, text=True, cwd=c_file.parent, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    pattern = re.compile(rf"^{re.escape(c_file.name)}:(\d+):\d+: (optimized|missed): (.*)$")
    return [(int(m[1]), m[2] + ": " + m[3]) for m in map(pattern.match, proc.stderr.splitlines()) if m]


def gcc_vectorised(report: list[tuple[int, str]], first: int, last: int) -> bool:
    inside = [text for line, text in report if first <= line <= last]
    return any(t.startswith("optimized: loop vectorized") for t in inside) and not any(
        t.startswith("missed: couldn't vectorize loop") for t in inside)


def clang_vectorised_lines(c_file: Path) -> set[int]:
    proc = subprocess.run(["clang", *FLAGS, *VECTOR_FLAGS, "-Rpass=loop-vectorize", c_file.name],
                          capture_output=True, text=True, cwd=c_file.parent, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    pattern = re.compile(rf"^{re.escape(c_file.name)}:(\d+):\d+: remark: vectorized loop")
    return {int(m[1]) for m in map(pattern.match, proc.stderr.splitlines()) if m}


def assert_gcc_vectorises_every_pair_loop(c_file: Path) -> None:
    assert simd_loops(c_file), f"{c_file.name}: no omp simd loop emitted"
    report = gcc_report(c_file, *VECTOR_FLAGS)
    failed = [(a, b) for a, b in expected(c_file) if not gcc_vectorised(report, a, b)]
    assert not failed, f"{c_file.name}: gcc left these pair loops (lines) scalar: {failed}"


def assert_clang_vectorises_every_pair_loop(c_file: Path) -> None:
    """(clang 14 vectorises no floating-point max reduction without -ffast-math; gcc does.)"""
    done = clang_vectorised_lines(c_file)
    failed = [(a, b) for a, b in expected(c_file, clang=True) if a not in done]
    assert not failed, f"{c_file.name}: clang left these pair loops (lines) scalar: {failed}"


needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
needs_clang = pytest.mark.skipif(shutil.which("clang") is None, reason="needs clang")
POLYTROPE_3D = ROOT / "examples" / "polytrope_3d.toml"


@needs_gcc
def test_gcc_reports_every_pair_loop_of_the_3d_golden_model_vectorised():
    # (2 pair loops, one function a pass that its passes and tile kernels call; 4 scans;
    # the 2 tile kernels' 2 scans.  Before session 15: 6 + 6 pair loops printed in place)
    assert len(expected(ROOT / "generated" / "polytrope_3d" / "polytrope_3d.c")) == 8
    assert_gcc_vectorises_every_pair_loop(ROOT / "generated" / "polytrope_3d" / "polytrope_3d.c")


@needs_gcc
def test_gcc_reports_the_adaptive_golden_models_newton_loops_vectorised_the_kept_candidates_among_them():
    """The h solve's density loops (emit/vector_newton.py): the scan, the pair loop after
    it, and the pair loop of the later iterations over the candidates kept from it."""
    c_file = ROOT / "generated" / "adaptive_polytrope_3d" / "adaptive_polytrope_3d.c"
    lines = c_file.read_text().splitlines()
    kept = next(k for k, line in enumerate(lines, 1) if line.lstrip().startswith("if (kept && radius_i"))
    # (the kept branch calls the pass's loop over the kept candidates, printed once above)
    called = re.match(r"\s*(\w+_pairs_kept)\(", lines[kept])
    assert called, "the kept branch does not call the loop over the kept candidates"
    start = next(k for k, line in enumerate(lines, 1) if f"void {called[1]}(" in line)
    loops = expected(c_file)
    first, last = next(((a, b) for a, b in loops if a > start), (0, 0))
    assert first and "{" in "".join(lines[start - 1:first]) and "}" not in "".join(lines[start:first - 1])
    report = gcc_report(c_file, *VECTOR_FLAGS)
    assert gcc_vectorised(report, first, last)
    assert_gcc_vectorises_every_pair_loop(c_file)


@needs_clang
def test_clang_reports_every_pair_loop_of_the_3d_golden_model_vectorised():
    assert_clang_vectorises_every_pair_loop(ROOT / "generated" / "polytrope_3d" / "polytrope_3d.c")


@needs_gcc
def test_the_scalar_build_of_the_same_model_is_reported_not_vectorised(tmp_path):
    """vector = false with the flags of before (no -fno-trapping-math: with it, gcc
    vectorises some scalar loops too, their sums in order; see docs/vectorisation.md)."""
    c_file = emitted(tmp_path, POLYTROPE_3D, vector=False)
    assert not simd_loops(c_file)
    loops = scalar_pair_loops(c_file)
    assert len(loops) >= 4  # (host lists and cell rows, density and force pass)
    report = gcc_report(c_file, "-fno-math-errno")
    vectorised = {line for line, text in report if text.startswith("optimized: loop vectorized")}
    assert not vectorised & set(loops)
    assert all(any(line == a and text.startswith("missed: couldn't vectorize loop") for line, text in report)
               for a in loops)


@needs_gcc
def test_the_criterion_fails_a_vector_build_without_the_flags_gcc_needs():
    """Without -fno-trapping-math gcc if-converts no comparison and leaves the pair loops
    scalar, though it still says 'loop vectorized' at their omp simd line.  (The scans
    of the candidates, which store the comparison and select nothing, vectorise.)"""
    c_file = ROOT / "generated" / "polytrope_3d" / "polytrope_3d.c"
    report = gcc_report(c_file, "-fno-math-errno")
    lines = c_file.read_text().splitlines()
    loops = [(a, b, p) for a, b, p in simd_loops(c_file) if any("_pair(" in t for t in lines[a - 1:b])]
    assert len(loops) == 2  # (one pair loop a pass, which the tile kernels call too)
    assert not any(gcc_vectorised(report, a, b) for a, b, _ in loops)
    assert any(line == a and text.startswith("optimized: loop vectorized") for a, _, _ in loops
               for line, text in report)


@pytest.mark.slow
@needs_gcc
@needs_clang
@pytest.mark.parametrize("spec_path", example_specs(), ids=lambda p: p.stem)
def test_every_example_model_built_with_vector_has_every_pair_loop_vectorised(tmp_path, spec_path):
    c_file = emitted(tmp_path, spec_path, vector=True)
    assert_gcc_vectorises_every_pair_loop(c_file)
    assert_clang_vectorises_every_pair_loop(c_file)


@pytest.mark.parametrize("stem, default", [("polytrope_1d", False), ("polytrope_2d", False),
                                           ("polytrope_3d", True)])
def test_the_vector_key_defaults_to_where_it_is_faster_and_can_be_set_either_way(stem, default):
    text = (ROOT / "examples" / f"{stem}.toml").read_text()
    assert loads_spec(text).vector is default
    for value in (True, False):
        assert loads_spec(text + f"\n[codegen]\nvector = {str(value).lower()}\n").vector is value


def test_a_vector_key_that_is_not_a_boolean_is_refused_naming_the_key():
    from lagrange2c.errors import SpecError

    text = (ROOT / "examples" / "polytrope_3d.toml").read_text()
    with pytest.raises(SpecError) as err:
        loads_spec(text + '\n[codegen]\nvector = "yes"\n')
    assert err.value.key == "[codegen] vector" and "true or false" in err.value.problem
