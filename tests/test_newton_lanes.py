"""emit/newton_lanes.py: several particles' h solves in one loop of iterations (the
scalar build's option, scalar_newton.LANES) compute what the one-particle solve computes,
bit for bit, on states whose particles need different numbers of iterations, with a
particle left over, on 1 and 2 threads; the C they print is strict C99 (gcc and clang,
-Wshadow) and runs clean under ASan and UBSan."""

from __future__ import annotations

import shutil
import subprocess
from functools import cached_property

import numpy as np
import pytest
from conftest import example

from lagrange2c.api import Model, loads
from lagrange2c.emit import newton_lanes, scalar_newton
from lagrange2c.errors import EvaluationError

pytestmark = pytest.mark.xdist_group("newton_lanes")  # (one worker builds the models once)

ADAPTIVE = '[smoothing]\nmode = "adaptive"\neta = 1.3\ntolerance = 1e-8\n'


def periodic_adaptive(d: int) -> Model:
    """The example polytrope of d dimensions with adaptive h, in a periodic unit box."""
    text = example(f"polytrope_{d}d").read_text()
    assert '[smoothing]\nmode = "fixed"\n' in text and "[box]" not in text
    text = text.replace('[smoothing]\nmode = "fixed"\n', ADAPTIVE)
    return loads(text + f"\n[box]\nsize = {[1.0] * d}\nperiodic = true\n", source=f"polytrope_{d}d.toml")


class WithLanes(Model):
    """``base``'s equations emitted with ``lanes`` lanes (emitted here, not read from the
    model cache, whose key does not hold LANES)."""

    def __init__(self, base: Model, lanes: int):
        super().__init__(base.spec, base.build_options)
        self.base, self.lanes = base, lanes

    @cached_property
    def equations(self):
        return self.base.equations

    @cached_property
    def source(self):
        with pytest.MonkeyPatch.context() as patch:
            patch.setattr(scalar_newton, "LANES", self.lanes)
            return Model.source.func(self)


@pytest.fixture(scope="module")
def models():
    """{d: the one-particle build} of 1D and 2D."""
    return {d: periodic_adaptive(d) for d in (1, 2)}


def state(d: int, side: int, seed: int):
    """A jittered periodic lattice of side**d particles (odd), random velocities."""
    rng = np.random.default_rng(seed)
    grid = np.stack(np.meshgrid(*[np.arange(side)] * d, indexing="ij"), axis=-1).reshape(-1, d)
    x = (grid + 0.5 + rng.uniform(-0.3, 0.3, grid.shape)) / side
    n = len(x)
    v = rng.normal(0, 0.1, (n, d))
    m = np.full(n, 1.0 / n) * rng.uniform(0.9, 1.1, n)
    return x, v, m, np.full(n, 1.3 / side), rng


def starts(one, x, v, m, h, rng):
    """h near the root (each particle 2 or 3 iterations, from its own distance to it),
    three times too large (more candidates than the kept arrays hold: scanned again),
    a third of it (the reach grows: scanned again)."""
    root = one.evaluate(x, v, m, h)["h"]
    return {"near": root * (1 + 1e-3 * rng.uniform(-1, 1, len(m))), "3x": 3.0 * root, "1/3": root / 3.0}


def compare(lanes, one, d, side, seed=3):
    x, v, m, h, rng = state(d, side, seed)
    for label, start in starts(one, x, v, m, h, rng).items():
        for threads in (1, 2):
            a = lanes.evaluate(x, v, m, start, threads=threads)
            b = one.evaluate(x, v, m, start, threads=threads)
            for key in b:
                np.testing.assert_array_equal(a[key], b[key], err_msg=f"{label}, {threads} threads: {key}")


@pytest.mark.parametrize("d,lanes,side", [(1, 2, 301), (1, 3, 301), (2, 2, 25)])
def test_the_h_solves_in_lanes_are_bit_for_bit_the_solves_one_particle_at_a_time(models, d, lanes, side):
    """301 particles in 1D (lanes of 2: one left over; of 3: 301 = 3 * 100 + 1), 25^2 in
    2D; every output equal bit for bit, from each start, on 1 and 2 threads."""
    one = models[d]
    with_lanes = WithLanes(one, lanes)
    text, plain = with_lanes.source.source, one.source.source
    assert f"converged_l{lanes - 1}" in text and "converged_l0" not in plain
    compare(with_lanes.compiled, one.compiled, d, side)


