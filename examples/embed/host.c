/* host.c: evaluate an emitted lagrange2c model from C99 and integrate it 20 steps.
 *
 *   host STATE.txt [DT [STEPS]]          (DT default 1e-3, STEPS default 20)
 *
 * STATE.txt (text): a first line "N d", then N lines "x.. v.. m h" (d positions,
 * d velocities, mass, smoothing length), whitespace separated.  Output (stdout), one
 * line per particle then the total momentum, every number printed with %.17g:
 *   particle I x.. v.. rho a..
 *   momentum p..
 * The integrator is kick-drift-kick leapfrog with a fixed DT: v += DT/2 a; x += DT v;
 * a = a(x, v); v += DT/2 a.  The final line set is evaluated at the final (x, v).
 * On a failed evaluation: the error string on stderr and exit status 1.
 * See model_select.h for the compile-time model selection.
 */
#include "model_select.h"

#include <stdio.h>
#include <stdlib.h>

typedef struct {
    size_t n;
    double *x[3], *v[3], *a[3];
    double *m, *h, *rho, *drho_dt, *pressure, *du_dt, *energy;
} state;

static double *column(size_t n)
{
    double *c = calloc(n ? n : 1, sizeof(double));
    if (!c) {
        fputs("error: out of memory\n", stderr);
        exit(1);
    }
    return c;
}

static void read_state(const char *path, state *s)
{
    FILE *f = fopen(path, "r");
    unsigned long n;
    int d;
    size_t i;
    int k;
    if (!f || fscanf(f, "%lu %d", &n, &d) != 2 || d != DIM) {
        fprintf(stderr, "error: %s: cannot read the 'N d' line of a %dD state\n", path, DIM);
        exit(1);
    }
    s->n = n;
    for (k = 0; k < DIM; ++k) {
        s->x[k] = column(n);
        s->v[k] = column(n);
        s->a[k] = column(n);
    }
    s->m = column(n), s->h = column(n), s->rho = column(n), s->drho_dt = column(n);
    s->pressure = column(n), s->du_dt = column(n), s->energy = column(n);
    for (i = 0; i < s->n; ++i) {
        int ok = 1;
        for (k = 0; k < DIM; ++k) ok &= fscanf(f, "%lf", &s->x[k][i]) == 1;
        for (k = 0; k < DIM; ++k) ok &= fscanf(f, "%lf", &s->v[k][i]) == 1;
        ok &= fscanf(f, "%lf %lf", &s->m[i], &s->h[i]) == 2;
        if (!ok) {
            fprintf(stderr, "error: %s: cannot read particle %lu\n", path, (unsigned long)i);
            exit(1);
        }
    }
    fclose(f);
}

static void free_state(state *s)
{
    int k;
    for (k = 0; k < DIM; ++k) free(s->x[k]), free(s->v[k]), free(s->a[k]);
    free(s->m), free(s->h), free(s->rho), free(s->drho_dt);
    free(s->pressure), free(s->du_dt), free(s->energy);
}

/* a, rho, ... of the current (x, v); exits on failure. */
static void evaluate(state *s, MODEL(workspace) *ws)
{
    MODEL(particles) p;
    MODEL(options) opt = { 0 };
    size_t bad = (size_t)-1;
    int code;
    p.n = s->n;
    p.x = s->x[0], p.vx = s->v[0], p.ax = s->a[0];
#if DIM >= 2
    p.y = s->x[1], p.vy = s->v[1], p.ay = s->a[1];
#endif
#if DIM >= 3
    p.z = s->x[2], p.vz = s->v[2], p.az = s->a[2];
#endif
    p.m = s->m, p.h = s->h, p.rho = s->rho, p.drho_dt = s->drho_dt, p.energy = s->energy;
#if MODEL_HAS_PRESSURE
    p.pressure = s->pressure, p.du_dt = s->du_dt;
#endif
    opt.num_threads = 1;
    opt.workspace = ws; /* scratch memory reused from call to call */
    code = MODEL(evaluate)(&p, &opt, &bad);
    if (code != MODEL_C(OK)) {
        fprintf(stderr, "error: %s_evaluate: %s (code %d", MODEL_STR(MODEL_NAME),
                MODEL(error_string)(code), code);
        if (bad != (size_t)-1) fprintf(stderr, ", particle %lu", (unsigned long)bad);
        fputs(")\n", stderr);
        free_state(s);
        MODEL(workspace_free)(ws);
        exit(1);
    }
}

static void kick(state *s, double dt)
{
    size_t i;
    int k;
    for (k = 0; k < DIM; ++k)
        for (i = 0; i < s->n; ++i) s->v[k][i] += 0.5 * dt * s->a[k][i];
}

int main(int argc, char **argv)
{
    state s;
    MODEL(workspace) *ws;
    double dt = argc > 2 ? atof(argv[2]) : 1e-3;
    int steps = argc > 3 ? atoi(argv[3]) : 20, step, k;
    size_t i;
    if (argc < 2) {
        fprintf(stderr, "usage: %s STATE.txt [DT [STEPS]]\n", argv[0]);
        return 2;
    }
    if (MODEL_C(ABI_CHECK)() != MODEL_C(OK)) { /* the library linked is not this header's */
        fprintf(stderr, "%s\n", MODEL(error_string)(MODEL_C(ERR_ABI_MISMATCH)));
        return 1;
    }
    read_state(argv[1], &s);
    ws = MODEL(workspace_new)();
    if (!ws) {
        fputs("error: out of memory\n", stderr);
        free_state(&s);
        return 1;
    }
    evaluate(&s, ws);
    for (step = 0; step < steps; ++step) {
        kick(&s, dt);
        for (k = 0; k < DIM; ++k)
            for (i = 0; i < s.n; ++i) s.x[k][i] += dt * s.v[k][i];
        evaluate(&s, ws);
        kick(&s, dt);
    }
    evaluate(&s, ws);
    MODEL(workspace_free)(ws);
    for (i = 0; i < s.n; ++i) {
        printf("particle %lu", (unsigned long)i);
        for (k = 0; k < DIM; ++k) printf(" %.17g", s.x[k][i]);
        for (k = 0; k < DIM; ++k) printf(" %.17g", s.v[k][i]);
        printf(" %.17g", s.rho[i]);
        for (k = 0; k < DIM; ++k) printf(" %.17g", s.a[k][i]);
        putchar('\n');
    }
    printf("momentum");
    for (k = 0; k < DIM; ++k) {
        double total = 0.0;
        for (i = 0; i < s.n; ++i) total += s.m[i] * s.v[k][i];
        printf(" %.17g", total);
    }
    putchar('\n');
    free_state(&s);
    return 0;
}
