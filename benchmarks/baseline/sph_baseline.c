/* sph_baseline.c: hand-written fixed-h SPH (gather) with a cell-linked list and OpenMP.
 * See sph_baseline.h for the equations and the build line.  C99.
 *
 * Layout: particles are counting-sorted by cell and copied into cell order
 * (positions/velocities interleaved per particle), so a particle's neighbours
 * are a few contiguous index ranges: one range per row of cells (1 range in
 * 1D, 3 in 2D, 9 in 3D).  Results are scattered back to input order.
 */
#include "sph_baseline.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>
#ifdef _OPENMP
#include <omp.h>
#endif

#ifndef DIM
#define DIM 2
#endif
#if DIM < 1 || DIM > 3
#error "DIM must be 1, 2 or 3"
#endif

#ifndef KERNEL
#if DIM == 1
#define KERNEL KERNEL_CUBIC
#elif DIM == 2
#define KERNEL KERNEL_WC2
#else
#define KERNEL KERNEL_WC4
#endif
#endif

#define SUPPORT 2.0
#define PI 3.14159265358979323846

/* ---- kernels: W = SIGMA f(q) / h^DIM, q = r/h, support 2 -------------------- */
#if KERNEL == KERNEL_CUBIC
#if DIM == 1
#define SIGMA (2.0 / 3.0)
#elif DIM == 2
#define SIGMA (10.0 / (7.0 * PI))
#else
#define SIGMA (1.0 / PI)
#endif
static inline double kern_f(double q)
{
    if (q < 1.0) return 1.0 - 1.5 * q * q + 0.75 * q * q * q;
    if (q < 2.0) { const double s = 2.0 - q; return 0.25 * s * s * s; }
    return 0.0;
}
static inline double kern_df(double q)
{
    if (q < 1.0) return q * (-3.0 + 2.25 * q);
    if (q < 2.0) { const double s = 2.0 - q; return -0.75 * s * s; }
    return 0.0;
}
#elif KERNEL == KERNEL_WC2
#if DIM == 1
#define SIGMA (5.0 / 8.0)
static inline double kern_f(double q)  /* (1-q/2)^3 (1+3q/2) */
{
    if (q >= 2.0) return 0.0;
    const double s = 1.0 - 0.5 * q;
    return s * s * s * (1.0 + 1.5 * q);
}
static inline double kern_df(double q) /* -3 q (1-q/2)^2 */
{
    if (q >= 2.0) return 0.0;
    const double s = 1.0 - 0.5 * q;
    return -3.0 * q * s * s;
}
#else
#if DIM == 2
#define SIGMA (7.0 / (4.0 * PI))
#else
#define SIGMA (21.0 / (16.0 * PI))
#endif
static inline double kern_f(double q)  /* (1-q/2)^4 (1+2q) */
{
    if (q >= 2.0) return 0.0;
    const double s = 1.0 - 0.5 * q, s2 = s * s;
    return s2 * s2 * (1.0 + 2.0 * q);
}
static inline double kern_df(double q) /* -5 q (1-q/2)^3 */
{
    if (q >= 2.0) return 0.0;
    const double s = 1.0 - 0.5 * q;
    return -5.0 * q * s * s * s;
}
#endif
#elif KERNEL == KERNEL_WC4
#if DIM == 1
#define SIGMA (3.0 / 4.0)
static inline double kern_f(double q)  /* (1-q/2)^5 (1+5q/2+2q^2) */
{
    if (q >= 2.0) return 0.0;
    const double s = 1.0 - 0.5 * q, s2 = s * s;
    return s2 * s2 * s * (1.0 + q * (2.5 + 2.0 * q));
}
static inline double kern_df(double q) /* -7/2 q (1+2q) (1-q/2)^4 */
{
    if (q >= 2.0) return 0.0;
    const double s = 1.0 - 0.5 * q, s2 = s * s;
    return -3.5 * q * (1.0 + 2.0 * q) * s2 * s2;
}
#else
#if DIM == 2
#define SIGMA (9.0 / (4.0 * PI))
#else
#define SIGMA (495.0 / (256.0 * PI))
#endif
static inline double kern_f(double q)  /* (1-q/2)^6 (1+3q+35q^2/12) */
{
    if (q >= 2.0) return 0.0;
    const double s = 1.0 - 0.5 * q, s2 = s * s;
    return s2 * s2 * s2 * (1.0 + q * (3.0 + (35.0 / 12.0) * q));
}
static inline double kern_df(double q) /* -14/3 q (1+5q/2) (1-q/2)^5 */
{
    if (q >= 2.0) return 0.0;
    const double s = 1.0 - 0.5 * q, s2 = s * s;
    return -(14.0 / 3.0) * q * (1.0 + 2.5 * q) * s2 * s2 * s;
}
#endif
#else
#error "unknown KERNEL"
#endif

