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
#include <math.h>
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

/* ---- the caps over the pairs themselves (l2c_limiter_pairs): every pair of an active
 * particle i and a particle j at most max(reach_i, reach_j) apart, on one grid of cells
 * (a particle's block: the cells within its reach), instead of the levels' blocks of
 * cells, a superset up to several times the pairs' volume in 3D ---- */

typedef struct {
    int d;
    double lo[3], len[3], width[3];
    int64_t count[3];
    int periodic[3];
} pgrid;

static int64_t pcell(const pgrid *g, int a, double x)
{
    double u = x - g->lo[a];
    /* (the drift keeps a periodic axis's particles in the box: the wrap only where one is not,
     * a division and a floor per axis fewer for each of the ~N receivers binned a call) */
    if (g->periodic[a] && !(u >= 0.0 && u < g->len[a])) u -= g->len[a] * floor(u / g->len[a]);
    int64_t k = (int64_t)(u / g->width[a]);
    return k < 0 ? 0 : (k >= g->count[a] ? g->count[a] - 1 : k);
}

static double pdist2(const pgrid *g, const double *const *x, size_t i, size_t j)
{
    double r2 = 0.0;
    for (int a = 0; a < g->d; ++a) {
        double dx = x[a][j] - x[a][i];
        if (g->periodic[a]) dx -= g->len[a] * floor(dx / g->len[a] + 0.5);
        r2 += dx * dx;
    }
    return r2;
}

/* the cells of a list (members: positions into ids), a counting sort: first[c]..first[c+1] */
static void pbin(const pgrid *g, const double *const *x, const size_t *ids, size_t nids, size_t ncells,
                 size_t *first, size_t *members, size_t *cellof)
{
    for (size_t c = 0; c <= ncells; ++c) first[c] = 0;
    for (size_t k = 0; k < nids; ++k) {
        size_t flat = 0;
        for (int a = 0; a < g->d; ++a) flat = flat * (size_t)g->count[a] + (size_t)pcell(g, a, x[a][ids[k]]);
        cellof[k] = flat;
        ++first[flat + 1];
    }
    for (size_t c = 0; c < ncells; ++c) first[c + 1] += first[c];
    for (size_t k = 0; k < nids; ++k) members[first[cellof[k]]++] = k;
    for (size_t c = ncells; c > 0; --c) first[c] = first[c - 1];
    first[0] = 0;
}

/* a cell list: the members of cell c are members[first[c]] .. members[first[c + 1] - 1] */
typedef struct {
    const size_t *first, *members;
} plist;

/* the first cell and the count of cells along each axis within reach of p (a cell once) */
static void cells_around(const pgrid *g, const double *const *x, size_t p, double reach, int64_t *from,
                         int64_t *span)
{
    for (int a = 0; a < 3; ++a) { from[a] = 0; span[a] = 1; }
    for (int a = 0; a < g->d; ++a) {
        const int64_t r = (int64_t)ceil(reach / g->width[a]);
        const int64_t c = pcell(g, a, x[a][p]);
        if (2 * r + 1 >= g->count[a]) { from[a] = 0; span[a] = g->count[a]; }
        else { from[a] = c - r; span[a] = 2 * r + 1; }
    }
}

static size_t wrap(const pgrid *g, int a, int64_t c)
{
    if (c < 0) return g->periodic[a] ? (size_t)(c + g->count[a]) : (size_t)-1;
    if (c >= g->count[a]) return g->periodic[a] ? (size_t)(c - g->count[a]) : (size_t)-1;
    return (size_t)c;
}

/* the runs of the cell list within reach of p: the cells of one row along the last axis
 * are contiguous, so each row is at most two runs of members (two where it wraps) */
typedef struct {
    size_t begin[2], end[2];
    int runs;
} prow;

