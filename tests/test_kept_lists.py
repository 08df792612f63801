"""The force pass over the candidates the density pass kept (emit/kept.py) computes what
its scan computes, bit for bit.

A fixed-h 3D vector build's density pass keeps, per particle, the candidates within
the force pass's cutoff; the force pass loops over those lists instead of scanning the
rows of cells again, in chunks split where the scan would have emptied its buffer.
The oracle is the same C built with ``NAME_KEPT_PER=0``: no list fits, every particle's
force candidates are scanned as before (the path of main's C; compare_emitted.py checks
that one against main's emitted C).  A bound of 40 entries a particle puts most
particles of a state with ~330 candidates within reach over it (the fallback) and
gives those that fit several chunks each.  Negative controls: a density pass whose
lists keep a smaller reach changes the forces (the lists are what the force pass
reads), and so, at round-off, do chunks split 8 candidates early (the chunks are what
makes it bit-identical).  All builds -O3 (the chunks matter only where the sums are
vectorised).
"""

from __future__ import annotations

import numpy as np
import pytest

from lagrange2c.api import loads
from lagrange2c.run.jit import BuildOptions, build
from lagrange2c.run.runtime import CompiledModel, particle_state
from lagrange2c.verify.check import random_state
from lagrange2c.verify.golden import ROOT

SPEC = (ROOT / "examples" / "polytrope_3d.toml").read_text()
PER = "POLYTROPE_3D_KEPT_PER"
#: the density pass's force mask, as emitted, and one that keeps half the reach
MASK = "scan_kf[ks] = !((j == i) | (r2 >= reach_ij * reach_ij));"
SHORT = "scan_kf[ks] = !((j == i) | (r2 >= 0.25 * reach_ij * reach_ij));"
#: where l2c_keep_block starts a chunk (the force scan's flush), and 8 candidates early
SPLIT = "if (s->pos - s->head - 1 > chunk - block) {"
EARLY = "if (s->pos - s->head - 1 > chunk - block - 8) {"


def compiled(
    tag: str, per: int | None = None, sabotage: tuple[str, str, str] | None = None, spec: str = SPEC
) -> CompiledModel:
    """The golden spec's C (-D NAME_KEPT_PER=per), with ``sabotage`` = (file, text, by)."""
    em = loads(spec, source="examples/polytrope_3d.toml").emitted
    files = dict(em.files)
    if sabotage:
        name = next(f for f in files if f.startswith(sabotage[0]))
        assert files[name].count(sabotage[1]) == 1
        files[name] = files[name].replace(sabotage[1], sabotage[2])
    flags = (f"-D{PER}={per}",) if per is not None else ()
    lib = build(f"polytrope_3d_kept_{tag}", files, em.cdef, BuildOptions(extra_flags=flags), main=em.main)
    return CompiledModel(em.interface, lib)


@pytest.fixture(scope="module")
def builds() -> dict[str, CompiledModel]:
    return {
        "kept": compiled("default"),
        "scanned": compiled("scanned", per=0),
        "bounded": compiled("bounded", per=40),
        "sabotaged": compiled("sabotaged", sabotage=("polytrope_3d.c", MASK, SHORT)),
        "split early": compiled("split_early", sabotage=("l2c_runtime", SPLIT, EARLY)),
    }


def lattice(side: int, h_over_dx: float, seed: int = 0) -> dict:
    """A jittered lattice in the unit cube, shuffled, every h the same (uniform h: the
    force cells of every particle are its density cells, so every particle keeps)."""
    rng = np.random.default_rng(seed)
    dx = 1.0 / side
    grid = np.stack(np.meshgrid(*[np.arange(side)] * 3, indexing="ij"), -1).reshape(-1, 3)
    x = (grid + 0.5 + rng.uniform(-0.2, 0.2, grid.shape)) * dx
    n = len(x)
    order = rng.permutation(n)
    v = rng.normal(size=(n, 3))
    m = dx**3 * rng.uniform(0.9, 1.1, n)
    return dict(x=x[order], v=v, m=m, h=np.full(n, h_over_dx * dx), fields={})


def columns(model: CompiledModel, st: dict) -> dict:
    return particle_state(model.equations, st["x"], st["v"], st["m"], st["h"], st["fields"] or None)


STATES = {
    "uniform h": lambda: lattice(14, 1.3),
    "h varying": lambda: random_state(loads(SPEC).spec, 2500, seed=4),  # (its own cells' ranges differ)
}


