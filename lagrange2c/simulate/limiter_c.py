"""The block steps' limiter caps in C (``caps``): the same block minima over the same
grids of cells as ``blocksteps._Neighbourhoods.block_min`` (NumPy, the reference the
tests compare against), and the same rounds to the fixed point as
``BlockIntegrator._limited``, in one call.

Why C: the NumPy version is a few dozen array calls a level and a round, each over a
box of cells or every particle of a level; at N = 37k (Sedov 2D n = 192) that was
~5 ms a sync point, ~11 % of a block run.  Here every particle's cell on a grid is
computed as the NumPy grid computes it (the unit coordinate times the grid's scale,
truncated, at most the last cell: the same IEEE operations), so the caps are equal,
not close.  Model-independent: compiled once through the JIT cache (run/jit.py).
"""

from __future__ import annotations

import re

import numpy as np

from lagrange2c.run import jit

_SOURCE = r"""
/* l2c_limiter.c: the block steps' limiter caps (lagrange2c/simulate/limiter_c.py).
 * C99, no global state; failures are return codes. */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include "l2c_limiter.h"

#define BIG INT64_MAX

typedef struct {
    int d;
    size_t n;
    const double *const *t;
    const int *periodic;
    const l2c_limiter_grid *g;
    int64_t *box;      /* the grid's box of cells, grown as needed */
    size_t box_cap;
    int64_t *line;     /* one line of the box along an axis */
    size_t line_cap;
} work;

/* the cell of particle i along axis a on grid g: as blocksteps._Geometry.grid */
static int64_t cell_of(const work *w, int a, size_t i)
{
    const int64_t k = (int64_t)(w->t[a][i] * w->g->scale[a]);
    return k < w->g->count[a] - 1 ? k : w->g->count[a] - 1;
}

static int grow(int64_t **buf, size_t *cap, size_t want)
{
    if (want <= *cap) return 0;
    int64_t *bigger = (int64_t *)realloc(*buf, want * sizeof(int64_t));
    if (!bigger) return L2C_LIMITER_ERR_NOMEM;
    *buf = bigger;
    *cap = want;
    return 0;
}

/* the least over the (2 r + 1) cells around each along axis a (wraps: around the axis) */
static void window(work *w, const int64_t *size, int a, int64_t r, int wraps)
{
    int64_t inner = 1, outer = 1;
    for (int b = a + 1; b < w->d; ++b) inner *= size[b];
    for (int b = 0; b < a; ++b) outer *= size[b];
    const int64_t count = size[a];
    if (count == 1) return;
    for (int64_t o = 0; o < outer; ++o)
        for (int64_t in = 0; in < inner; ++in) {
            int64_t *const base = w->box + (size_t)(o * count * inner + in);
            int64_t any = BIG;
            for (int64_t k = 0; k < count; ++k) {
                w->line[k] = base[k * inner];
                if (w->line[k] < any) any = w->line[k];
            }
            if (any == BIG) continue; /* (an empty line stays empty) */
            if (wraps && 2 * r + 1 >= count) {
                for (int64_t k = 0; k < count; ++k) base[k * inner] = any;
                continue;
            }
            for (int64_t k = 0; k < count; ++k) {
                int64_t least = BIG;
                for (int64_t s = -r; s <= r; ++s) {
                    int64_t j = k + s;
                    if (wraps) j = j < 0 ? j + count : (j >= count ? j - count : j);
                    else if (j < 0 || j >= count) continue;
                    if (w->line[j] < least) least = w->line[j];
                }
                base[k * inner] = least;
            }
        }
}

/* out[p] = min(out[p], least value of the sources within radius of p's cell on grid g),
 * for each receiver p: the box of cells the sources' blocks cover (a periodic axis it
 * would wrap onto itself: whole), as blocksteps._Grid.block_min */
static int block_min(work *w, const size_t *src, const int64_t *val, size_t ns,
                     const size_t *recv, size_t nr, int64_t *out)
{
    if (ns == 0 || nr == 0) return 0;
    const l2c_limiter_grid *g = w->g;
    const int64_t r = g->radius;
    int64_t lo[3] = { 0, 0, 0 }, size[3] = { 1, 1, 1 };
    int whole[3] = { 0, 0, 0 };
    size_t cells = 1, longest = 1;
    for (int a = 0; a < w->d; ++a) {
        int64_t cmin = BIG, cmax = -1;
        for (size_t k = 0; k < ns; ++k) {
            const int64_t c = cell_of(w, a, src[k]);
            if (c < cmin) cmin = c;
            if (c > cmax) cmax = c;
        }
        int64_t l = cmin - r, h = cmax + r;
        if (w->periodic[a] && h - l + 1 >= g->count[a]) {
            l = 0;
            h = g->count[a] - 1;
            whole[a] = 1;
        } else if (!w->periodic[a]) {
            l = l > 0 ? l : 0;
            h = h < g->count[a] - 1 ? h : g->count[a] - 1;
        }
        lo[a] = l;
        size[a] = h - l + 1;
        cells *= (size_t)size[a];
        if ((size_t)size[a] > longest) longest = (size_t)size[a];
    }
    if (grow(&w->box, &w->box_cap, cells) || grow(&w->line, &w->line_cap, longest))
        return L2C_LIMITER_ERR_NOMEM;
    for (size_t c = 0; c < cells; ++c) w->box[c] = BIG;
    for (size_t k = 0; k < ns; ++k) {
        size_t flat = 0;
        for (int a = 0; a < w->d; ++a) {
            /* (within the box: it spans the sources' cells widened by r, unwrapped) */
            flat = flat * (size_t)size[a] + (size_t)(cell_of(w, a, src[k]) - lo[a]);
        }
        if (val[k] < w->box[flat]) w->box[flat] = val[k];
    }
    for (int a = 0; a < w->d; ++a) window(w, size, a, r, whole[a]);
    for (size_t k = 0; k < nr; ++k) {
        const size_t p = recv[k];
        size_t flat = 0;
        int inside = 1;
        for (int a = 0; a < w->d && inside; ++a) {
            int64_t off = cell_of(w, a, p) - lo[a];
            if (w->periodic[a] && !whole[a]) { /* the box's cells counted from lo, around the axis */
                off %= g->count[a];
                if (off < 0) off += g->count[a];
            }
            inside = off >= 0 && off < size[a];
            flat = flat * (size_t)size[a] + (size_t)off;
        }
        if (inside && w->box[flat] < out[p]) out[p] = w->box[flat];
    }
    return 0;
}

/* the least over sources (sorted by level) on every grid: a receiver of a grid's level
 * meets the sources of that level and below, one below it the sources of that level */
static int neighbourhood_min(work *w, const l2c_limiter_grid *grids, int ngrids, const size_t *by_level,
                             const size_t *level_end, const size_t *src, const int64_t *val,
                             const size_t *src_end, int64_t *out)
{
    for (int q = 0; q < ngrids; ++q) {
        w->g = &grids[q];
        const size_t first = q ? level_end[q - 1] : 0, src_first = q ? src_end[q - 1] : 0;
        int status = block_min(w, src, val, src_end[q], by_level + first, level_end[q] - first, out);
        if (!status)
            status = block_min(w, src + src_first, val + src_first, src_end[q] - src_first, by_level, first,
                               out);
        if (status) return status;
    }
    return 0;
}

/* the sources (positions k into active) sorted by their grid, stably: idx, values
 * ratio * steps, and each grid's end */
static void sort_sources(const int32_t *grid_of, const size_t *active, const int64_t *steps,
                         const size_t *pick, size_t npick, int ngrids, int64_t ratio,
                         size_t *idx, int64_t *val, size_t *end)
{
    for (int q = 0; q < ngrids; ++q) end[q] = 0;
    for (size_t k = 0; k < npick; ++k) ++end[grid_of[active[pick[k]]]];
    for (int q = 1; q < ngrids; ++q) end[q] += end[q - 1];
    size_t *const at = end + ngrids; /* (scratch: each grid's next slot) */
    for (int q = 0; q < ngrids; ++q) at[q] = q ? end[q - 1] : 0;
    for (size_t k = 0; k < npick; ++k) {
        const size_t i = active[pick[k]];
        const size_t slot = at[grid_of[i]]++;
        idx[slot] = i;
        val[slot] = ratio * steps[pick[k]];
    }
}

int l2c_limiter_caps(int d, size_t n, const double *const *t, const int *periodic,
                     const int32_t *grid_of, const l2c_limiter_grid *grids, int ngrids,
                     const size_t *active, size_t nactive, int64_t ratio, int max_rounds,
                     int64_t *steps, int64_t *cap)
{
    if (d < 1 || d > 3 || ngrids < 1 || (n && (!t || !periodic || !grid_of || !cap))
        || (nactive && (!active || !steps)) || !grids)
        return L2C_LIMITER_ERR_ARGS;
    for (size_t i = 0; i < n; ++i) cap[i] = BIG;
    for (size_t i = 0; i < n; ++i)
        if (grid_of[i] < 0 || grid_of[i] >= ngrids) return L2C_LIMITER_ERR_ARGS;
    for (size_t k = 0; k < nactive; ++k)
        if (active[k] >= n) return L2C_LIMITER_ERR_ARGS;
    if (nactive == 0) return L2C_LIMITER_OK;
    work w = { d, n, t, periodic, NULL, NULL, 0, NULL, 0 };
    size_t *const by_level = (size_t *)malloc((n + 3 * nactive) * sizeof(size_t));
    size_t *const ends = (size_t *)malloc(4 * (size_t)ngrids * sizeof(size_t));
    int64_t *const val = (int64_t *)malloc(nactive * sizeof(int64_t));
    int status = by_level && ends && val ? L2C_LIMITER_OK : L2C_LIMITER_ERR_NOMEM;
    if (!status) {
        size_t *const pick = by_level + n, *const src = pick + nactive, *const changed = src + nactive;
        size_t *const level_end = ends, *const src_end = ends + ngrids; /* (src_end: 2 ngrids) */
        /* the receivers by grid (a stable counting sort) */
        for (size_t k = 0; k < nactive; ++k) pick[k] = k;
        for (int q = 0; q < ngrids; ++q) level_end[q] = 0;
        for (size_t i = 0; i < n; ++i) ++level_end[grid_of[i]];
        for (int q = 1; q < ngrids; ++q) level_end[q] += level_end[q - 1];
        for (int q = ngrids - 1; q >= 0; --q) src_end[q] = q ? level_end[q - 1] : 0;
        for (size_t i = 0; i < n; ++i) by_level[src_end[grid_of[i]]++] = i;
        sort_sources(grid_of, active, steps, pick, nactive, ngrids, ratio, src, val, src_end);
        status = neighbourhood_min(&w, grids, ngrids, by_level, level_end, src, val, src_end, cap);
        /* rounds: a cap lowers steps, which cap others; the least over every source is the
         * last least and the lowered sources' new values (a cap only lowers a step) */
        for (int round = 0; round < max_rounds && !status; ++round) {
            size_t nchanged = 0;
            for (size_t k = 0; k < nactive; ++k)
                if (cap[active[k]] < steps[k]) {
                    steps[k] = cap[active[k]];
                    changed[nchanged++] = k;
                }
            if (nchanged == 0) break;
            sort_sources(grid_of, active, steps, changed, nchanged, ngrids, ratio, src, val, src_end);
            status = neighbourhood_min(&w, grids, ngrids, by_level, level_end, src, val, src_end, cap);
        }
    }
    free(by_level);
    free(ends);
    free(val);
    free(w.box);
    free(w.line);
    return status;
}
"""

