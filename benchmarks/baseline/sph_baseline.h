/* sph_baseline.h: hand-written reference SPH evaluation (fixed h, gather density).
 *
 * Written by hand, independently of lagrange2c, as the performance baseline for
 * benchmarks/bench_eval.py.  Compile-time configuration:
 *
 *   -DDIM=1|2|3                      spatial dimension (default 2)
 *   -DKERNEL=KERNEL_CUBIC|KERNEL_WC2|KERNEL_WC4
 *                                    cubic spline, Wendland C2, Wendland C4 (all support 2h;
 *                                    default: cubic in 1D, C2 in 2D, C4 in 3D, as in examples/)
 *
 *   cc -O3 -std=c99 -fopenmp -shared -fPIC -DDIM=2 sph_baseline.c -o libsph_baseline_2d.so -lm
 *
 * Equations (P = K rho^gamma, u = K rho^(gamma-1)/(gamma-1)):
 *   rho_i      = sum_j m_j W(r_ij, h_i)
 *   drho_dt_i  = sum_j m_j v_ij . grad_i W(r_ij, h_i)
 *   a_i        = -sum_j m_j [P_i/rho_i^2 W'(r_ij, h_i) + P_j/rho_j^2 W'(r_ij, h_j)] r_ij/|r_ij|
 *   du_dt_i    = P_i/rho_i^2 drho_dt_i
 *   energy_i   = m_i (|v_i|^2/2 + u_i)
 */
#ifndef SPH_BASELINE_H
#define SPH_BASELINE_H

#include <stddef.h>

#define KERNEL_CUBIC 1
#define KERNEL_WC2 2
#define KERNEL_WC4 4

/* Arrays: x, v, a are row-major (n, DIM); all others (n).  Returns 0 on success,
 * 1 if out of memory.  nthreads <= 0: OpenMP default. */
int sph_baseline_evaluate(size_t n, const double *x, const double *v, const double *m,
                          const double *h, double K, double gamma, int nthreads,
                          double *rho, double *drho_dt, double *a, double *pressure,
                          double *du_dt, double *energy);

/* Number of ordered pairs (i, j), j != i, with r_ij < 2 h_i (the density-pass
 * interactions); -1 if out of memory. */
long long sph_baseline_count_pairs(size_t n, const double *x, const double *h, int nthreads);

int sph_baseline_dim(void);
int sph_baseline_kernel(void);

#endif
