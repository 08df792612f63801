"""Emitted C: golden files, strict compilation, and only what the model needs."""

import dataclasses
import functools
import re
import shutil
import subprocess

import numpy as np
import pytest
from conftest import ROOT, example

from lagrange2c import __version__
from lagrange2c.api import load, loads
from lagrange2c.verify.golden import INTEGRATOR_VARIANTS, example_specs, golden_files, variant_files

SPECS = example_specs(ROOT)


@pytest.mark.parametrize("spec", SPECS, ids=lambda p: p.stem)
def test_golden_files_are_up_to_date(spec):
    """Re-emit each example; regenerate with `python -m lagrange2c.verify.golden` and review the diff."""
    for rel, text in golden_files(spec, ROOT).items():
        path = ROOT / rel
        assert path.exists(), f"{rel} missing: run python -m lagrange2c.verify.golden"
        assert path.read_text() == text, f"{rel} differs: run python -m lagrange2c.verify.golden"


@pytest.mark.parametrize("folder", sorted(INTEGRATOR_VARIANTS))
def test_golden_integrator_variants_are_up_to_date(folder):
    """`emit --integrator --dissipation` output, kept golden like the examples."""
    for rel, text in variant_files(folder, ROOT).items():
        path = ROOT / rel
        assert path.exists(), f"{rel} missing: run python -m lagrange2c.verify.golden"
        assert path.read_text() == text, f"{rel} differs: run python -m lagrange2c.verify.golden"


def test_the_golden_integrator_variant_matches_what_the_cli_emits(tmp_path):
    """The golden variant is built the way `emit --integrator --dissipation` builds it."""
    import json

    from conftest import run_cli

    example_name, dissipation = INTEGRATOR_VARIANTS["entropy_gas_1d_integrator"]
    code, _, err = run_cli("emit", f"examples/{example_name}.toml", "--integrator",
                           "--dissipation", json.dumps(dissipation), "-o", tmp_path)
    assert code == 0, err
    for rel, text in variant_files("entropy_gas_1d_integrator", ROOT).items():
        assert (tmp_path / rel.name).read_text() == text


COMPILERS = [c for c in ("gcc", "clang") if shutil.which(c)]


def _accepts_openmp(cc, *flags):
    proc = subprocess.run([cc, "-fopenmp", *flags, "-x", "c", "-fsyntax-only", "-"],
                          input="#include <omp.h>\nint main(void) { return 0; }\n",
                          capture_output=True, text=True)
    return proc.returncode == 0


# The functions of omp.h the C calls: enough to compile (not link) with -fopenmp where
# the compiler has OpenMP but no omp.h of its own (clang without libomp-dev), so that
# its OpenMP diagnostics (-Wpass-failed on a `simd` it cannot honour) are still seen.
OMP_STUB = ("int omp_get_num_procs(void);\nint omp_get_max_threads(void);\n"
            "int omp_get_thread_num(void);\n")


def _openmp_flags(cc, tmp_path):
    if _accepts_openmp(cc):
        return ["-fopenmp"]
    (tmp_path / "omp_stub").mkdir()
    (tmp_path / "omp_stub" / "omp.h").write_text(OMP_STUB)
    if _accepts_openmp(cc, "-I", str(tmp_path / "omp_stub")):
        return ["-fopenmp", "-I", str(tmp_path / "omp_stub")]
    pytest.skip(f"{cc} does not take -fopenmp here")


@functools.cache
def _derived(spec):
    """The model of ``spec``, derived once in a process for its four compiles below."""
    return load(spec)