_HEADER = r"""
/* l2c_limiter.h: see l2c_limiter.c */
#ifndef L2C_LIMITER_H
#define L2C_LIMITER_H
#include <stddef.h>
#include <stdint.h>
#define L2C_LIMITER_OK 0
#define L2C_LIMITER_ERR_NOMEM 1
#define L2C_LIMITER_ERR_ARGS 2
typedef struct {
    int64_t count[3]; /* cells along each axis */
    double scale[3];  /* a unit coordinate times this, truncated: the cell */
    int64_t radius;   /* a receiver meets the sources within this many cells */
} l2c_limiter_grid;
int l2c_limiter_caps(int d, size_t n, const double *const *t, const int *periodic,
                     const int32_t *grid_of, const l2c_limiter_grid *grids, int ngrids,
                     const size_t *active, size_t nactive, int64_t ratio, int max_rounds,
                     int64_t *steps, int64_t *cap);
#endif
"""


def _cdef(header: str) -> str:
    """cffi's declarations from the header itself (one text to keep): its integer
    #defines and declarations, without the include guard and #includes, which cffi's
    parser does not take."""
    keep = [ln for ln in header.splitlines() if not ln.startswith("#") or re.match(r"#define \w+ \d+$", ln)]
    return "\n".join(keep)


_CDEF = _cdef(_HEADER)
SOURCES = {"l2c_limiter.h": _HEADER, "l2c_limiter.c": _SOURCE}
_built: list = []


