"""The float32 cell tiles over kept lists (emit/kept.py, "tiles"; session 17): one scan for both pair passes.

In a mixed 3D build the density tile's scan keeps, per particle, the tile indices within
the union of its cutoff and the force pass's (i itself first); both passes' pair loops
run over that list, each pair weighed by the pass's own cutoff, and the force tile
scans no more.  The pairs are the scan's (each pass's own float32 cutoff on the same
r2), summed in another order: the results equal the scan's to float32 round-off, not
bit for bit.  The oracle is the same C built with ``NAME_KEPT_PER=0`` (no list fits:
every particle scanned, the path of main's C, bit for bit: checked here against the C
with the kept lists cut out).  A bound of 40 entries a particle puts part of the
particles over it: each of those gets its scan's density sums bit for bit, each other
its list's.  Negative controls: a union that leaves out the force cutoff changes the
forces on a state whose h varies (the force pass reads the lists), and the build with
no lists differs from the default one (the lists are read at all).
"""

from __future__ import annotations

import numpy as np
import pytest
import test_kept_lists as kept_lists
from test_kept_lists import columns, lattice

from lagrange2c.api import loads
from lagrange2c.run.runtime import CompiledModel
from lagrange2c.verify.check import random_state
from lagrange2c.verify.golden import ROOT

SPEC = (ROOT / "examples" / "polytrope_3d.toml").read_text() + '\n[codegen]\nprecision = "mixed"\n'
DOUBLE = (ROOT / "examples" / "polytrope_3d.toml").read_text()
PER = "POLYTROPE_3D_KEPT_PER"
#: the force cutoff's part of the density tile's union, as emitted, and one left out (all out)
UNION = "((r2 >= tile_open * (float)(reach_ij * reach_ij)))"
ALONE = "((r2 >= 0.0F))"
#: two evaluations of one state by the float32 paths (each within 7e-7 of double,
#: docs/precision.md) differ by float32 round-off: far below the bound of 1e-5
ROUND_OFF = 2e-6
#: docs/precision.md: every output of a mixed build within this of the double build
BOUND = 1e-5
#: the tests of the five builds (~40 s unloaded; the default run covers the lists through
#: tests/test_precision.py, whose mixed builds keep them: the bound, subsets, threads)
SLOW = pytest.mark.slow


def compiled(tag: str, per: int | None = None, swap: tuple[str, str] | None = None) -> CompiledModel:
    """test_kept_lists' builds, of the mixed spec (``swap``: a text of its C replaced)."""
    return kept_lists.compiled(f"tile_{tag}", per, ("polytrope_3d.c", *swap) if swap else None, SPEC)


#: the mixed builds: their -D NAME_KEPT_PER or swapped text (test_kept_lists.compiled)
BUILDS: dict[str, dict] = {
    "kept": {},
    "scanned": {"per": 0},
    "bounded": {"per": 40},
    "no union": {"swap": (UNION, ALONE)},
}


@pytest.fixture(scope="module")
def builds() -> dict[str, CompiledModel]:
    out = {name: compiled(name.replace(" ", "_"), **how) for name, how in BUILDS.items()}
    out["double"] = kept_lists.compiled("default")  # (test_kept_lists' own: the JIT's cache holds it)
    return out


STATES = {
    "uniform h": lambda: lattice(14, 1.3),
    "h varying": lambda: random_state(loads(DOUBLE).spec, 2500, seed=4),
}


def norm_error(got: dict, ref: dict) -> float:
    return max(float(np.max(np.abs(got[k] - ref[k]))) / float(np.max(np.abs(ref[k]))) for k in ref)


@SLOW
@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("state", sorted(STATES))
def test_the_tiles_over_kept_lists_equal_their_scan_to_float32_round_off(builds, state, threads):
    cols = columns(builds["kept"], STATES[state]())
    kept = builds["kept"].evaluate_columns(cols, threads=threads)
    scanned = builds["scanned"].evaluate_columns(cols, threads=threads)
    assert 0.0 < norm_error(kept, scanned) <= ROUND_OFF  # (> 0: the lists are read)
    double = builds["double"].evaluate_columns(cols, threads=threads)
    assert norm_error(kept, double) <= BOUND and norm_error(scanned, double) <= BOUND
    again = builds["kept"].evaluate_columns(cols, threads=threads)  # (the workspace's lists reused)
    assert all(np.array_equal(again[k], kept[k]) for k in kept)
    if threads == 2:  # (a particle's list does not depend on the thread that made it)
        one = builds["kept"].evaluate_columns(cols, threads=1)
        assert all(np.array_equal(one[k], kept[k]) for k in kept)


