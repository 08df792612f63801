/* tile_host.c: a task-based host in miniature.  It builds cells itself, keeps its
 * particles in cell order, and evaluates the model through the tile entry points
 * (NAME_tiles_begin, NAME_tile, NAME_tile_finish; docs/embedding.md, "Tiles for
 * task-based hosts"), then checks every output against NAME_evaluate of the same
 * arrays (norm-wise: max |tiles - evaluate| / max |evaluate| <= 1e-12).
 *
 *   tile_host N [--leave-out-one] [--time REPS] [--state FILE]
 *
 * N particles at random in the unit box (the model's box on a periodic axis), h
 * giving ~50 neighbours in 3D.  --leave-out-one: the negative control, one tile not
 * called, the first cell against itself (must DISAGREE, exit status 1).  --time REPS: also the best of REPS runs of
 * each path ("time tiles S evaluate S"; with -fopenmp the cells of a stage are shared
 * between the threads: a tile adds to its block A alone, so blocks are independent).
 * --state FILE: x.. v.. m h from FILE (n as a double, then the 2 DIM + 2 columns of
 * n doubles each; benchmarks/bench_simd.py writes it) instead of at random.
 * Select the model at compile time: -DMODEL_NAME=polytrope_3d -DMODEL_UPPER=POLYTROPE_3D.
 */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define STR_(x) #x
#define STR(x) STR_(x)
#define CAT_(a, b) a##_##b
#define CAT(a, b) CAT_(a, b)
#define MODEL(suffix) CAT(MODEL_NAME, suffix)
#define MODEL_C(suffix) CAT(MODEL_UPPER, suffix)
#include STR(MODEL_NAME.h)

#if !MODEL_C(HAS_TILES)
#error "this model has no tiles (adaptive h or all pairs)"
#endif
#define DIM MODEL_C(DIMENSION)
#define TOL 1e-12
/* cells 1/SPLIT of the kernel reach wide: a particle's neighbours are within SPLIT
 * cells of its own; of those, the cells whose box is a reach or more from A's are
 * pruned (fewer candidates than with cells a reach wide: 5^3 cells of an eighth of
 * the volume against 3^3) */
#define SPLIT 2
#define SPAN (2 * SPLIT + 1)

#define COUNT(a) +1
#define NAME_OF(a) #a,
enum { NARRAYS = 0 MODEL_C(ARRAYS)(COUNT) };
static const char *const array_names[NARRAYS] = { MODEL_C(ARRAYS)(NAME_OF) };

/* The role of an array in NAME_FIELDS ("x:input y:input ... rho:output ..."). */
static int is_output(const char *name)
{
    static const char fields[] = " " MODEL_C(FIELDS);
    const size_t len = strlen(name);
    for (const char *f = fields; (f = strstr(f, name)) != NULL; f += len)
        if (f[-1] == ' ' && f[len] == ':') return strncmp(f + len, ":output", 7) == 0;
    return 0;
}

/* The particles struct over columns col[k] (in the order of NAME_ARRAYS). */
static MODEL(particles) over(double **col, size_t n)
{
    MODEL(particles) p;
    int k = 0;
    memset(&p, 0, sizeof p);
    p.n = n;
#define BIND(a) p.a = col[k++];
    MODEL_C(ARRAYS)(BIND)
#undef BIND
    return p;
}

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static double uniform(unsigned long long *seed) /* (a 64-bit LCG: the same state everywhere) */
{
    *seed = *seed * 6364136223846793005ULL + 1442695040888963407ULL;
    return (double)(*seed >> 11) * (1.0 / 9007199254740992.0);
}

typedef struct {
    long count[DIM];
    double lower[DIM], width[DIM], size[DIM];
    int periodic[DIM];
    size_t *start; /* cell c holds the particles start[c] .. start[c + 1] */
    long ncell;
} grid;

/* Cells at least reach / SPLIT wide, and the particles sorted into them (the columns
 * permuted): the particles of a cell are one range of indices. */
