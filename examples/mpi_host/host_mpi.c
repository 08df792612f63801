/* host_mpi.c: one evaluation of an emitted lagrange2c model on P MPI ranks, the
 * protocol of docs/embedding.md ("Distributed hosts") in C99 with MPI.
 *
 *   mpiexec -n P host_mpi IN.bin OUT.bin
 *
 * IN.bin: N, then N values of each array of MODEL_C(GHOST_INPUTS) in that order (all
 * doubles, native byte order).  OUT.bin (written by rank 0): every array of
 * MODEL_C(ARRAYS), N values each, in the particles' input order.  Fixed or adaptive
 * h; a model with a deeper halo (MODEL_C(HALO_LAYERS) > 1) is refused.  The ranks own
 * slabs of equal width along the first axis; the neighbour lists are built by brute
 * force (a real host uses a tree or cells: this one shows the exchange).
 * Compile: mpicc -std=c99 -I../embed -DMODEL_NAME=m -DMODEL_UPPER=M host_mpi.c m.c -lm
 */
#include "model_select.h"

#include <math.h>
#include <mpi.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#if MODEL_C(HALO_LAYERS) != 1
#error "this host exchanges one layer of ghosts (the model's NAME_HALO_LAYERS must be 1)"
#endif

/* the lists of the header, counted and packed with X-macros */
#define ONE(field) +1
enum { /* (constants, not macros: they appear inside the expansion of the lists) */
    N_INPUTS = 0 MODEL_C(GHOST_INPUTS)(ONE),
    N_RESULTS = 0 MODEL_C(GHOST_DENSITY_OUTPUTS)(ONE),
    N_ARRAYS = 0 MODEL_C(ARRAYS)(ONE)
};
#define H_MARGIN 1.25 /* adaptive h: the halo and lists reach this much beyond the starting h */

static void fail(const char *what)
{
    fprintf(stderr, "host_mpi: %s\n", what);
    MPI_Abort(MPI_COMM_WORLD, 1);
}

static double *column(size_t n)
{
    double *c = calloc(n ? n : 1, sizeof(double));
    if (!c) fail("out of memory");
    return c;
}

/* every array of a NAME_particles of n particles, allocated */
static void allocate(MODEL(particles) *p, size_t n)
{
    p->n = n;
#define ALLOCATE(field) p->field = column(n);
    MODEL_C(ARRAYS)(ALLOCATE)
#undef ALLOCATE
}

static void release(MODEL(particles) *p)
{
#define RELEASE(field) free((void *)p->field);
    MODEL_C(ARRAYS)(RELEASE)
#undef RELEASE
}

/* the periodic distance along axis a (the box from the C's own query) */
static double separation(double d, int a, const double *size, const int *periodic)
{
    if (periodic[a]) d -= size[a] * floor(d / size[a] + 0.5);
    return d;
}

static double coordinate(const MODEL(particles) *p, int a, size_t i)
{
    const double *axes[3] = { p->x, NULL, NULL };
#if DIM > 1
    axes[1] = p->y;
#endif
#if DIM > 2
    axes[2] = p->z;
#endif
    return axes[a][i];
}

/* CSR lists over the held particles (brute force): a local's row has every j within
 * margin * support * max(h_i, h_j); a ghost's row is itself */
static void lists(const MODEL(particles) *p, size_t n_local, double margin, const double *box,
                  const int *periodic, size_t *offsets, size_t *indices)
{
    offsets[0] = 0;
    for (size_t i = 0; i < p->n; ++i) {
        offsets[i + 1] = offsets[i];
        for (size_t j = 0; j < p->n; ++j) {
            double r2 = 0.0;
            for (int a = 0; a < DIM; ++a) {
                const double d = separation(coordinate(p, a, i) - coordinate(p, a, j), a, box, periodic);
                r2 += d * d;
            }
            const double r = MODEL(kernel_reach)(margin * fmax(p->h[i], p->h[j])) * (1 + 1e-9);
            if (i == j || (i < n_local && r2 <= r * r)) indices[offsets[i + 1]++] = j;
        }
    }
}

/* rows of `columns` doubles to each rank: counts[r] rows, one Alltoallv */
static double *exchange(const double *out, const int *counts, int columns, int *received_rows, int size)
{
    int *send = calloc((size_t)size * 4, sizeof(int)), *sdispl = send + size, *recv = send + 2 * size,
        *rdispl = send + 3 * size;
    if (!send) fail("out of memory");
    MPI_Alltoall(counts, 1, MPI_INT, recv, 1, MPI_INT, MPI_COMM_WORLD);
    *received_rows = 0;
    for (int r = 0; r < size; ++r) {
        send[r] = counts[r] * columns;
        sdispl[r] = r ? sdispl[r - 1] + send[r - 1] : 0;
        rdispl[r] = r ? rdispl[r - 1] + recv[r - 1] * columns : 0;
        *received_rows += recv[r];
        recv[r] *= columns;
    }
    double *in = column((size_t)*received_rows * (size_t)columns);
    MPI_Alltoallv(out, send, sdispl, MPI_DOUBLE, in, recv, rdispl, MPI_DOUBLE, MPI_COMM_WORLD);
    free(send);
    return in;
}