static int rows_around(const pgrid *g, const double *const *x, const plist *list, size_t p, double reach,
                       prow *rows, int max_rows)
{
    int64_t from[3], span[3];
    cells_around(g, x, p, reach, from, span);
    const int last = g->d - 1;
    int nrows = 0;
    const int64_t outer0 = last >= 1 ? span[0] : 1, outer1 = last >= 2 ? span[1] : 1;
    for (int64_t o0 = 0; o0 < outer0; ++o0) {
        const size_t c0 = last >= 1 ? wrap(g, 0, from[0] + o0) : 0;
        if (c0 == (size_t)-1) continue;
        for (int64_t o1 = 0; o1 < outer1; ++o1) {
            const size_t c1 = last >= 2 ? wrap(g, 1, from[1] + o1) : 0;
            if (c1 == (size_t)-1) continue;
            size_t base = 0;
            if (last >= 1) base = c0;
            if (last >= 2) base = base * (size_t)g->count[1] + c1;
            base *= (size_t)g->count[last];
            /* the row's cells from[last] .. from[last] + span[last] - 1, clipped or wrapped */
            int64_t lo = from[last], hi = from[last] + span[last] - 1;
            prow row;
            row.runs = 0;
            if (!g->periodic[last]) {
                lo = lo < 0 ? 0 : lo;
                hi = hi >= g->count[last] ? g->count[last] - 1 : hi;
            }
            if (lo < 0) { /* (periodic: the part before 0 wraps to the row's end) */
                row.begin[row.runs] = list->first[base + (size_t)(lo + g->count[last])];
                row.end[row.runs++] = list->first[base + (size_t)g->count[last]];
                lo = 0;
            }
            if (hi >= g->count[last]) {
                row.begin[row.runs] = list->first[base];
                row.end[row.runs++] = list->first[base + (size_t)(hi - g->count[last]) + 1];
                hi = g->count[last] - 1;
            }
            if (lo <= hi) {
                row.begin[row.runs] = list->first[base + (size_t)lo];
                row.end[row.runs++] = list->first[base + (size_t)hi + 1];
            }
            if (nrows >= max_rows) return -1;
            rows[nrows++] = row;
        }
    }
    return nrows;
}

/* cap[j] = min(cap[j], val) over the receivers j within the reach of source particle i
 * (the pairs where i's reach is the larger; gather takes those where j's is) */
static int scatter(const pgrid *g, const double *const *x, const double *reach, const plist *recv,
                   const size_t *rid, size_t i, int64_t val, int64_t *cap, prow *rows, int max_rows)
{
    const int nrows = rows_around(g, x, recv, i, reach[i], rows, max_rows);
    if (nrows < 0) return L2C_LIMITER_ERR_ARGS;
    const double r2 = reach[i] * reach[i];
    for (int r = 0; r < nrows; ++r)
        for (int u = 0; u < rows[r].runs; ++u)
            for (size_t m = rows[r].begin[u]; m < rows[r].end[u]; ++m) {
                const size_t j = rid[recv->members[m]];
                if (val < cap[j] && pdist2(g, x, i, j) <= r2) cap[j] = val;
            }
    return 0;
}

/* the least over the active sources within receiver j's own reach (the pairs where j's
 * reach is the larger): over the sources' cell list */
static int gather(const pgrid *g, const double *const *x, const double *reach, const plist *src,
                  const size_t *active, const int64_t *val, size_t j, int64_t *cap, prow *rows, int max_rows)
{
    const int nrows = rows_around(g, x, src, j, reach[j], rows, max_rows);
    if (nrows < 0) return L2C_LIMITER_ERR_ARGS;
    for (int r = 0; r < nrows; ++r)
        for (int u = 0; u < rows[r].runs; ++u)
            for (size_t m = rows[r].begin[u]; m < rows[r].end[u]; ++m) {
                const size_t k = src->members[m];
                if (val[k] < cap[j] && pdist2(g, x, active[k], j) <= reach[j] * reach[j]) cap[j] = val[k];
            }
    return 0;
}

/* near[c]: whether a member of the cell list lies within rad of cell c along every axis
 * (its cell within ceil(rad / width) cells: a superset of the cells within rad of one),
 * the list's occupied cells widened axis by axis; line: scratch, the longest axis long */