static int build_cells(grid *g, double **col, const int *pos, size_t n, double reach)
{
    MODEL(box)(g->lower, g->size, g->periodic);
    g->ncell = 1;
    for (int k = 0; k < DIM; ++k) {
        const double *x = col[pos[k]];
        if (g->periodic[k]) {
            g->count[k] = (long)(g->size[k] * SPLIT / reach);
            if (g->count[k] < SPAN) return 0; /* (the images of a cell would repeat) */
            g->width[k] = g->size[k] / (double)g->count[k];
        } else {
            double lo = x[0], hi = x[0];
            for (size_t i = 1; i < n; ++i) lo = x[i] < lo ? x[i] : lo, hi = x[i] > hi ? x[i] : hi;
            g->lower[k] = lo;
            const double w = reach / SPLIT;
            g->count[k] = (long)((hi - lo) / w) > 1 ? (long)((hi - lo) / w) : 1;
            g->width[k] = ((hi - lo) / (double)g->count[k] > w ? (hi - lo) / (double)g->count[k] : w)
                          * (1.0 + 1e-12);
        }
        g->ncell *= g->count[k];
    }
    size_t *cell = malloc(n * sizeof *cell), *order = malloc(n * sizeof *order);
    double *tmp = malloc(n * sizeof *tmp);
    g->start = calloc((size_t)g->ncell + 1, sizeof *g->start);
    if (!cell || !order || !tmp || !g->start) return 0;
    for (size_t i = 0; i < n; ++i) {
        long c = 0;
        for (int k = 0; k < DIM; ++k) {
            long o = (long)((col[pos[k]][i] - g->lower[k]) / g->width[k]);
            o = o < 0 ? 0 : o >= g->count[k] ? g->count[k] - 1 : o;
            c = c * g->count[k] + o;
        }
        cell[i] = (size_t)c;
        ++g->start[c + 1];
    }
    for (long c = 0; c < g->ncell; ++c) g->start[c + 1] += g->start[c];
    for (size_t i = 0; i < n; ++i) order[g->start[cell[i]]++] = i; /* (start[c] is now start[c + 1]) */
    for (long c = g->ncell; c > 0; --c) g->start[c] = g->start[c - 1];
    g->start[0] = 0;
    for (int a = 0; a < NARRAYS; ++a) {
        for (size_t i = 0; i < n; ++i) tmp[i] = col[a][order[i]];
        memcpy(col[a], tmp, n * sizeof *tmp);
    }
    free(cell), free(order), free(tmp);
    return 1;
}

/* Cell b = a + off, and the shift of the periodic image it is taken from; 0 if off
 * leaves the grid on an open axis, or if b's box is a reach or more from a's. */
static int neighbour(const grid *g, long a, int off, double reach, long *b, double *shift)
{
    long idx[DIM], rest = a, c = 0;
    double gap2 = 0.0;
    for (int k = DIM - 1; k >= 0; --k) idx[k] = rest % g->count[k], rest /= g->count[k];
    for (int k = 0; k < DIM; ++k) {
        const long step = (long)(off % SPAN) - SPLIT;
        long m = idx[k] + step;
        off /= SPAN;
        const double gap = (double)(labs(step) - 1) * g->width[k];
        gap2 += gap > 0.0 ? gap * gap : 0.0;
        shift[k] = 0.0;
        if (g->periodic[k] && (m < 0 || m >= g->count[k])) {
            shift[k] = m < 0 ? -g->size[k] : g->size[k];
            m = (m + g->count[k]) % g->count[k];
        }
        if (m < 0 || m >= g->count[k]) return 0;
        c = c * g->count[k] + m;
    }
    *b = c;
    return gap2 < reach * reach;
}

/* One evaluation through the tiles: every stage's tiles (per cell A, all of its
 * neighbour cells in one NAME_tile_blocks call), then its finishes. */