static inline double ipow_dim(double h) /* h^DIM */
{
#if DIM == 1
    return h;
#elif DIM == 2
    return h * h;
#else
    return h * h * h;
#endif
}

/* ---- cell-linked list -------------------------------------------------------- */
typedef struct {
    size_t n;
    double lo[DIM], inv_w[DIM];
    long nc[DIM];
    size_t ncell;
    size_t *cstart;  /* particles of cell c (sorted positions): cstart[c] .. cstart[c+1] */
    size_t *order;   /* order[k]: input index of sorted particle k */
    long *ccoord;    /* cell coordinates of sorted particle k: ccoord[k*DIM + a] */
    double *x;       /* sorted positions, x[k*DIM + a] */
} grid_t;

static void grid_free(grid_t *g)
{
    free(g->cstart);
    free(g->order);
    free(g->ccoord);
    free(g->x);
    memset(g, 0, sizeof *g);
}

static inline long coord_of(const grid_t *g, int a, double x)
{
    long c = (long)((x - g->lo[a]) * g->inv_w[a]);
    return c < 0 ? 0 : (c >= g->nc[a] ? g->nc[a] - 1 : c);
}

/* Cells at least `reach` wide (so neighbours lie in the 3^DIM block around a cell),
 * at most 2n + 16 of them. */
static int grid_build(grid_t *g, size_t n, const double *x, double reach)
{
    memset(g, 0, sizeof *g);
    g->n = n;
    double hi[DIM], total = 1.0, want[DIM];
    for (int a = 0; a < DIM; ++a) g->lo[a] = hi[a] = x[a];
    for (size_t i = 1; i < n; ++i)
        for (int a = 0; a < DIM; ++a) {
            const double xa = x[i * DIM + a];
            if (xa < g->lo[a]) g->lo[a] = xa;
            if (xa > hi[a]) hi[a] = xa;
        }
    for (int a = 0; a < DIM; ++a) {
        want[a] = floor((hi[a] - g->lo[a]) / reach);
        if (want[a] < 1.0) want[a] = 1.0;
        total *= want[a];
    }
    while (total > 2.0 * (double)n + 16.0) {
        total = 1.0;
        for (int a = 0; a < DIM; ++a) {
            want[a] = want[a] > 1.0 ? floor(want[a] / 2.0) : 1.0;
            total *= want[a];
        }
    }
    g->ncell = 1;
    for (int a = 0; a < DIM; ++a) {
        const double extent = hi[a] - g->lo[a];
        g->nc[a] = (long)want[a];
        g->inv_w[a] = extent > 0.0 ? (double)g->nc[a] / extent : 0.0; /* width >= reach */
        g->ncell *= (size_t)g->nc[a];
    }
    g->cstart = calloc(g->ncell + 1, sizeof(size_t));
    g->order = malloc(n * sizeof(size_t));
    g->ccoord = malloc(n * DIM * sizeof(long));
    g->x = malloc(n * DIM * sizeof(double));
    size_t *cell = malloc(n * sizeof(size_t));
    if (!g->cstart || !g->order || !g->ccoord || !g->x || !cell) {
        free(cell);
        grid_free(g);
        return 1;
    }
    for (size_t i = 0; i < n; ++i) {
        size_t c = 0;
        for (int a = DIM - 1; a >= 0; --a)
            c = c * (size_t)g->nc[a] + (size_t)coord_of(g, a, x[i * DIM + a]);
        cell[i] = c;
        g->cstart[c + 1]++;
    }
    for (size_t c = 0; c < g->ncell; ++c) g->cstart[c + 1] += g->cstart[c];
    /* stable counting sort (cell[] is reused as the fill pointer via cstart copy) */
    size_t *fill = malloc(g->ncell * sizeof(size_t));
    if (!fill) { free(cell); grid_free(g); return 1; }
    memcpy(fill, g->cstart, g->ncell * sizeof(size_t));
    for (size_t i = 0; i < n; ++i) g->order[fill[cell[i]]++] = i;
    free(fill);
    free(cell);
    for (size_t k = 0; k < n; ++k) {
        const size_t i = g->order[k];
        for (int a = 0; a < DIM; ++a) {
            g->x[k * DIM + a] = x[i * DIM + a];
            g->ccoord[k * DIM + a] = coord_of(g, a, x[i * DIM + a]);
        }
    }
    return 0;
}