int main(int argc, char **argv)
{
    MPI_Init(&argc, &argv);
    int rank, size;
    MPI_Comm_rank(MPI_COMM_WORLD, &rank);
    MPI_Comm_size(MPI_COMM_WORLD, &size);
    if (argc != 3) fail("usage: host_mpi IN.bin OUT.bin");
    if (MODEL_C(ABI_CHECK)() != MODEL_C(OK)) fail("the library was not built with this header");
    double lower[DIM], box[DIM];
    int periodic[DIM];
    MODEL(box)(lower, box, periodic);
    if (!periodic[0]) fail("this example cuts slabs of a periodic first axis");

    /* every rank reads the file and keeps its slab: [lower + rank w, lower + (rank + 1) w) */
    FILE *f = fopen(argv[1], "rb");
    double header;
    if (!f || fread(&header, sizeof header, 1, f) != 1) fail("cannot read IN.bin");
    const size_t n_all = (size_t)header;
    double *all = column(n_all * N_INPUTS);
    if (fread(all, sizeof(double), n_all * N_INPUTS, f) != n_all * N_INPUTS) fail("IN.bin is short");
    fclose(f);
    const double width = box[0] / size;
    size_t n_local = 0, *ids = calloc(n_all ? n_all : 1, sizeof(size_t));
    if (!ids) fail("out of memory");
    for (size_t i = 0; i < n_all; ++i) { /* x is the first input */
        const double u = all[i] - lower[0] - box[0] * floor((all[i] - lower[0]) / box[0]);
        if ((int)(u / width) == rank || ((int)(u / width) >= size && rank == size - 1)) ids[n_local++] = i;
    }
    MODEL(particles) mine;
    allocate(&mine, n_local);
    for (size_t k = 0; k < n_local; ++k) {
        int c = 0;
#define UNPACK(field) ((double *)mine.field)[k] = all[(size_t)c++ * n_all + ids[k]];
        MODEL_C(GHOST_INPUTS)(UNPACK)
#undef UNPACK
    }

    /* 1. ghosts: a local particle goes to each rank whose slab lies within reach of it
     * (the largest reach of all particles: support * H_MARGIN * h, periodic images included) */
    const double margin = MODEL_C(ADAPTIVE_H) ? H_MARGIN : 1.0;
    double reach = 0.0;
    for (size_t k = 0; k < n_local; ++k) reach = fmax(reach, MODEL(kernel_reach)(margin * mine.h[k]));
    MPI_Allreduce(MPI_IN_PLACE, &reach, 1, MPI_DOUBLE, MPI_MAX, MPI_COMM_WORLD);
    int *counts = calloc((size_t)size, sizeof(int));
    size_t *rows = calloc(n_local * (size_t)size + 1, sizeof(size_t)), n_rows = 0;
    if (!counts || !rows) fail("out of memory");
    for (int r = 0; r < size; ++r) {
        if (r == rank) continue;
        const double centre = lower[0] + (r + 0.5) * width;
        for (size_t k = 0; k < n_local; ++k)
            if (fabs(separation(mine.x[k] - centre, 0, box, periodic)) <= 0.5 * width + reach) {
                rows[n_rows++] = k;
                counts[r] += 1;
            }
    }
    /* 2. send their inputs (and their ids, for messages) */
    double *out = column(n_rows * (N_INPUTS + 1));
    for (size_t s = 0; s < n_rows; ++s) {
        int c = 0;
        double *row = out + s * (N_INPUTS + 1);
#define PACK(field) row[c++] = mine.field[rows[s]];
        MODEL_C(GHOST_INPUTS)(PACK)
#undef PACK
        row[c] = (double)ids[rows[s]];
    }
    int n_ghosts;
    double *in = exchange(out, counts, N_INPUTS + 1, &n_ghosts, size);
    const size_t n = n_local + (size_t)n_ghosts;
    MODEL(particles) held; /* locals first, then the ghosts */
    allocate(&held, n);
    for (size_t i = 0; i < n; ++i) {
        int c = 0;
        const double *row = i >= n_local ? in + (i - n_local) * (N_INPUTS + 1) : NULL;
#define FILL(field) ((double *)held.field)[i] = row ? row[c++] : mine.field[i];
        MODEL_C(GHOST_INPUTS)(FILL)
#undef FILL
    }

    /* 3. lists: a local's row has every held j within margin * support * max(h_i, h_j);
     * a ghost's row is the ghost alone (its results are its owner's) */
    size_t *offsets = calloc(n + 1, sizeof(size_t)), *indices = calloc(n * n + 1, sizeof(size_t));
    size_t *active = calloc(n_local + 1, sizeof(size_t)); /* the locals: 0 .. n_local - 1 */
    if (!offsets || !indices || !active) fail("out of memory");
    lists(&held, n_local, margin, box, periodic, offsets, indices);
    for (size_t i = 0; i < n_local; ++i) active[i] = i;
    MODEL(neighbours) nb = { n, offsets, indices, 0.0 };

    /* 4. the density stage of the locals alone (the ghosts are read, not solved) */
    MODEL(options) opt;
    memset(&opt, 0, sizeof opt);
    opt.num_threads = 1;
#if MODEL_C(ADAPTIVE_H)
    opt.h_tolerance = 1e-14; /* (for the comparison with a serial run: the default lets Newton stop earlier) */
#endif
    size_t bad = 0;
    int code = MODEL(density_subset)(&held, &nb, active, n_local, &opt, &bad);
#if MODEL_C(ADAPTIVE_H)
    for (size_t i = 0; code == MODEL_C(OK) && i < n_local; ++i)
        if (held.h[i] > margin * mine.h[i]) fail("an h grew beyond the halo (rebuild it wider and repeat)");
#endif
    if (code != MODEL_C(OK)) fail(MODEL(error_string)(code));

    /* 5. the ghosts' density results from their owners, along the same rows */
    double *results = column(n_rows * N_RESULTS);
    for (size_t s = 0; s < n_rows; ++s) {
        int c = 0;
#define PACK(field) results[s * N_RESULTS + (size_t)c++] = held.field[rows[s]];
        MODEL_C(GHOST_DENSITY_OUTPUTS)(PACK)
#undef PACK
    }
    int again;
    double *back = exchange(results, counts, N_RESULTS, &again, size);
    for (size_t g = 0; g < (size_t)again; ++g) {
        int c = 0;
#define UNPACK(field) ((double *)held.field)[n_local + g] = back[g * N_RESULTS + (size_t)c++];
        MODEL_C(GHOST_DENSITY_OUTPUTS)(UNPACK)
#undef UNPACK
    }

    /* 6. the force stage of the locals alone, with the same lists */
    code = MODEL(forces_subset)(&held, &nb, active, n_local, &opt, &bad);
    if (code != MODEL_C(OK)) fail(MODEL(error_string)(code));

    /* rank 0 gathers every array of the locals, by id, and writes them */
    double *mine_rows = column(n_local * (N_ARRAYS + 1));
    for (size_t k = 0; k < n_local; ++k) {
        int c = 1;
        mine_rows[k * (N_ARRAYS + 1)] = (double)ids[k];
#define PACK(field) mine_rows[k * (N_ARRAYS + 1) + (size_t)c++] = held.field[k];
        MODEL_C(ARRAYS)(PACK)
#undef PACK
    }
    int count = (int)(n_local * (N_ARRAYS + 1)), *counts_all = calloc((size_t)size * 2, sizeof(int));
    if (!counts_all) fail("out of memory");
    MPI_Gather(&count, 1, MPI_INT, counts_all, 1, MPI_INT, 0, MPI_COMM_WORLD);
    for (int r = 1; r < size; ++r) counts_all[size + r] = counts_all[size + r - 1] + counts_all[r - 1];
    double *gathered = column(rank == 0 ? n_all * (N_ARRAYS + 1) : 0);
    MPI_Gatherv(mine_rows, count, MPI_DOUBLE, gathered, counts_all, counts_all + size, MPI_DOUBLE, 0,
                MPI_COMM_WORLD);
    if (rank == 0) {
        double *table = column(n_all * N_ARRAYS);
        for (size_t s = 0; s < n_all; ++s)
            for (int c = 0; c < N_ARRAYS; ++c)
                table[(size_t)c * n_all + (size_t)gathered[s * (N_ARRAYS + 1)]] = gathered[s * (N_ARRAYS + 1) + 1 + (size_t)c];
        FILE *o = fopen(argv[2], "wb");
        if (!o || fwrite(table, sizeof(double), n_all * N_ARRAYS, o) != n_all * N_ARRAYS || fclose(o))
            fail("cannot write OUT.bin");
        free(table);
        printf("host_mpi: %zu particles on %d ranks\n", n_all, size);
    }
    free(gathered), free(counts_all), free(mine_rows), free(back), free(results), free(offsets);
    free(indices), free(active), free(in), free(out), free(rows), free(counts), free(ids), free(all);
    release(&held);
    release(&mine);
    MPI_Finalize();
    return 0;
}