static int by_tiles(MODEL(tiles) *t, const MODEL(particles) *p, const grid *g, double reach, int leave_out)
{
    size_t bad = 0;
    int status = MODEL(tiles_begin)(t, p, NULL, &bad);
    int offsets = 1;
    for (int k = 0; k < DIM; ++k) offsets *= SPAN;
    for (int s = 0; s < MODEL_C(TILE_STAGES) && !status; ++s) {
#ifdef _OPENMP
#pragma omp parallel for schedule(dynamic, 4) reduction(| : status)
#endif
        for (long a = 0; a < g->ncell; ++a) {
            size_t begins[SPAN * SPAN * SPAN], ends[SPAN * SPAN * SPAN], nblocks = 0;
            double shifts[SPAN * SPAN * SPAN * DIM];
            long b;
            for (int off = 0; off < offsets; ++off) {
                if (!neighbour(g, a, off, reach, &b, shifts + nblocks * DIM) || g->start[b] == g->start[b + 1])
                    continue;
                if (leave_out && s == 0 && a == 0 && b == a) continue; /* the negative control: A with itself */
                /* a cell next to the last one in memory, in the same image: one range (the
                 * cells along the last axis are consecutive; longer ranges, fewer loops) */
                if (nblocks > 0 && ends[nblocks - 1] == g->start[b]
                    && memcmp(shifts + (nblocks - 1) * DIM, shifts + nblocks * DIM, sizeof(double) * DIM) == 0) {
                    ends[nblocks - 1] = g->start[b + 1];
                    continue;
                }
                begins[nblocks] = g->start[b], ends[nblocks] = g->start[b + 1], ++nblocks;
            }
            status |= MODEL(tile_blocks)(t, s, g->start[a], g->start[a + 1], nblocks, begins, ends, shifts);
        }
#ifdef _OPENMP
#pragma omp parallel for schedule(static) reduction(| : status)
#endif
        for (long a = 0; a < g->ncell; ++a) {
            size_t at = 0;
            status |= MODEL(tile_finish)(t, s, g->start[a], g->start[a + 1], &at);
        }
    }
    return status;
}

/* The column of array NAME in a state file's layout (x.. v.. m h), or -1. */
static int state_column(const char *name)
{
    static const char *const axes[3] = { "x", "y", "z" }, *const vel[3] = { "vx", "vy", "vz" };
    for (int k = 0; k < DIM; ++k) {
        if (strcmp(name, axes[k]) == 0) return k;
        if (strcmp(name, vel[k]) == 0) return DIM + k;
    }
    return strcmp(name, "m") == 0 ? 2 * DIM : strcmp(name, "h") == 0 ? 2 * DIM + 1 : -1;
}