/* Neighbour rows of the sorted particle k: runs the body with [JB, JE) for each
 * contiguous run of cells along axis 0 (x).  Written as a macro so the
 * compiler sees one flat loop nest. */
#define LO(c) ((c) > 0 ? (c) - 1 : 0)
#define HI(c, a) ((c) + 1 < g->nc[a] ? (c) + 1 : g->nc[a] - 1)
#if DIM == 1
#define FOR_NEIGHBOUR_ROWS(g, k, JB, JE, ...)                                  \
    do {                                                                        \
        const long c0 = (g)->ccoord[(k)];                                       \
        const size_t JB = (g)->cstart[LO(c0)], JE = (g)->cstart[HI(c0, 0) + 1]; \
        __VA_ARGS__                                                             \
    } while (0)
#elif DIM == 2
#define FOR_NEIGHBOUR_ROWS(g, k, JB, JE, ...)                                  \
    do {                                                                        \
        const long c0 = (g)->ccoord[2 * (k)], c1 = (g)->ccoord[2 * (k) + 1];    \
        const long x0 = LO(c0), x1 = HI(c0, 0);                                 \
        for (long cy = LO(c1); cy <= HI(c1, 1); ++cy) {                         \
            const size_t row = (size_t)cy * (size_t)(g)->nc[0];                 \
            const size_t JB = (g)->cstart[row + x0], JE = (g)->cstart[row + x1 + 1]; \
            __VA_ARGS__                                                         \
        }                                                                       \
    } while (0)
#else
#define FOR_NEIGHBOUR_ROWS(g, k, JB, JE, ...)                                  \
    do {                                                                        \
        const long c0 = (g)->ccoord[3 * (k)], c1 = (g)->ccoord[3 * (k) + 1],    \
                   c2 = (g)->ccoord[3 * (k) + 2];                               \
        const long x0 = LO(c0), x1 = HI(c0, 0);                                 \
        for (long cz = LO(c2); cz <= HI(c2, 2); ++cz)                           \
        for (long cy = LO(c1); cy <= HI(c1, 1); ++cy) {                         \
            const size_t row = ((size_t)cz * (size_t)(g)->nc[1] + (size_t)cy)   \
                               * (size_t)(g)->nc[0];                            \
            const size_t JB = (g)->cstart[row + x0], JE = (g)->cstart[row + x1 + 1]; \
            __VA_ARGS__                                                         \
        }                                                                       \
    } while (0)
#endif

static inline double dist2(const double *xi, const double *xj, double *d)
{
    double r2 = 0.0;
    for (int a = 0; a < DIM; ++a) {
        d[a] = xi[a] - xj[a];
        r2 += d[a] * d[a];
    }
    return r2;
}

static void set_threads(int nthreads)
{
#ifdef _OPENMP
    if (nthreads > 0) omp_set_num_threads(nthreads);
#else
    (void)nthreads;
#endif
}