def test_lanes_that_stop_when_the_first_has_converged_fail_the_comparison(models, monkeypatch):
    """Negative control: the shared loop ended when any lane has converged (not all)
    leaves the others' last iterations out: the comparison above fails (or the solve
    reports unconverged particles)."""
    monkeypatch.setattr(newton_lanes, "all_converged", lambda flags: " || ".join(flags))
    broken = WithLanes(models[1], 2)
    assert "!(converged_l0 || converged_l1)" in broken.source.source
    with pytest.raises((AssertionError, EvaluationError)):  # (here: particles left unconverged)
        compare(broken.compiled, models[1].compiled, 1, 301)


def lanes_and_one(models, tmp_path):
    """{"lanes", "one"}: (folder, C file) of the 1D model with 2 lanes and without."""
    out = {}
    for tag, model in (("lanes", WithLanes(models[1], 2)), ("one", models[1])):
        model.write_c(tmp_path / tag)
        out[tag] = tmp_path / tag, tmp_path / tag / "polytrope_1d.c"
    return out


def test_the_c_of_the_lanes_is_strict_c99_under_gcc_and_clang(models, tmp_path):
    """-std=c99 -Wall -Wextra -Wshadow -Werror -pedantic (each lane's locals are its own
    names; the iteration's block-local ones, declared in each lane's block, shadow none)."""
    folder, c = lanes_and_one(models, tmp_path)["lanes"]
    for cc in ("gcc", "clang"):
        if shutil.which(cc) is None:
            pytest.skip(f"needs {cc}")
        strict = [cc, "-std=c99", "-Wall", "-Wextra", "-Wshadow", "-Werror", "-pedantic", "-O2"]
        subprocess.run([*strict, "-c", str(c), "-o", str(folder / f"{cc}.o")], check=True, timeout=300)


@pytest.mark.slow
def test_the_lanes_run_clean_under_asan_and_ubsan_and_print_what_one_particle_at_a_time_prints(
    models, tmp_path
):
    """A C host of NAME_evaluate (301 particles, from h 3x too large, then twice from h
    near the root) under -fsanitize=address,undefined: its outputs, printed exactly
    (%a), are those of the one-particle build's host."""
    if shutil.which("gcc") is None:
        pytest.skip("needs gcc")
    out = {}
    for tag, (folder, c) in lanes_and_one(models, tmp_path).items():
        (folder / "host.c").write_text(HOST)
        exe = folder / "host"
        sanitize = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-g", "-O1"]
        subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", *sanitize, f"-I{folder}",
                        str(folder / "host.c"), str(c), "-o", str(exe), "-lm"], check=True, timeout=300)
        proc = subprocess.run([str(exe)], capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0 and "runtime error" not in proc.stderr, proc.stderr[-3000:]
        out[tag] = proc.stdout
    members = {line.split()[0] for line in out["one"].splitlines()}
    assert "h" in members and out["one"].count("\n") == 3 * 301 * len(members)
    assert out["lanes"] == out["one"]


#: A host of polytrope_1d_evaluate: 301 particles of a jittered lattice, h 3x the
#: converged one's scale, three evaluations from it; every member printed exactly
HOST = r"""
#include "polytrope_1d.h"
#include <stdio.h>
#include <stdlib.h>

int main(void)
{
    const size_t n = 301;
    polytrope_1d_particles p;
    p.n = n;
#define ALLOCATE(f) p.f = calloc(n, sizeof(double));
    POLYTROPE_1D_ARRAYS(ALLOCATE)
    double *x = (double *)p.x, *vx = (double *)p.vx, *m = (double *)p.m; /* (inputs: const) */
    unsigned long s = 12345;
    for (size_t i = 0; i < n; ++i) {
        s = s * 6364136223846793005UL + 1442695040888963407UL;
        const double u = (double)(s >> 11) / 9007199254740992.0;
        x[i] = (i + 0.5 + 0.6 * (u - 0.5)) / n;
        vx[i] = 0.1 * (u - 0.5);
        m[i] = (1.0 + 0.1 * (u - 0.5)) / n;
        p.h[i] = 3.9 / n;
    }
    polytrope_1d_options opt = { 1, NULL, 0.0, 0 };
    size_t bad = 0;
    for (int round = 0; round < 3; ++round) {
        if (round) for (size_t i = 0; i < n; ++i) p.h[i] *= 1.0 + 1e-3 * ((double)(i % 7) - 3.0);
        const int code = polytrope_1d_evaluate(&p, &opt, &bad);
        if (code != POLYTROPE_1D_OK) return 1;
#define PRINT(f) printf(#f " %zu %a\n", i, p.f[i]);
        for (size_t i = 0; i < n; ++i) {
            POLYTROPE_1D_ARRAYS(PRINT)
        }
    }
#define RELEASE(f) free((void *)p.f);
    POLYTROPE_1D_ARRAYS(RELEASE)
    return 0;
}
"""