static void widened(const pgrid *g, const size_t *first, size_t ncells, double rad, unsigned char *near,
                    unsigned char *line)
{
    for (size_t c = 0; c < ncells; ++c) near[c] = first[c + 1] > first[c];
    for (int a = 0; a < g->d; ++a) {
        const int64_t count = g->count[a];
        const double cells = ceil(rad / g->width[a]);
        const int64_t r = cells < (double)count ? (int64_t)cells : count; /* (no wider than the axis) */
        int64_t inner = 1;
        for (int b = a + 1; b < g->d; ++b) inner *= g->count[b];
        const int64_t outer = (int64_t)ncells / (count * inner);
        for (int64_t o = 0; o < outer; ++o)
            for (int64_t in = 0; in < inner; ++in) {
                unsigned char *const base = near + (size_t)(o * count * inner + in);
                unsigned char any = 0;
                for (int64_t k = 0; k < count; ++k) {
                    line[k] = base[k * inner];
                    any |= line[k];
                }
                if (!any) continue;
                for (int64_t k = 0; k < count; ++k) {
                    unsigned char hit = 0;
                    if (2 * r + 1 >= count) hit = any; /* (cells_around: then the whole axis) */
                    for (int64_t s = -r; s <= r && !hit; ++s) {
                        int64_t j = k + s;
                        if (g->periodic[a]) j = ((j % count) + count) % count;
                        else if (j < 0 || j >= count) continue;
                        hit = line[j];
                    }
                    base[k * inner] = hit;
                }
            }
    }
}

