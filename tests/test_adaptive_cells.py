"""Adaptive h searches the cells about a particle's position (l2c_cell_range_at), not a
span of whole cells either side of its own cell: the range holds every cell the kernel
reaches (an interval computed here in NumPy is the oracle), lies within the old one,
and is narrower where the radius is a little above a whole number of cells; the
evaluations it serves still find every pair (brute-force host lists).  And the vector
build's h solve keeps the first iteration's candidates for the later ones
(emit/vector_newton.py): against the scalar build, which scans in every iteration."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from lagrange2c.api import loads
from lagrange2c.verify.golden import ROOT

HARNESS = r"""
#include "l2c_runtime.h"
#include <stdio.h>

/* stdin: d n periodic[d] box_size[d] radius_factor, then n lines of d positions and h.
 * stdout, per particle in cell order: its position, radius, and both ranges. */
int main(void)
{
    int d, periodic[3] = { 0, 0, 0 };
    size_t n;
    double size[3] = { 0.0, 0.0, 0.0 }, factor;
    if (scanf("%d %zu", &d, &n) != 2) return 1;
    for (int a = 0; a < d; ++a) if (scanf("%d", &periodic[a]) != 1) return 1;
    for (int a = 0; a < d; ++a) if (scanf("%lf", &size[a]) != 1) return 1;
    if (scanf("%lf", &factor) != 1) return 1;
    double *pos[3], *h = malloc(n * sizeof(double));
    for (int a = 0; a < d; ++a) pos[a] = malloc(n * sizeof(double));
    double h_max = 0.0, h_sum = 0.0;
    for (size_t i = 0; i < n; ++i) {
        for (int a = 0; a < d; ++a) if (scanf("%lf", &pos[a][i]) != 1) return 1;
        if (scanf("%lf", &h[i]) != 1) return 1;
        h_max = h[i] > h_max ? h[i] : h_max;
        h_sum += h[i];
    }
    l2c_geometry g = { d, { periodic[0], periodic[1], periodic[2] }, { 0.0, 0.0, 0.0 },
                       { size[0], size[1], size[2] }, 2.0, 2, 1, 1 };
    l2c_slot slot[8];
    memset(slot, 0, sizeof slot);
    l2c_pool pool = { slot, 8, 0 };
    l2c_cells c;
    memset(&c, 0, sizeof c);
    if (l2c_cells_for(&g, &c, (const double *const *)pos, n, h_max, h_sum, &pool) != L2C_OK) return 2;
    for (int a = 0; a < d; ++a) printf("%.17g %.17g %ld\n", c.lo[a], c.width[a], c.n[a]);
    for (size_t k = 0; k < n; ++k) {
        const size_t i = c.index[k];
        double p[3];
        long first[3], last[3], first_at[3], last_at[3];
        for (int a = 0; a < d; ++a) p[a] = pos[a][i];
        const double radius = factor * 2.0 * h[i];
        l2c_cell_range(&g, &c, k, radius, first, last);
        l2c_cell_range_at(&g, &c, k, p, radius, first_at, last_at);
        for (int a = 0; a < d; ++a)
            printf("%.17g %.17g %ld %ld %ld %ld\n", p[a], radius, first[a], last[a], first_at[a], last_at[a]);
    }
    l2c_release(slot, 8);
    for (int a = 0; a < d; ++a) free(pos[a]);
    free(h);
    return 0;
}
"""


@pytest.fixture(scope="module")
def harness(tmp_path_factory) -> Path:
    if shutil.which("gcc") is None:
        pytest.skip("needs gcc")
    out = tmp_path_factory.mktemp("cells")
    (out / "harness.c").write_text(HARNESS)
    exe = out / "harness"
    flags = ["-std=c99", "-O1", "-Wall", "-Wextra", "-Wshadow", "-Werror", "-pedantic"]
    subprocess.run(["gcc", *flags, "-I", str(ROOT / "generated"), "harness.c", "-o", str(exe), "-lm"],
                   cwd=out, check=True, capture_output=True, timeout=120)
    return exe


def ranges(exe: Path, x: np.ndarray, h: np.ndarray, periodic: bool, factor: float = 1.0):
    """(lo, width, cells) per axis and, per particle and axis, (position, radius,
    first, last of l2c_cell_range, first, last of l2c_cell_range_at)."""
    n, d = x.shape
    head = f"{d} {n} {' '.join(['1' if periodic else '0'] * d)} {' '.join(['1.0'] * d)} {factor!r}\n"
    body = "\n".join(" ".join(repr(float(v)) for v in (*row, hi)) for row, hi in zip(x, h))
    proc = subprocess.run([str(exe)], input=head + body + "\n", capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    grid = np.array([line.split() for line in lines[:d]], dtype=float)
    per = np.array([line.split() for line in lines[d:]], dtype=float).reshape(n, d, 6)
    return grid, per


def needed(grid: np.ndarray, per: np.ndarray, periodic: bool) -> tuple[np.ndarray, np.ndarray]:
    """The oracle: the cells (unwrapped where periodic) that the interval position +-
    radius overlaps, per particle and axis."""
    lo, width, cells = grid[:, 0], grid[:, 1], grid[:, 2]
    u_lo = np.floor((per[..., 0] - per[..., 1] - lo) / width)
    u_hi = np.floor((per[..., 0] + per[..., 1] - lo) / width)
    if not periodic:
        u_lo, u_hi = np.maximum(u_lo, 0), np.minimum(u_hi, cells - 1)
    return u_lo, u_hi


def lattice(side: int, d: int, jitter: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    grid = np.stack(np.meshgrid(*[np.arange(side)] * d, indexing="ij"), axis=-1).reshape(-1, d)
    x = (grid + 0.5 + rng.uniform(-jitter, jitter, grid.shape)) / side
    h = 1.3 / side * (1.0 + 0.05 * rng.uniform(-1, 1, len(x)))  # h within 5 % of the mean
    return x, h


@pytest.mark.parametrize("periodic", [False, True])
def test_the_range_about_the_position_holds_every_cell_the_kernel_reaches_and_no_more_than_before(
        harness, periodic):
    x, h = lattice(9, 3, 0.2, seed=1)
    grid, per = ranges(harness, x, h, periodic)
    u_lo, u_hi = needed(grid, per, periodic)
    first, last, first_at, last_at = (per[..., k] for k in range(2, 6))
    assert (first_at <= u_lo).all() and (last_at >= u_hi).all()  # every cell it needs
    assert (first_at >= first).all() and (last_at <= last).all()  # within the old span
    # h above the mean: the old span visits a layer more on each side; the new one not
    # (the control: the old range fails the oracle's "no more" where the new one holds)
    fewer = np.prod(last - first + 1, axis=1) > np.prod(last_at - first_at + 1, axis=1)
    assert fewer.mean() > 0.3
    assert (first_at == u_lo).all() and (last_at == u_hi).all()
    assert not ((first == u_lo).all() and (last == u_hi).all())


def test_positions_on_cell_bounds_keep_the_cells_on_both_sides(harness):
    """A lattice whose particles sit exactly on cell faces (the cells are 1/8 wide with
    h = 1/8, and the mean h's half reach is a lattice spacing): the rounding of the
    position's offset within its cell may not drop a cell within reach."""
    side = 8
    grid = np.stack(np.meshgrid(*[np.arange(side)] * 3, indexing="ij"), axis=-1).reshape(-1, 3)
    x = grid / side
    h = np.full(len(x), 1.0 / side)
    grid_c, per = ranges(harness, x, h, True, factor=1.0 + 1e-15)
    u_lo, u_hi = needed(grid_c, per, True)
    assert (per[..., 2 + 2] <= u_lo).all() and (per[..., 2 + 3] >= u_hi).all()


PERIODIC_ADAPTIVE_3D = """
name = "periodic_adaptive_3d"
dimension = 3
[lagrangian]
density = "rho*v2/2 - rho*u"
[lagrangian.definitions]
u = "rho**(2/3)/(2/3)"
[kernel]
name = "wendland_c4"
[smoothing]
mode = "adaptive"
eta = 1.3
tolerance = 1e-14
[box]
size = [1.0, 1.0, 1.0]
periodic = true
"""


def test_a_periodic_adaptive_evaluation_finds_every_pair_that_all_pairs_candidates_find():
    model = loads(PERIODIC_ADAPTIVE_3D).compiled
    x, h = lattice(8, 3, 0.2, seed=4)
    n = len(x)
    rng = np.random.default_rng(4)
    v = rng.normal(0, 0.1, (n, 3))
    m = np.full(n, 1.0 / n) * (1.0 + 0.05 * rng.uniform(-1, 1, n))
    cells = model.evaluate(x, v, m, h)
    everyone = (np.arange(n + 1) * n, np.tile(np.arange(n), n))
    host = model.evaluate(x, v, m, h, neighbours=everyone)
    for key in ("rho", "a", "h", "drho_dt"):
        assert np.abs(host[key] - cells[key]).max() <= 1e-12 * np.abs(cells[key]).max(), key


def near_converged(seed: int = 6):
    """A 3D periodic state whose h is the converged one moved by ~1e-3, as after a
    step's drift: each particle's iterations stay within the scan's margin, so all
    but the first reuse the candidates it kept."""
    x, h = lattice(8, 3, 0.2, seed=seed)
    n = len(x)
    rng = np.random.default_rng(seed)
    v = rng.normal(0, 0.1, (n, 3))
    m = np.full(n, 1.0 / n) * (1.0 + 0.05 * rng.uniform(-1, 1, n))
    return x, v, m, h, rng


def kept_against_scalar(vector_model, scalar_model) -> float:
    x, v, m, h, rng = near_converged()
    h = scalar_model.evaluate(x, v, m, h, h_tolerance=1e-14)["h"] * (1.0 + 1e-3 * rng.uniform(-1, 1, len(m)))
    got = vector_model.evaluate(x, v, m, h, h_tolerance=1e-14)
    ref = scalar_model.evaluate(x, v, m, h, h_tolerance=1e-14)
    return max(float(np.abs(got[k] - ref[k]).max() / np.abs(ref[k]).max()) for k in ("h", "rho", "a", "drho_dt"))


def builds(vector: bool):
    import dataclasses

    from lagrange2c.api import Model
    from lagrange2c.front.spec import loads_spec

    return Model(dataclasses.replace(loads_spec(PERIODIC_ADAPTIVE_3D), vector=vector))


def test_the_newton_iterations_over_kept_candidates_compute_what_the_scalar_build_computes():
    """The vector build keeps each particle's candidates from its first iteration in
    its vector buffer (emit/vector_newton.py); the scalar build keeps them in arrays of
    their own (emit/scalar_newton.py: bit for bit a scan in every iteration, see the
    test after the next): with h driven to 1e-14 both agree to round-off (the control
    below: a vector scan narrower than the reach fails the same comparison)."""
    vec, sca = builds(True), builds(False)
    assert "kept && radius_i <= scan_radius" in vec.source.source
    assert "nkept" not in vec.source.source and "nkept" in sca.source.source
    assert kept_against_scalar(vec.compiled, sca.compiled) <= 1e-13


@pytest.mark.slow
def test_kept_candidates_scanned_narrower_than_the_reach_fail_the_comparison(tmp_path, monkeypatch):
    """Negative control of the test above: MARGIN 0.9 (built into a cache of its own,
    so that no other build reads it) loses the pairs between 0.9 and 1 reach."""
    from lagrange2c.emit import vector_newton

    monkeypatch.setenv("LAGRANGE2C_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(vector_newton, "MARGIN", "0.9")
    narrow = builds(True)
    assert "0.9 * radius_i" in narrow.source.source
    assert kept_against_scalar(narrow.compiled, builds(False).compiled) > 1e-9  # (10^4 x the bound)


def test_the_scalar_h_solve_over_kept_candidates_is_bit_for_bit_the_one_that_scans_every_iteration(
    tmp_path, monkeypatch
):
    """emit/scalar_newton.py keeps the candidates of an iteration's scan (to 1.02 of the
    reach) with the separations the scan computed, in its order: every later iteration
    within that reach adds the same pairs in the same order as a scan would.  Against
    the build without it (scalar_newton.cached disabled, built into a cache of its own),
    every output is equal bit for bit, from h near the root, from h three times too large
    (more candidates than the arrays hold: scanned again until the reach has shrunk) and
    from h three times too small (a growing reach: scanned again)."""
    import dataclasses

    from lagrange2c.api import Model
    from lagrange2c.emit import scalar_newton
    from lagrange2c.front.spec import loads_spec

    spec = loads_spec(PERIODIC_ADAPTIVE_3D.replace("dimension = 3", "dimension = 2")
                      .replace("[1.0, 1.0, 1.0]", "[1.0, 1.0]").replace('"periodic_adaptive_3d"', '"periodic_adaptive_2d"'))
    kept = Model(dataclasses.replace(spec, vector=False)).compiled
    monkeypatch.setenv("LAGRANGE2C_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(scalar_newton, "cached", lambda it, g: None)
    scanned = Model(dataclasses.replace(spec, vector=False))
    assert "nkept" not in scanned.source.source
    scanned = scanned.compiled
    rng = np.random.default_rng(5)
    n = 900
    x = rng.uniform(0, 1, (n, 2))
    v = rng.normal(0, 0.1, (n, 2))
    m = np.full(n, 1.0 / n) * rng.uniform(0.9, 1.1, n)
    h = kept.evaluate(x, v, m, np.full(n, 0.04))["h"]
    for start in (h * (1 + 1e-3 * rng.uniform(-1, 1, n)), 3.0 * h, h / 3.0):
        a = kept.evaluate(x, v, m, start, threads=2)
        b = scanned.evaluate(x, v, m, start, threads=2)
        for k in a:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