def _library():
    if not _built:
        # (-O2, no OpenMP: one thread.  The warnings are checked on the source alone,
        # tests/test_block_steps.py: cffi's glue is not -pedantic clean)
        options = jit.BuildOptions(opt_flags=("-O2",), openmp=False)
        _built.append(jit.build("blocksteps_limiter", SOURCES, _CDEF, options, main="l2c_limiter.c"))
    return _built[0]


def caps(t, periodic, grid_of, grids, active, steps, ratio, max_rounds):
    """(the active particles' steps capped to the fixed point, every particle's cap).

    ``t``: the unit coordinates (one array per axis, as ``_Geometry.unit``); ``grid_of``:
    each particle's grid, 0 to len(grids) - 1 in increasing level; ``grids``: (counts,
    scales, radius) of each; ``steps``: the active particles' steps (ticks)."""
    lib = _library()
    ffi, c = lib.ffi, lib.lib
    n, d = len(grid_of), len(t)
    ts = [np.ascontiguousarray(a, dtype=np.float64) for a in t]
    tp = ffi.new("const double *[]", [ffi.cast("const double *", ffi.from_buffer(a)) for a in ts])
    gs = ffi.new("l2c_limiter_grid[]", len(grids))
    for q, (counts, scales, radius) in enumerate(grids):
        for a in range(d):
            gs[q].count[a], gs[q].scale[a] = int(counts[a]), float(scales[a])
        gs[q].radius = int(radius)
    g32 = np.ascontiguousarray(grid_of, dtype=np.int32)
    act = np.ascontiguousarray(active, dtype=np.uintp)
    out = np.ascontiguousarray(steps, dtype=np.int64).copy()
    cap = np.empty(n, np.int64)
    code = c.l2c_limiter_caps(d, n, tp, ffi.new("int[]", [int(bool(p)) for p in periodic]),
                              ffi.from_buffer("int32_t[]", g32), gs, len(grids),
                              ffi.from_buffer("size_t[]", act), len(act), int(ratio), int(max_rounds),
                              ffi.from_buffer("int64_t[]", out), ffi.from_buffer("int64_t[]", cap))
    if code == c.L2C_LIMITER_ERR_NOMEM:
        raise MemoryError("the limiter's caps: out of memory")
    if code:
        raise ValueError(f"the limiter's caps: bad arguments (code {code})")
    del ts, g32, act
    return out, cap