@pytest.mark.parametrize("cc", COMPILERS)
@pytest.mark.parametrize("openmp", [False, True])
@pytest.mark.parametrize("spec", SPECS, ids=lambda p: p.stem)
def test_emitted_c_compiles_warning_free(spec, cc, openmp, tmp_path):
    """Every golden model, strict C99 and no shadowed local (a fused pass declares
    nothing the loop it runs in holds), with and without OpenMP; its header from C++
    (the same check for every compiler and flag: run once a model)."""
    model = _derived(spec)
    model.write_c(tmp_path)
    flags = ["-std=c99", "-Wall", "-Wextra", "-Wshadow", "-Werror", "-pedantic", "-O3", "-c"]
    flags += _openmp_flags(cc, tmp_path) if openmp else []
    proc = subprocess.run([cc, *flags, f"{model.name}.c", "-o", "model.o"], cwd=tmp_path,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    if shutil.which("g++") and cc == COMPILERS[0] and not openmp:  # the header is usable from C++
        (tmp_path / "use.cpp").write_text(f'#include "{model.name}.h"\nint main() {{ return 0; }}\n')
        proc = subprocess.run(["g++", "-std=c++11", "-Wall", "-Wextra", "-Werror", "-pedantic",
                               "-c", "use.cpp", "-o", "use.o"], cwd=tmp_path,
                              capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr


def test_header_comment_names_spec_and_version():
    model = load(example("polytrope_2d"))
    for text in (model.source.header, model.source.source):
        head = text.split("*/")[0]
        assert f"lagrange2c {__version__}" in head and "polytrope_2d.toml" in head
        assert model.spec.source_sha256[:16] in head
    assert f"lagrange2c {__version__}" in model.source.runtime.split("*/")[0]


def test_the_runtime_is_the_same_for_every_model():
    """l2c_runtime.h depends on no model (the golden files hold it once)."""
    runtimes = {load(spec).source.runtime for spec in SPECS}
    assert runtimes == {(ROOT / "generated" / "l2c_runtime.h").read_text()}


def test_no_global_mutable_state():
    src = load(example("polytrope_3d")).source.source
    # file-scope declarations: only functions, typedefs and `static const` tables
    depth, offenders = 0, []
    for line in src.splitlines():
        if depth == 0 and re.match(r"^(static\s+)?(double|int|long|size_t)\s+\w+\s*(\[|=|;)", line):
            offenders.append(line)
        depth += line.count("{") - line.count("}")
    assert not offenders, offenders


def _model_text(dimension, density, definitions="", extra=""):
    return f"""
name = "m{dimension}"
dimension = {dimension}
[lagrangian]
density = "{density}"
[lagrangian.definitions]
{definitions}
[kernel]
name = "cubic_spline"
{extra}"""


def test_only_what_the_model_needs():
    poly = 'u = "rho**(2/5)/(2/5)"'
    one = loads(_model_text(1, "rho*v2/2 - rho*u", poly)).source
    assert not re.search(r"\b(vy|vz|ay|az|dy|dz)\b", one.source + one.header)
    three = loads(_model_text(3, "rho*v2/2 - rho*u", poly)).source
    assert re.search(r"\baz\b", three.header)
    # no internal energy defined: no pressure or du/dt outputs at all
    bare = loads(_model_text(2, "rho*v2/2 - rho**2")).source
    assert "pressure" not in bare.header and "du_dt" not in bare.header
    # an external potential adds its term, and nothing else, to the force pass
    plain = loads(_model_text(2, "rho*v2/2 - rho*u", poly)).source.source
    grav = loads(_model_text(2, "rho*v2/2 - rho*u - 3*rho*y", poly)).source.source
    def force_pass(src):
        return src.split("_force_pass(const")[1].split("_error_string")[0]
    assert force_pass(grav).count("- 3") == 1 and "- 3" not in force_pass(plain)
    assert len(force_pass(grav).splitlines()) == len(force_pass(plain).splitlines())
    # parameters are folded: no parameter names survive into the C
    folded = loads(_model_text(2, "rho*v2/2 - rho*u", 'u = "K*rho**(g - 1)/(g - 1)"',
                               "[parameters]\nK = 2.5\ng = 1.5")).source.source
    assert not re.search(r"\b(K|g)\b", folded)
    # open boundaries: no minimum-image code; a periodic axis gets it, only that axis
    periodic = loads(_model_text(2, "rho*v2/2 - rho*u", poly,
                                 "[box]\nsize = [1.0, 2.0]\nperiodic = [true, false]")).source.source
    assert "floor(dx / 1.0 + 0.5)" in periodic and "floor(dy" not in periodic
    assert "floor(dx /" not in plain


def test_energy_output_can_be_left_out():
    """[codegen] energy = false removes the per-particle energy and the pair-potential
    energy sums from the C, and changes nothing else the model computes."""
    from lagrange2c.verify.check import random_state

    text = open(example("self_gravitating_blob_3d")).read()
    on = loads(text, source="on")
    off = loads(text + "\n[codegen]\nenergy = false\n", source="off")
    src = off.source.source + off.source.header
    assert not re.search(r"energy_i|->energy|_energy_sum|\*\w*energy;", src)
    assert re.search(r"energy_i", on.source.source) and "_energy_sum" in on.source.source
    st = random_state(on.spec, 60, seed=2)
    a = on.evaluate(st["x"], st["v"], st["m"], st["h"])
    b = off.evaluate(st["x"], st["v"], st["m"], st["h"])
    assert "energy" not in b and "total_energy" not in b and "total_energy" in a
    for k in b:
        np.testing.assert_array_equal(b[k], a[k])


def test_energy_option_errors():
    from lagrange2c.errors import NotSupportedError, SpecError
    from lagrange2c.simulate.driver import scene_model
    from lagrange2c.simulate.scenes import get

    text = example("polytrope_2d").read_text() + '\n[codegen]\nenergy = "no"\n'
    with pytest.raises(SpecError, match=r"p\.toml.*\[codegen\] energy.*true or false"):
        loads(text, source="p.toml")
    scene = get("sound_wave_1d")
    scene = dataclasses.replace(scene, model=dataclasses.replace(scene.model, energy_output=False))
    with pytest.raises(NotSupportedError, match=r"\[codegen\] energy"):
        scene_model(scene, scene.initial(16)).equations