int sph_baseline_evaluate(size_t n, const double *x, const double *v, const double *m,
                          const double *h, double K, double gamma, int nthreads,
                          double *rho, double *drho_dt, double *a, double *pressure,
                          double *du_dt, double *energy)
{
    if (n == 0) return 0;
    set_threads(nthreads);
    double hmax = h[0];
    for (size_t i = 1; i < n; ++i) hmax = h[i] > hmax ? h[i] : hmax;
    grid_t g;
    if (grid_build(&g, n, x, SUPPORT * hmax)) return 1;

    /* sorted copies of what the pair loops read */
    double *vs = malloc(n * DIM * sizeof(double));
    double *ms = malloc(n * sizeof(double));
    double *hs = malloc(n * sizeof(double));
    double *rho_s = malloc(n * sizeof(double));
    double *gi_s = malloc(n * sizeof(double));  /* sigma P_i/rho_i^2 / h_i^(DIM+1) */
    double *gm_s = malloc(n * sizeof(double));  /* m_j gi_j */
    if (!vs || !ms || !hs || !rho_s || !gi_s || !gm_s) {
        free(vs); free(ms); free(hs); free(rho_s); free(gi_s); free(gm_s);
        grid_free(&g);
        return 1;
    }
    const grid_t *gp = &g;
    const double *xs = g.x;

#pragma omp parallel for schedule(static)
    for (size_t k = 0; k < n; ++k) {
        const size_t i = g.order[k];
        for (int d = 0; d < DIM; ++d) vs[k * DIM + d] = v[i * DIM + d];
        ms[k] = m[i];
        hs[k] = h[i];
    }

    /* density pass (gather with h_i) + per-particle quantities */
#pragma omp parallel for schedule(static)
    for (size_t k = 0; k < n; ++k) {
        const grid_t *g = gp;
        const double *xi = xs + k * DIM, *vi = vs + k * DIM;
        const double hi = hs[k], inv_h = 1.0 / hi, r2max = SUPPORT * SUPPORT * hi * hi;
        double rsum = 0.0, dsum = 0.0;
        FOR_NEIGHBOUR_ROWS(g, k, jb, je, {
            for (size_t j = jb; j < je; ++j) {
                double d[DIM];
                const double r2 = dist2(xi, xs + j * DIM, d);
                if (r2 >= r2max) continue;
                const double r = sqrt(r2), q = r * inv_h;
                rsum += ms[j] * kern_f(q);
                if (r2 > 0.0) {
                    double dv = 0.0;
                    for (int c = 0; c < DIM; ++c) dv += (vi[c] - vs[j * DIM + c]) * d[c];
                    dsum += ms[j] * kern_df(q) * dv / r;
                }
            }
        });
        const double hd = ipow_dim(hi);
        const double rho_i = SIGMA * rsum / hd;
        const double drho_i = SIGMA * dsum / (hd * hi);
        const double P = K * pow(rho_i, gamma);
        const double Pr2 = P / (rho_i * rho_i);
        double v2 = 0.0;
        for (int c = 0; c < DIM; ++c) v2 += vi[c] * vi[c];
        const size_t i = g->order[k];
        rho[i] = rho_i;
        drho_dt[i] = drho_i;
        pressure[i] = P;
        du_dt[i] = Pr2 * drho_i;
        energy[i] = ms[k] * (0.5 * v2 + P / ((gamma - 1.0) * rho_i));
        rho_s[k] = rho_i;
        gi_s[k] = SIGMA * Pr2 / (hd * hi);
        gm_s[k] = ms[k] * gi_s[k];
    }

    /* force pass: a_i = -sum_j [m_j gi_i f'(r/h_i) + gm_j f'(r/h_j)] r_ij/r */
#pragma omp parallel for schedule(static)
    for (size_t k = 0; k < n; ++k) {
        const grid_t *g = gp;
        const double *xi = xs + k * DIM;
        const double hi = hs[k], inv_hi = 1.0 / hi, gi = gi_s[k];
        double acc[DIM];
        for (int c = 0; c < DIM; ++c) acc[c] = 0.0;
        FOR_NEIGHBOUR_ROWS(g, k, jb, je, {
            for (size_t j = jb; j < je; ++j) {
                double d[DIM];
                const double r2 = dist2(xi, xs + j * DIM, d);
                const double hm = hs[j] > hi ? hs[j] : hi;
                if (r2 >= SUPPORT * SUPPORT * hm * hm || r2 == 0.0) continue;
                const double r = sqrt(r2);
                const double s = (ms[j] * gi * kern_df(r * inv_hi) + gm_s[j] * kern_df(r / hs[j])) / r;
                for (int c = 0; c < DIM; ++c) acc[c] -= s * d[c];
            }
        });
        const size_t i = g->order[k];
        for (int c = 0; c < DIM; ++c) a[i * DIM + c] = acc[c];
    }

    free(vs); free(ms); free(hs); free(rho_s); free(gi_s); free(gm_s);
    grid_free(&g);
    return 0;
}

long long sph_baseline_count_pairs(size_t n, const double *x, const double *h, int nthreads)
{
    if (n == 0) return 0;
    set_threads(nthreads);
    double hmax = h[0];
    for (size_t i = 1; i < n; ++i) hmax = h[i] > hmax ? h[i] : hmax;
    grid_t g;
    if (grid_build(&g, n, x, SUPPORT * hmax)) return -1;
    const grid_t *gp = &g;
    long long total = 0;
#pragma omp parallel for schedule(static) reduction(+ : total)
    for (size_t k = 0; k < n; ++k) {
        const grid_t *g = gp;
        const double *xi = g->x + k * DIM;
        const double hi = h[g->order[k]], r2max = SUPPORT * SUPPORT * hi * hi;
        FOR_NEIGHBOUR_ROWS(g, k, jb, je, {
            for (size_t j = jb; j < je; ++j) {
                double d[DIM];
                const double r2 = dist2(xi, g->x + j * DIM, d);
                if (j != k && r2 < r2max) total++;
            }
        });
    }
    grid_free(&g);
    return total;
}

int sph_baseline_dim(void) { return DIM; }
int sph_baseline_kernel(void) { return KERNEL; }
