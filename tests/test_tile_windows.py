"""Each particle's window of its float32 tile (emit/vector_tiles.py, Tile.window; session 18).

A 3D float32 build copies a group's tile column by column (the cells along x, each
column's cells of the group's 3 x 3 rows), so that the candidates in the columns within
a reach of particle i's own are one range of the tile, [tile_lo, tile_hi): i scans that
window, not the whole tile, and its kept list holds indices of it.  The oracle is the
same C with the tiles off (``-DNAME_TILE_TOL=0``: every particle scans its rows of cells
from the float32 copies relative to the cells, no tile, no window): the pairs are the
same, summed in another order and formed from other float32 offsets, so the results
agree to float32 round-off.  Negative control: a window one column short at each end
misses pairs within the reach.  The compaction counts a block's candidates by popcount
where the compiler has it (gcc, clang), else from the byte table: the two counts are
the same, so the table's path (the popcount's #ifdef made false) is bit for bit the
default.  Groups shorten where a tile of NAME_TILE_CELLS columns would hold more than
NAME_TILE_CAP candidates at the cells' mean density (h of many spacings).
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
from test_kept_lists import columns, lattice

from lagrange2c.api import loads
from lagrange2c.run.jit import BuildOptions, build
from lagrange2c.run.runtime import CompiledModel
from lagrange2c.verify.check import random_state
from lagrange2c.verify.golden import ROOT

SPEC = (ROOT / "examples" / "polytrope_3d.toml").read_text() + '\n[codegen]\nprecision = "mixed"\n'
#: the window's ends as emitted (the density and the force tile), and one column short at each
WINDOW = "const long tile_c0 = tile_c - tile->span, tile_c1 = tile_c + tile->span + 1;"
SHORT = "const long tile_c0 = tile_c - tile->span + 1, tile_c1 = tile_c + tile->span;"
#: the groups' length as emitted (NAME_tile_cells), and the fixed length NAME_TILE_CELLS
SHORTENED = "    const size_t cells = (size_t)c->n[0] * (size_t)c->n[1] * (size_t)c->n[2];"
FIXED = "    if (c) return POLYTROPE_3D_TILE_CELLS;\n" + SHORTENED
#: the popcount's condition, and one that takes the table's count
POPCOUNT = "#ifdef __GNUC__ /* (a popcount"
TABLE = "#if 0 /* (a popcount"
#: two float32 evaluations of one state that sum the same pairs in another order
#: (test_tile_kept_lists.ROUND_OFF)
ROUND_OFF = 2e-6


@cache
def compiled(tag: str, defines: tuple[str, ...] = (), swap: tuple[str, str, int] | None = None) -> CompiledModel:
    """The mixed build's C, with -D ``defines`` and ``swap`` = (text, by, times it occurs)."""
    em = loads(SPEC, source="examples/polytrope_3d.toml").emitted
    files = dict(em.files)
    if swap:
        text, by, times = swap
        assert files["polytrope_3d.c"].count(text) == times
        files["polytrope_3d.c"] = files["polytrope_3d.c"].replace(text, by)
    options = BuildOptions(extra_flags=tuple(f"-D{d}" for d in defines))
    return CompiledModel(em.interface, build(f"polytrope_3d_window_{tag}", files, em.cdef, options, main=em.main))


#: the builds: tag, -D defines and swapped text (each compiled once, when first asked for)
BUILDS = {
    "window": ("default",),
    "no tiles": ("no_tiles", ("POLYTROPE_3D_TILE_TOL=0.0",)),
    "short": ("short", (), (WINDOW, SHORT, 2)),
    "table": ("table", (), (POPCOUNT, TABLE, 1)),
    "fixed": ("fixed", (), (SHORTENED, FIXED, 1)),
}


def built(name: str) -> CompiledModel:
    return compiled(*BUILDS[name])


STATES = {
    "uniform h": lambda: lattice(14, 1.3),
    "h varying": lambda: random_state(loads(SPEC).spec, 2500, seed=4),
}


def norm_error(got: dict, ref: dict) -> float:
    return max(float(np.max(np.abs(got[k] - ref[k]))) / float(np.max(np.abs(ref[k]))) for k in ref)


@pytest.mark.parametrize("state", sorted(STATES))
def test_each_particles_window_of_its_tile_finds_the_pairs_of_the_scan_without_tiles(state):
    cols = columns(built("window"), STATES[state]())
    got = built("window").evaluate_columns(cols, threads=1)
    ref = built("no tiles").evaluate_columns(cols, threads=1)
    assert 0.0 < norm_error(got, ref) <= ROUND_OFF  # (> 0: the tiles are used; measured 5.9e-7, 1.0e-6)
    short = built("short").evaluate_columns(cols, threads=1)
    # (the control, pairs missed: measured 2.0e-4 on the lattice, 2.1e-5 where h varies, since
    # there the columns are cut to the largest reach and most particles' own reach is shorter)
    assert norm_error(short, ref) > 5 * ROUND_OFF


@pytest.mark.slow  # (a build of its own: ~10 s)
def test_groups_shorten_where_h_of_two_spacings_would_overflow_their_tiles():
    """h = 2 spacings, 20^3 particles: a group of NAME_TILE_CELLS (32) columns of the 9
    rows around an inner row would hold ~2900 candidates, more than NAME_TILE_CAP; the
    groups shortened to fit (NAME_tile_cells: 5 columns here) keep their tiles.  With
    the fixed length (the control) those groups' particles scan per particle, each
    density bit for bit the tiles-off build's; shortened, (almost) none is."""
    cols = columns(built("window"), lattice(20, 2.0))
    ref = built("no tiles").evaluate_columns(cols, threads=1)
    got = built("window").evaluate_columns(cols, threads=1)
    fixed = built("fixed").evaluate_columns(cols, threads=1)
    assert norm_error(got, ref) <= ROUND_OFF and norm_error(fixed, ref) <= ROUND_OFF
    assert np.mean(got["rho"] == ref["rho"]) < 0.02
    assert np.mean(fixed["rho"] == ref["rho"]) > 0.2  # (the inner rows' first groups: ~29 %)


@pytest.mark.slow  # (a build of its own: ~10 s)
def test_the_compactions_popcount_is_the_tables_count_bit_for_bit():
    cols = columns(built("window"), STATES["h varying"]())
    got = built("window").evaluate_columns(cols, threads=2)
    ref = built("table").evaluate_columns(cols, threads=2)
    assert all(np.array_equal(got[k], ref[k]) for k in ref)