@SLOW
def test_the_build_with_no_lists_is_the_path_of_before_bit_for_bit(builds):
    """NAME_KEPT_PER=0 against the C with the kept lists cut out (the allocation's
    condition made false: ctx.kept.on stays 0), the tiles' scan alone."""
    em = loads(SPEC, source="examples/polytrope_3d.toml").emitted
    text = em.files["polytrope_3d.c"]
    cond = "&& p->n < L2C_KEPT_NONE) {"
    assert text.count(cond) == 1
    off = compiled("off", swap=(cond, "&& p->n < L2C_KEPT_NONE && 0) {"))
    cols = columns(builds["kept"], STATES["h varying"]())
    got = builds["scanned"].evaluate_columns(cols, threads=1)
    ref = off.evaluate_columns(cols, threads=1)
    assert all(np.array_equal(got[k], ref[k]) for k in ref)


@SLOW
@pytest.mark.parametrize("threads", [1, 2])
def test_particles_whose_lists_do_not_fit_are_scanned_and_the_others_read_their_lists(builds, threads):
    cols = columns(builds["kept"], lattice(12, 1.6))  # (~140 candidates within reach: over 40)
    bounded = builds["bounded"].evaluate_columns(cols, threads=threads)
    kept = builds["kept"].evaluate_columns(cols, threads=threads)
    scanned = builds["scanned"].evaluate_columns(cols, threads=threads)
    as_scan = bounded["rho"] == scanned["rho"]
    as_list = bounded["rho"] == kept["rho"]
    assert np.all(as_scan | as_list)  # (each particle's density: its scan's or its list's, bit for bit)
    assert np.any(as_scan & ~as_list) and np.any(as_list & ~as_scan)  # (both paths taken)
    assert norm_error(bounded, scanned) <= ROUND_OFF


@SLOW
def test_the_paths_without_lists_are_unchanged(builds):
    """The stages one at a time keep no lists (both tiles scan), bit for bit."""
    cols = columns(builds["kept"], STATES["h varying"]())
    density = builds["scanned"].evaluate_columns(cols, stage="density")
    got = builds["kept"].evaluate_columns(cols, stage="density")
    assert all(np.array_equal(got[k], density[k]) for k in ("rho", "drho_dt"))
    forces = builds["scanned"].evaluate_columns(cols, threads=2, stage="forces", outputs=density)
    got = builds["kept"].evaluate_columns(cols, threads=2, stage="forces", outputs=density)
    assert all(np.array_equal(got[k], forces[k]) for k in forces)


@SLOW
def test_a_union_without_the_force_cutoff_changes_the_forces_where_h_varies(builds):
    """Negative control: the force pass reads the lists; kept to the density's cutoff
    alone, they miss the pairs within reach of h_j > h_i."""
    cols = columns(builds["kept"], STATES["h varying"]())
    scanned = builds["scanned"].evaluate_columns(cols, threads=1)
    wrong = builds["no union"].evaluate_columns(cols, threads=1)
    assert norm_error({k: wrong[k] for k in ("rho", "drho_dt")}, {k: scanned[k] for k in ("rho", "drho_dt")}) <= ROUND_OFF
    assert norm_error({"ax": wrong["ax"]}, {"ax": scanned["ax"]}) > 10 * ROUND_OFF


def test_the_emitted_force_tile_scans_only_for_particles_without_a_list():
    """The force tile's scan is in the else of the kept lists' test; the list's branch
    tests no candidate.  Control: the double build's force pass (its own lists: the
    same test, its tile-free scan) has no tile scan at all."""
    text = loads(SPEC, source="examples/polytrope_3d.toml").source.source
    force = text[text.index("static double polytrope_3d_force_pass(") :]
    force = force[: force.index("\n}\n")]
    listed = force.index("if (ctx->kept.on && ctx->kept.n[i] != L2C_KEPT_NONE) { /* kept by the density tile")
    otherwise = force.index("} else {", listed)
    assert "scan_mask" not in force[listed:otherwise]
    assert force.index("for (size_t scan_0 = tile_lo; scan_0 < tile_hi; scan_0 += 16)") > otherwise
    assert UNION in text and "l2c_keep_begin(&ctx->kept, &keeping, 1);" in text
    double = loads(DOUBLE, source="examples/polytrope_3d.toml").source.source
    assert "kept by the density tile" not in double and "scan_0 < tile_hi" not in double