int main(int argc, char **argv)
{
    size_t n = argc > 1 ? (size_t)strtoul(argv[1], NULL, 10) : 0;
    int leave_out = 0, reps = 0;
    FILE *state = NULL;
    for (int k = 2; k < argc; ++k) {
        if (strcmp(argv[k], "--leave-out-one") == 0) leave_out = 1;
        else if (strcmp(argv[k], "--time") == 0 && k + 1 < argc) reps = atoi(argv[++k]);
        else if (strcmp(argv[k], "--state") == 0 && k + 1 < argc) state = fopen(argv[++k], "rb");
    }
    double count = 0.0; /* (a state file: n as a double, then its 2 DIM + 2 columns of n doubles) */
    if (state && fread(&count, sizeof count, 1, state) == 1) n = (size_t)count;
    if (n < 8) {
        fputs("usage: tile_host N [--leave-out-one] [--time REPS] [--state FILE]   (N >= 8)\n", stderr);
        return 2;
    }
    /* columns: the inputs shared, the outputs twice (evaluate's, the tiles') */
    double *col[NARRAYS], *out_t[NARRAYS], lower[DIM], size[DIM];
    int pos[DIM], periodic[DIM], nd = 0;
    MODEL(box)(lower, size, periodic);
    unsigned long long seed = 12345;
    const double h = 1.3 * pow(1.0 / (double)n, 1.0 / DIM);
    for (int a = 0; a < NARRAYS; ++a) {
        col[a] = malloc(n * sizeof(double));
        out_t[a] = is_output(array_names[a]) ? malloc(n * sizeof(double)) : col[a];
        if (!col[a] || !out_t[a]) return 2;
        const char *name = array_names[a];
        for (size_t i = 0; i < n; ++i) {
            double value = 1.0 + 0.1 * uniform(&seed); /* (other inputs: a field such as A) */
            if (strcmp(name, "m") == 0) value = (1.0 + 0.1 * uniform(&seed)) / (double)n;
            if (strcmp(name, "h") == 0) value = h * (1.0 + 0.2 * uniform(&seed));
            if (name[0] == 'v' && name[2] == '\0') value = uniform(&seed) - 0.5;
            col[a][i] = value;
        }
        if (nd < DIM && strlen(name) == 1 && strchr("xyz", name[0])) {
            for (size_t i = 0; i < n; ++i) /* (in the box on a periodic axis) */
                col[a][i] = periodic[nd] ? lower[nd] + size[nd] * uniform(&seed) : uniform(&seed);
            pos[nd++] = a;
        }
        const int c = state_column(name);
        if (state && c >= 0) {
            const long at = (long)sizeof(double) * (1 + (long)c * (long)n);
            if (fseek(state, at, SEEK_SET) != 0 || fread(col[a], sizeof(double), n, state) != n) {
                fputs("error: cannot read the state file\n", stderr);
                return 2;
            }
        }
    }
    if (state) fclose(state);
    grid g;
    double hmax = 0.0;
    for (int a = 0; a < NARRAYS; ++a)
        if (strcmp(array_names[a], "h") == 0)
            for (size_t i = 0; i < n; ++i) hmax = col[a][i] > hmax ? col[a][i] : hmax;
    const double reach = MODEL(kernel_reach)(hmax);
    if (!build_cells(&g, col, pos, n, reach)) {
        fputs("error: out of memory, or a periodic box under 2.5 kernel reaches\n", stderr);
        return 2;
    }
    MODEL(particles) pe = over(col, n), pt = over(out_t, n);
    MODEL(tiles) *t = MODEL(tiles_new)(n);
    size_t bad = 0;
    int status = t ? MODEL(evaluate)(&pe, NULL, &bad) : MODEL_C(ERR_NOMEM);
    if (!status) status = by_tiles(t, &pt, &g, reach, leave_out);
    if (status) {
        fprintf(stderr, "error: %s\n", MODEL(error_string)(status));
        return 2;
    }
    double worst = 0.0;
    for (int a = 0; a < NARRAYS; ++a) {
        if (out_t[a] == col[a]) continue;
        double diff = 0.0, scale = 0.0;
        for (size_t i = 0; i < n; ++i) {
            diff = fmax(diff, fabs(out_t[a][i] - col[a][i]));
            scale = fmax(scale, fabs(col[a][i]));
        }
        const double err = scale > 0.0 ? diff / scale : diff;
        printf("%s %.3e\n", array_names[a], err);
        worst = err > worst || isnan(err) ? err : worst;
    }
    if (!(worst <= TOL)) {
        printf("DISAGREE: tiles vs evaluate %.3e > %g\n", worst, TOL);
        return 1;
    }
    printf("agree: tiles vs evaluate %.3e <= %g\n", worst, TOL);
    if (reps > 0) {
        MODEL(workspace) *ws = MODEL(workspace_new)();
        MODEL(options) opt;
        memset(&opt, 0, sizeof opt);
        opt.workspace = ws;
        double best_t = HUGE_VAL, best_e = HUGE_VAL;
        for (int r = 0; r < reps && !status; ++r) {
            double t0 = now();
            status |= by_tiles(t, &pt, &g, reach, 0);
            double t1 = now();
            status |= MODEL(evaluate)(&pe, &opt, &bad);
            double t2 = now();
            best_t = fmin(best_t, t1 - t0), best_e = fmin(best_e, t2 - t1);
        }
        printf("time tiles %.6e evaluate %.6e\n", best_t, best_e);
        MODEL(workspace_free)(ws);
    }
    MODEL(tiles_free)(t);
    for (int a = 0; a < NARRAYS; ++a) {
        if (out_t[a] != col[a]) free(out_t[a]);
        free(col[a]);
    }
    free(g.start);
    return status ? 2 : 0;
}