def same(a: dict, b: dict) -> bool:
    return all(np.array_equal(a[k], b[k]) for k in b)


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("state", sorted(STATES))
def test_the_force_pass_over_kept_lists_equals_its_scan_bit_for_bit(builds, state, threads):
    cols = columns(builds["kept"], STATES[state]())
    kept = builds["kept"].evaluate_columns(cols, threads=threads)
    scanned = builds["scanned"].evaluate_columns(cols, threads=threads)
    assert same(kept, scanned)
    again = builds["kept"].evaluate_columns(cols, threads=threads)  # (the workspace's lists reused)
    assert same(again, scanned)


@pytest.mark.parametrize("threads", [1, 2])
def test_lists_over_the_bound_fall_back_to_the_scan_and_long_lists_keep_their_chunks(builds, threads):
    cols = columns(builds["kept"], lattice(12, 2.3))  # (~330 candidates within reach: 3 chunks)
    scanned = builds["scanned"].evaluate_columns(cols, threads=threads)
    assert same(builds["bounded"].evaluate_columns(cols, threads=threads), scanned)
    assert same(builds["kept"].evaluate_columns(cols, threads=threads), scanned)


def test_the_paths_without_lists_are_unchanged(builds):
    """Host lists and the stages one at a time keep no lists (the force pass scans)."""
    st = STATES["h varying"]()
    cols = columns(builds["kept"], st)
    n = len(st["m"])
    lists = np.arange(n + 1, dtype=np.uintp) * n, np.tile(np.arange(n, dtype=np.uintp), n)
    density = builds["scanned"].evaluate_columns(cols, stage="density")
    got = builds["kept"].evaluate_columns(cols, stage="density")
    assert all(np.array_equal(got[k], density[k]) for k in ("rho", "drho_dt"))
    for kwargs in (dict(neighbours=lists), dict(stage="forces", outputs=density)):
        got = builds["kept"].evaluate_columns(cols, threads=2, **kwargs)
        assert same(got, builds["scanned"].evaluate_columns(cols, threads=2, **kwargs))


@pytest.mark.parametrize("state", sorted(STATES))
def test_a_density_pass_keeping_a_shorter_reach_changes_the_forces(builds, state):
    """Negative control: the force pass reads the lists (what they hold changes its sums)."""
    cols = columns(builds["kept"], STATES[state]())
    scanned = builds["scanned"].evaluate_columns(cols, threads=1)
    wrong = builds["sabotaged"].evaluate_columns(cols, threads=1)
    assert all(np.array_equal(wrong[k], scanned[k]) for k in ("rho", "drho_dt"))  # (its own sums)
    assert not np.array_equal(wrong["ax"], scanned["ax"])


def test_chunks_split_elsewhere_than_the_scan_empties_its_buffer_change_the_forces(builds):
    """Negative control of the chunks: the same lists split 8 candidates early sum the
    same pairs in other vector loops (round-off), so the bit-identity above needs them."""
    cols = columns(builds["kept"], lattice(12, 2.3))
    scanned = builds["scanned"].evaluate_columns(cols, threads=1)
    early = builds["split early"].evaluate_columns(cols, threads=1)
    assert not np.array_equal(early["ax"], scanned["ax"])
    assert np.max(np.abs(early["ax"] - scanned["ax"])) < 1e-12 * np.max(np.abs(scanned["ax"]))


def force_pass(text: str) -> str:
    start = text.index("static double polytrope_3d_force_pass(")
    return text[start : text.index("\n}\n", start)]


def scans_unconditionally(text: str) -> bool:
    """Whether the force pass's cell-list branch runs the reach test for every particle:
    not behind the kept lists' test (its else branch only)."""
    body = force_pass(text)
    cells = body[body.index("} else {", body.index("if (ctx->nb)")) :]  # (the cell list's branch)
    kept = cells.find("if (ctx->kept.on && ctx->kept.n[i] != L2C_KEPT_NONE)")
    reach = cells.find("r2 >= reach_ij * reach_ij")
    if kept < 0:
        return reach >= 0
    listed = cells[kept : cells.index("} else {", kept)]
    return "r2 >=" in listed or reach < kept


def test_the_emitted_force_pass_scans_only_for_particles_without_a_list():
    text = (ROOT / "generated" / "polytrope_3d" / "polytrope_3d.c").read_text()
    assert not scans_unconditionally(text)
    density = text[text.index("static double polytrope_3d_density_pass(") :]
    assert MASK in density[: density.index("\n}\n")]  # (the force cutoff, in the density scan)


def test_the_old_shape_and_a_periodic_build_scan_for_every_particle():
    """Negative control of the check above: main's shape (the periodic build keeps it)."""
    periodic = loads(SPEC + "\n[box]\nsize = [1.0, 1.0, 1.0]\nperiodic = true\n")
    text = periodic.source.source
    assert scans_unconditionally(text)
    assert "ctx->kept" not in text and "l2c_keep_begin" not in text