int l2c_limiter_pairs(int d, size_t n, const double *const *x, const double *lower, const double *size,
                      const int *periodic, const double *reach, double width, const size_t *active,
                      size_t nactive, int64_t ratio, int max_rounds, const int64_t *bound, int64_t *steps,
                      int64_t *cap)
{
    if (d < 1 || d > 3 || !(width > 0.0)
        || (n && (!x || !lower || !size || !periodic || !reach || !cap || !bound))
        || (nactive && (!active || !steps)))
        return L2C_LIMITER_ERR_ARGS;
    for (size_t i = 0; i < n; ++i) cap[i] = BIG;
    for (size_t k = 0; k < nactive; ++k)
        if (active[k] >= n) return L2C_LIMITER_ERR_ARGS;
    if (nactive == 0) return L2C_LIMITER_OK;
    pgrid g;
    g.d = d;
    size_t ncells = 1;
    for (int a = 0; a < 3; ++a) {
        g.lo[a] = 0.0;
        g.len[a] = g.width[a] = 1.0;
        g.count[a] = 1;
        g.periodic[a] = 0;
    }
    for (int a = 0; a < d; ++a) {
        g.periodic[a] = periodic[a] != 0;
        if (g.periodic[a]) {
            g.lo[a] = lower[a];
            g.len[a] = size[a];
        } else {
            double lo = x[a][0], hi = x[a][0];
            for (size_t i = 1; i < n; ++i) {
                if (x[a][i] < lo) lo = x[a][i];
                if (x[a][i] > hi) hi = x[a][i];
            }
            g.lo[a] = lo;
            g.len[a] = hi - lo;
        }
        g.count[a] = (int64_t)(g.len[a] / width);
        if (!g.periodic[a]) g.count[a] += 1;
        if (g.count[a] < 1) g.count[a] = 1;
        /* (a periodic axis: a whole number of cells at least width wide) */
        g.width[a] = g.periodic[a] ? g.len[a] / (double)g.count[a] : width;
        ncells *= (size_t)g.count[a];
    }
    size_t nrowmax = 1;
    for (int a = 0; a < d - 1; ++a) nrowmax *= (size_t)g.count[a];
    size_t *const all = (size_t *)malloc((3 * n + 4 * nactive + 2 * (ncells + 1)) * sizeof(size_t));
    int64_t *const val = (int64_t *)malloc(2 * nactive * sizeof(int64_t));
    prow *const rows = (prow *)malloc(nrowmax * sizeof(prow));
    size_t longest = 1;
    for (int a = 0; a < d; ++a) if ((size_t)g.count[a] > longest) longest = (size_t)g.count[a];
    unsigned char *const near = (unsigned char *)malloc(ncells + longest);
    int status = all && val && rows && near ? L2C_LIMITER_OK : L2C_LIMITER_ERR_NOMEM;
    const int max_rows = nrowmax < (size_t)INT32_MAX ? (int)nrowmax : INT32_MAX;
    if (!status) {
        size_t *const ids = all, *const rmembers = ids + n, *const rfirst = rmembers + n;
        size_t *const sfirst = rfirst + ncells + 1, *const smembers = sfirst + ncells + 1;
        size_t *const scratch = smembers + nactive, *const changed = scratch + nactive;
        size_t *const rcell = changed + nactive, *const sidx = rcell + n;
        int64_t *const sval = val + nactive;
        /* the receivers: the particles whose bound (its step, or the ticks to its step's
         * end) is above the least source value, ratio times the least step: no cap can bind
         * the others (a capped step is ratio times a source's, so it never falls below the
         * least step, and the least stays what it was), whose cap stays BIG */
        int64_t least = BIG;
        for (size_t k = 0; k < nactive; ++k) if (steps[k] < least) least = steps[k];
        const int64_t floor_value = ratio * least;
        size_t nrecv = 0;
        int64_t most = 0; /* the receivers' largest bound */
        double wide = 0.0; /* and their largest reach */
        for (size_t i = 0; i < n; ++i)
            if (bound[i] > floor_value) {
                ids[nrecv++] = i;
                if (bound[i] > most) most = bound[i];
                if (reach[i] > wide) wide = reach[i];
            }
        pbin(&g, x, ids, nrecv, ncells, rfirst, rmembers, rcell);
        const plist recv = { rfirst, rmembers }, src = { sfirst, smembers };
        for (size_t k = 0; k < nactive; ++k) val[k] = ratio * steps[k];
        /* the sources: the active particles whose value is below the receivers' largest
         * bound (one at or above it binds no receiver: where the least over a receiver's
         * sources is below its bound, that least is a kept source's, so each cap that
         * binds is the definition's; a cycle's opening call, every particle active, then
         * scatters the few short steps instead of every particle); each pass and round
         * over the pairs within the source's reach, then those within the receiver's */
        for (int round = 0; round <= max_rounds && !status; ++round) {
            size_t nsrc = 0;
            if (round == 0) {
                for (size_t k = 0; k < nactive; ++k) changed[k] = k;
                nsrc = nactive;
            } else { /* a cap lowers steps, which cap others: the lowered sources alone */
                for (size_t k = 0; k < nactive; ++k)
                    if (cap[active[k]] < steps[k]) {
                        steps[k] = cap[active[k]];
                        val[k] = ratio * steps[k];
                        changed[nsrc++] = k;
                    }
                if (nsrc == 0) break;
            }
            size_t nkept = 0;
            for (size_t c = 0; c < nsrc; ++c)
                if (val[changed[c]] < most) {
                    sidx[nkept] = active[changed[c]];
                    sval[nkept++] = val[changed[c]];
                }
            if (nkept == 0 || nrecv == 0) continue; /* (no cap to lower: the next round finds none changed) */
            for (size_t k = 0; k < nkept && !status; ++k)
                status = scatter(&g, x, reach, &recv, ids, sidx[k], sval[k], cap, rows, max_rows);
            pbin(&g, x, sidx, nkept, ncells, sfirst, smembers, scratch);
            /* (a receiver whose cell has no source within the receivers' largest reach
             * finds none in its own: most of them, far from a blast's active gas) */
            widened(&g, sfirst, ncells, wide, near, near + ncells);
            for (size_t q = 0; q < nrecv && !status; ++q)
                if (near[rcell[q]])
                    status = gather(&g, x, reach, &src, sidx, sval, ids[q], cap, rows, max_rows);
        }
    }
    free(near);
    free(rows);
    free(all);
    free(val);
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
int l2c_limiter_pairs(int d, size_t n, const double *const *x, const double *lower, const double *size,
                      const int *periodic, const double *reach, double width, const size_t *active,
                      size_t nactive, int64_t ratio, int max_rounds, const int64_t *bound, int64_t *steps,
                      int64_t *cap);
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


def _axes(ffi, arrays):
    """(the float64 arrays, kept alive by the caller, and the C array of their pointers)."""
    kept = [np.ascontiguousarray(a, dtype=np.float64) for a in arrays]
    return kept, ffi.new("const double *[]", [ffi.cast("const double *", ffi.from_buffer(a)) for a in kept])


def _check(code, c):
    """The C's return code as the exception a caller sees."""
    if code == c.L2C_LIMITER_ERR_NOMEM:
        raise MemoryError("the limiter's caps: out of memory")
    if code:
        raise ValueError(f"the limiter's caps: bad arguments (code {code})")


def caps(t, periodic, grid_of, grids, active, steps, ratio, max_rounds):
    """(the active particles' steps capped to the fixed point, every particle's cap).

    ``t``: the unit coordinates (one array per axis, as ``_Geometry.unit``); ``grid_of``:
    each particle's grid, 0 to len(grids) - 1 in increasing level; ``grids``: (counts,
    scales, radius) of each; ``steps``: the active particles' steps (ticks)."""
    lib = _library()
    ffi, c = lib.ffi, lib.lib
    n, d = len(grid_of), len(t)
    ts, tp = _axes(ffi, t)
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
    _check(code, c)
    del ts, g32, act
    return out, cap


def pairs(x, lower, size, periodic, reach, width, active, steps, ratio, max_rounds, bound):
    """``caps`` over the pairs themselves: every active particle i and particle j at most
    max(reach_i, reach_j) apart (periodic axes: the nearest image), on one grid of cells
    at least ``width`` wide.  ``x``: one array per axis; ``lower``, ``size``, ``periodic``:
    the box (an open axis: the particles' span).  ``bound``: each particle's step where
    active, the ticks to its step's end where not: where it is at most ratio times the
    least step no cap can bind, and its cap is BIG; a source whose value is at or above
    every other particle's bound binds none and is skipped.  So the steps are the
    definition's, and so is every cap below its particle's bound (the caps that lower a
    step or wake a particle: the same woken particles); a cap at or above its bound may
    differ from the definition's (BIG).  Why the skip: at a cycle's opening call every
    particle is active, and scattering every one cost ~80 % of the limiter's time
    (Sedov 3D n = 24: 1.06 -> 0.26 s a run, docs/block_steps.md, session 16)."""
    lib = _library()
    ffi, c = lib.ffi, lib.lib
    n, d = len(reach), len(x)
    xs, xp = _axes(ffi, x)
    r = np.ascontiguousarray(reach, dtype=np.float64)
    act = np.ascontiguousarray(active, dtype=np.uintp)
    out = np.ascontiguousarray(steps, dtype=np.int64).copy()
    lim = np.ascontiguousarray(bound, dtype=np.int64)
    cap = np.empty(n, np.int64)
    code = c.l2c_limiter_pairs(d, n, xp, ffi.new("double[]", [float(v) for v in lower]),
                               ffi.new("double[]", [float(v) for v in size]),
                               ffi.new("int[]", [int(bool(p)) for p in periodic]),
                               ffi.from_buffer("double[]", r),
                               float(width), ffi.from_buffer("size_t[]", act), len(act), int(ratio),
                               int(max_rounds), ffi.from_buffer("int64_t[]", lim),
                               ffi.from_buffer("int64_t[]", out), ffi.from_buffer("int64_t[]", cap))
    _check(code, c)
    del xs, r, act, lim
    return out, cap
