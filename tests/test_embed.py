"""The example hosts (examples/embed) against emitted models: every compiler, plain and
with sanitizers, under valgrind; their 20-step leapfrog matches the same leapfrog in
Python through Model.evaluate."""

import os
import shutil
import subprocess

import numpy as np
import pytest
from conftest import ROOT, example

from lagrange2c.api import load, loads
from lagrange2c.emit.codegen import ERRORS

EMBED = ROOT / "examples" / "embed"
MODELS = ("polytrope_1d", "polytrope_2d", "polytrope_2d:once")  # :once = [codegen] pair_loop
DT, STEPS = 2e-3, 20
STRICT = {"c": ["-std=c99"], "cpp": ["-std=c++11"], "f90": ["-std=f2008"]}
WARN = ["-Wall", "-Wextra", "-Werror", "-pedantic"]
SANITIZE = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all",
            "-fno-omit-frame-pointer", "-g"]
#: (host compiler, language, C compiler of the model)
HOSTS = [("gcc", "c", "gcc"), ("g++", "cpp", "gcc"), ("clang", "c", "clang"),
         ("clang++", "cpp", "clang"), ("gfortran", "f90", "gcc")]


def lattice_state(d, seed=1):
    """A jittered lattice of 8 (1D: 12) particles a side with small random velocities."""
    rng = np.random.default_rng(seed)
    side = 12 if d == 1 else 8
    dx = 1.0 / side
    grid = np.stack(np.meshgrid(*[np.arange(side) * dx] * d, indexing="ij"), -1).reshape(-1, d)
    x = grid + 0.1 * dx * rng.standard_normal(grid.shape)
    v = 0.1 * rng.standard_normal(grid.shape)
    n = len(x)
    return x, v, np.full(n, dx**d) * (1 + 0.1 * rng.random(n)), np.full(n, 1.3 * dx)


def write_state(path, x, v, m, h):
    n, d = x.shape
    with open(path, "w") as f:
        f.write(f"{n} {d}\n")
        for row in np.column_stack([x, v, m, h]):
            f.write(" ".join(repr(float(c)) for c in row) + "\n")


def leapfrog(model, x, v, m, h):
    """The hosts' integrator: kick-drift-kick, then an evaluation of the final state."""
    x, v = x.copy(), v.copy()
    a = model.evaluate(x, v, m, h)["a"]
    for _ in range(STEPS):
        v += 0.5 * DT * a
        x += DT * v
        a = model.evaluate(x, v, m, h)["a"]
        v += 0.5 * DT * a
    out = model.evaluate(x, v, m, h)
    return x, v, out["rho"], out["a"], (m[:, None] * v).sum(axis=0)


def parse(stdout, d):
    rows = [line.split() for line in stdout.splitlines()]
    table = np.array([[float(c) for c in r[2:]] for r in rows if r[0] == "particle"])
    assert [int(r[1]) for r in rows if r[0] == "particle"] == list(range(len(table)))
    (momentum,) = [np.array([float(c) for c in r[1:]]) for r in rows if r[0] == "momentum"]
    return table[:, :d], table[:, d:2 * d], table[:, 2 * d], table[:, 2 * d + 1:], momentum


