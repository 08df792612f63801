#!/usr/bin/env python
"""PySPH timing of the same fixed-h polytrope evaluation (run inside benchmarks/.venv-pysph).

    bash benchmarks/pysph/setup_pysph.sh
    benchmarks/.venv-pysph/bin/python benchmarks/pysph/bench_pysph.py --dims 1 2 3 --sizes 1e3 1e4 1e5

Same particle states as bench_eval.py (common.make_state, same seeds), same kernel per
dimension (CubicSpline 1D, WendlandQuintic = Wendland C2 2D, WendlandQuinticC4 3D, all
support 2h), same equations, evaluated with pysph.tools.sph_evaluator.SPHEvaluator
(Cython backend, LinkedListNNPS, open domain):

  group 1: SummationDensity + ContinuityEquation      rho, drho_dt (= arho)
  group 2: PolytropeEOS                                P = K rho^gamma, energy
  group 3: PressureGradient (+ du_dt in post_loop)     a = -sum m_j (P_i/rho_i^2 + P_j/rho_j^2) grad W

(The generated code's a uses W'(r, h_i) and W'(r, h_j); PySPH uses W'(r, (h_i+h_j)/2);
with the uniform h used here these are the same.)

One "particle-step" = nnps.update() + evaluate() for all particles: the neighbour
structure is rebuilt each time, as the generated code rebuilds its cell list per call.
Threads: each thread count runs in a child process with OMP_NUM_THREADS set and
compyle's use_openmp on (for > 1).  Prints a table, or one JSON line with --json.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # benchmarks/common.py (numpy + ctypes only)

import common  # noqa: E402
import numpy as np  # noqa: E402

try:  # PySPH translates these methods to Cython: module level, one-line statements
    from pysph.sph.equation import Equation
except ImportError:  # imported outside the venv: only the docs/argparse are usable
    Equation = object


class PolytropeEOS(Equation):
    def __init__(self, dest, sources, K, gamma):
        self.K = K
        self.gamma = gamma
        super().__init__(dest, sources)

    def initialize(self, d_idx, d_rho, d_p, d_e, d_m, d_u, d_v, d_w):
        rho = d_rho[d_idx]
        p = self.K * pow(rho, self.gamma)
        d_p[d_idx] = p
        v2 = d_u[d_idx] * d_u[d_idx] + d_v[d_idx] * d_v[d_idx] + d_w[d_idx] * d_w[d_idx]
        d_e[d_idx] = d_m[d_idx] * (0.5 * v2 + p / ((self.gamma - 1.0) * rho))


class PressureGradient(Equation):
    def initialize(self, d_idx, d_au, d_av, d_aw):
        d_au[d_idx] = 0.0
        d_av[d_idx] = 0.0
        d_aw[d_idx] = 0.0

    def loop(self, d_idx, s_idx, d_rho, d_p, s_rho, s_p, s_m, d_au, d_av, d_aw, DWIJ):
        tmp = d_p[d_idx] / (d_rho[d_idx] * d_rho[d_idx]) + s_p[s_idx] / (s_rho[s_idx] * s_rho[s_idx])
        d_au[d_idx] += -s_m[s_idx] * tmp * DWIJ[0]
        d_av[d_idx] += -s_m[s_idx] * tmp * DWIJ[1]
        d_aw[d_idx] += -s_m[s_idx] * tmp * DWIJ[2]

    def post_loop(self, d_idx, d_rho, d_p, d_arho, d_ae):
        d_ae[d_idx] = d_p[d_idx] / (d_rho[d_idx] * d_rho[d_idx]) * d_arho[d_idx]


def build_equations(K, gamma):
    from pysph.sph.basic_equations import ContinuityEquation, SummationDensity
    from pysph.sph.equation import Group

    return [
        Group(equations=[SummationDensity("fluid", ["fluid"]),
                         ContinuityEquation("fluid", ["fluid"])]),
        Group(equations=[PolytropeEOS("fluid", None, K=K, gamma=gamma)]),
        Group(equations=[PressureGradient("fluid", ["fluid"])]),
    ]


def kernel_for(dim):
    from pysph.base.kernels import CubicSpline, WendlandQuintic, WendlandQuinticC4

    name = common.KERNEL_OF_DIM[dim]
    return {"cubic_spline": CubicSpline, "wendland_c2": WendlandQuintic,
            "wendland_c4": WendlandQuinticC4}[name](dim=dim)


def run_one(dim, n_target, repeat):
    from pysph.base.utils import get_particle_array_wcsph
    from pysph.tools.sph_evaluator import SPHEvaluator

    x, v, m, h = common.make_state(dim, n_target, seed=dim)
    n = len(m)
    cols = {}
    for k, ax in enumerate("xyz"[:dim]):
        cols[ax] = x[:, k].copy()
        cols["uvw"[k]] = v[:, k].copy()
    pa = get_particle_array_wcsph(name="fluid", m=m, h=h, rho=np.ones(n), **cols)
    pa.add_property("e")
    pa.add_property("ae")
    t0 = time.perf_counter()
    ev = SPHEvaluator(arrays=[pa], equations=build_equations(common.K_POLY, common.GAMMA),
                      dim=dim, kernel=kernel_for(dim))
    setup_s = time.perf_counter() - t0

    def step():
        ev.update()
        ev.evaluate()

    step()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        step()
        times.append(time.perf_counter() - t0)
    med = statistics.median(times)
    a = np.stack([pa.au, pa.av, pa.aw][:dim], axis=1)
    row = {"dim": dim, "n": n, "median_s": med, "min_s": min(times), "repeat": repeat,
           "us_per_particle": med / n * 1e6, "setup_compile_s": setup_s}
    try:  # sanity: same numbers as the hand-written baseline?
        ref = common.Baseline(dim).evaluate(x, v, m, h)
        got = {"rho": pa.rho, "a": a, "drho_dt": pa.arho, "pressure": pa.p,
               "du_dt": pa.ae, "energy": pa.e}
        errs = common.compare(ref, got)
        row["rho_relerr_vs_baseline"] = errs["rho"]
        row["relerr_vs_baseline"] = errs
    except Exception as exc:  # noqa: BLE001
        row["baseline_error"] = repr(exc)
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dims", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--sizes", type=float, nargs="+", default=[1e3, 1e4, 1e5])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--child", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    import pysph

    if args.child is not None:  # one thread count, configured before anything compiles
        from compyle.config import get_config

        get_config().use_openmp = args.child > 1
        rows = []
        for d in args.dims:
            for s in args.sizes:
                r = run_one(d, int(s), args.repeat)
                r["threads"] = args.child
                r["openmp"] = args.child > 1
                rows.append(r)
                print(f"# pysph {d}D N={r['n']} thr={args.child}: {r['us_per_particle']:.3f} us/particle",
                      file=sys.stderr, flush=True)
        print(json.dumps(rows))
        return 0

    rows = []
    for t in args.threads:
        env = dict(os.environ, OMP_NUM_THREADS=str(t))
        cmd = [sys.executable, __file__, "--child", str(t), "--repeat", str(args.repeat),
               "--dims", *map(str, args.dims), "--sizes", *map(str, args.sizes)]
        p = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, text=True)
        if p.returncode != 0:
            raise SystemExit(f"bench_pysph child failed (threads={t})")
        rows += json.loads(p.stdout.strip().splitlines()[-1])
    out = {"pysph_version": pysph.__version__, "rows": rows}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"PySPH {pysph.__version__}")
        print(f"{'dim':>3} {'N':>8} {'thr':>3} {'median ms':>10} {'us/part':>8} {'rho relerr':>10}")
        for r in rows:
            print(f"{r['dim']:>3} {r['n']:>8} {r['threads']:>3} {r['median_s'] * 1e3:>10.3f} "
                  f"{r['us_per_particle']:>8.3f} {r.get('rho_relerr_vs_baseline', float('nan')):>10.1e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