@pytest.fixture(scope="module", params=MODELS)
def case(request, tmp_path_factory):
    """(name, directory with the emitted C and state files, Python reference result)."""
    name, _, variant = request.param.partition(":")
    model = load(example(name)) if not variant else loads(
        example(name).read_text() + f'\n[codegen]\npair_loop = "{variant}"\n',
        source=f"{name}.toml")
    tmp = tmp_path_factory.mktemp(request.param.replace(":", "-"))
    model.write_c(tmp)
    state = lattice_state(model.dimension)
    write_state(tmp / "state.txt", *state)
    x, v, m, h = (a.copy() for a in state)
    m[len(m) // 2] = -m[len(m) // 2]
    write_state(tmp / "bad.txt", x, v, m, h)
    return model.name, model.dimension, tmp, leapfrog(model, *state)


def build(name, d, tmp, compiler, lang, cc, sanitize):
    """The host executable; the model's object is compiled once per (C compiler, flags) and
    the executable once per (host, flags) in a process: the gcc, g++ and gfortran hosts
    link the same gcc object, and valgrind runs the plain host built for the comparison."""
    for tool in {compiler, cc}:
        if shutil.which(tool) is None:
            pytest.skip(f"{tool} is not installed")
    extra = SANITIZE if sanitize else ["-O2"]
    tag = f"{compiler}{'-san' if sanitize else ''}"
    exe = tmp / f"host-{tag}"
    if exe in _BUILT:
        return exe
    obj = tmp / f"{name}-{cc}{'-san' if sanitize else ''}.o"
    if obj not in _BUILT:
        subprocess.run([cc, "-std=c99", *WARN, *extra, "-c", str(tmp / f"{name}.c"), "-o", str(obj)],
                       check=True, capture_output=True)
        _BUILT.add(obj)
    if lang == "f90":
        select = [f"-DMODEL_DIM={d}", f'-DMODEL_EVALUATE="{name}_evaluate"',
                  f'-DMODEL_ERROR_STRING="{name}_error_string"', f"-J{tmp}"]
        src = EMBED / "host.F90"
    else:
        select = [f"-I{EMBED}", f"-I{tmp}", f"-DMODEL_NAME={name}", f"-DMODEL_UPPER={name.upper()}"]
        src = EMBED / f"host.{lang}"
    proc = subprocess.run([compiler, *STRICT[lang], *WARN, *extra, *select, str(src), str(obj),
                           "-o", str(exe), "-lm"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    _BUILT.add(exe)
    return exe


_BUILT: set = set()  # objects and executables already built (each case has its own folder)


def run_host(exe, tmp, state="state.txt", wrap=()):
    env = {**os.environ, "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0",
           "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1"}
    return subprocess.run([*wrap, str(exe), str(tmp / state), repr(DT), str(STEPS)],
                          capture_output=True, text=True, env=env, timeout=60)


def check_against_python(stdout, d, reference):
    got = parse(stdout, d)
    for name, g, r in zip(("x", "v", "rho", "a"), got, reference):
        r = np.asarray(r).reshape(g.shape)
        np.testing.assert_allclose(g, r, rtol=1e-12, atol=1e-12 * np.abs(r).max(), err_msg=name)
    scale = np.abs(reference[1]).max()  # momentum: conserved, near zero; compare absolutely
    np.testing.assert_allclose(got[4], reference[4], rtol=0, atol=1e-12 * scale * len(got[0]))


@pytest.mark.parametrize("sanitize", [False, True], ids=["plain", "sanitized"])
@pytest.mark.parametrize("compiler,lang,cc", HOSTS, ids=[h[0] for h in HOSTS])
def test_host_matches_python(case, compiler, lang, cc, sanitize):
    name, d, tmp, reference = case
    exe = build(name, d, tmp, compiler, lang, cc, sanitize)
    proc = run_host(exe, tmp)
    assert proc.returncode == 0, proc.stderr
    check_against_python(proc.stdout, d, reference)
    bad = run_host(exe, tmp, "bad.txt")
    assert bad.returncode != 0
    message = dict((label, text) for _, label, text in ERRORS)["ERR_BAD_MASS"]
    assert message in bad.stderr and f"particle {len(reference[2]) // 2}" in bad.stderr
    assert "runtime error" not in bad.stderr and "Sanitizer" not in bad.stderr


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed")
@pytest.mark.parametrize("compiler,lang,cc", [h for h in HOSTS if h[0] in ("gcc", "g++")],
                         ids=["gcc", "g++"])
def test_host_under_valgrind(case, compiler, lang, cc):
    name, d, tmp, reference = case
    exe = build(name, d, tmp, compiler, lang, cc, sanitize=False)
    proc = run_host(exe, tmp, wrap=["valgrind", "-q", "--error-exitcode=1", "--leak-check=full"])
    assert proc.returncode == 0, proc.stderr
    check_against_python(proc.stdout, d, reference)


def test_error_code_table_in_the_docs_is_complete():
    doc = (ROOT / "docs" / "embedding.md").read_text()
    for code, label, text in ERRORS:
        assert f"| {code} | `NAME_{label}` | {text} |" in doc, label
