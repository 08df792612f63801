#!/usr/bin/env python
"""Time per evaluation and per time step, fixed and adaptive h, N = 1e3 .. 1e6.

    python benchmarks/bench_step.py --quick     # N up to 1e5 (~3 minutes on 2 cores)
    python benchmarks/bench_step.py             # N up to 1e6

For each dimension, the example polytrope (examples/polytrope_{1,2,3}d.toml) is built
twice, with fixed and with adaptive smoothing (the same spec with [smoothing] mode =
"adaptive", eta = 1.3), each with the leapfrog integrator.  On the benchmark state
(benchmarks/common.make_state: jittered lattice, shuffled, h = 1.3 dx) it times

* eval: one evaluation (evaluate_columns, outputs preallocated; adaptive h starts from
  the converged h of a first evaluation, as in every step after the first);
* step: one kick-drift-kick step in C (Integrator.advance, k steps per call, so
  Python is not in the loop), which includes an evaluation.  The step is the
  integrator's own (Courant 0.3 and the force criterion, a reduction over the
  particles each step), as in a run: particles then move the same fraction of h per
  step at every N.  (A fixed dt moves them further per h as N grows in 1D, so the h
  solve needs more Newton sweeps at large N: that measured the benchmark, not the
  code.)  Each timed call starts from the same state, put in cell order by the
  Integrator beforehand, as in a run (the sort, every 16 steps, is timed apart:
  "sort us/p"); "shuffled" is the same with that switched off, the particles left
  shuffled.  Every step's evaluation reuses the Integrator's workspace;

With --periodic the state's unit cube is a periodic box: no open boundary, whose free
surface expands and spreads h (at small N a large share of the particles is near it),
so what grows with N is the code's cost alone (interactions are then counted without
the wrap, slightly fewer than the periodic pairs).

It prints µs per particle, interactions per second (ordered pairs within 2 h_i),
the ratios step/eval and adaptive/fixed (same run), and how the time per particle
grows from the smallest to the largest N (O(N) means a ratio near 1).
Writes benchmarks/results/step.json.
"""

from __future__ import annotations

import os

# numpy's BLAS threads would spin on the cores being timed
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import dataclasses
import json
import statistics
import sys
import time

import common
import numpy as np
from common import Baseline, make_state

ADAPTIVE = '[smoothing]\nmode = "adaptive"\neta = 1.3\ntolerance = 1e-8\n'


def models(dim, periodic=False):
    from lagrange2c.api import Model, loads
    from lagrange2c.ir.model import Simulation

    text = common.SPECS[dim].read_text()
    if periodic:  # the state's unit cube as a periodic box: no free surface anywhere
        assert "[box]" not in text
        text += f"\n[box]\nsize = {[1.0] * dim}\nperiodic = true\n"
    assert '[smoothing]\nmode = "fixed"' in text
    out = {}
    for mode, body in (("fixed", text), ("adaptive", text.replace('[smoothing]\nmode = "fixed"\n',
                                                                  ADAPTIVE))):
        spec = loads(body, source=str(common.SPECS[dim])).spec
        out[mode] = Model(dataclasses.replace(spec, simulation=Simulation()))
    return out


def median_time(fn, calls):
    fn()
    times = []
    for _ in range(calls):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="stop at N = 1e5")
    ap.add_argument("--dims", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--sizes", type=float, nargs="+", default=None)
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--periodic", action="store_true",
                    help="the same state in a periodic unit box: no open boundary, whose free "
                         "surface spreads h (and so the adaptive h solve) at small N")
    ap.add_argument("--h-tolerance", type=float, default=None,
                    help="the adaptive h solve's relative tolerance in the steps and evaluations "
                         "(default: the spec's 1e-8; SWIFT's and Phantom's default is 1e-4)")
    ap.add_argument("--out", default=str(common.RESULTS_DIR / "step.json"))
    args = ap.parse_args(argv)
    sizes = [int(s) for s in (args.sizes or ([1e3, 1e4, 1e5] + ([] if args.quick else [1e6])))]

    from lagrange2c.run.runtime import Integrator, particle_state

    rows = []
    print(f"{'dim':>3} {'smoothing':>9} {'N':>8} {'thr':>3} {'eval us/p':>9} {'step us/p':>9} "
          f"{'Mint/s':>7} {'step/eval':>9} {'adapt/fixed':>11} {'shuffled us/p':>13} {'sorted/shuf':>11} "
          f"{'sort us/p':>9}")
    for d in args.dims:
        built = models(d, args.periodic)
        base = Baseline(d, common.kernel_of_spec(d))
        for n_target in sizes:
            x, v, m, h = make_state(d, n_target, seed=d)
            n = len(m)
            pairs = base.count_pairs(x, h, threads=max(args.threads))
            for thr in args.threads:
                fixed_step = None
                for mode, model in built.items():
                    compiled = model.compiled
                    cols = particle_state(model.equations, x, v, m, h)
                    tol = args.h_tolerance if model.equations.adaptive else None
                    if model.equations.adaptive:  # start from converged h, as every step after the first
                        cols["h"] = compiled.evaluate_columns(cols, threads=thr, h_tolerance=tol)["h"]
                    outs = {a.name: np.empty(n) for a in model.equations.arrays_with_role("output")}
                    t_eval = median_time(lambda: compiled.evaluate_columns(
                        cols, threads=thr, h_tolerance=tol, outputs=dict(outs, **{a.name: cols[a.name].copy()
                                                                 for a in model.equations.arrays_with_role("inout")})),
                        args.repeat)
                    k = min(20, max(2, int(0.5 / max(t_eval, 1e-6))))

                    def step_time(keep_cell_order):
                        times = []
                        for _ in range(max(3, args.repeat // 2)):
                            integ = Integrator(compiled, cols, threads=thr, h_tolerance=tol)
                            integ.keep_cell_order = keep_cell_order
                            integ.advance(0.0)  # the first evaluation (and the sort)
                            t0 = time.perf_counter()
                            integ.advance(np.inf, max_steps=k)
                            times.append((time.perf_counter() - t0) / k)
                        return statistics.median(times)
                    t_step = step_time(True)  # particles in cell order, as run_scene keeps them
                    t_step_shuffled = step_time(False)  # left in the shuffled order

                    def sort():  # what Integrator does every 16 steps: the order, then every array
                        order = compiled.cell_order(cols)
                        return None if order is None else [a[order] for a in cols.values()]
                    t_sort = median_time(sort, 3)
                    if mode == "fixed":
                        fixed_step = t_step
                    row = dict(dim=d, smoothing=mode, n=n, threads=thr, pairs=pairs,
                               eval_s=t_eval, step_s=t_step, steps_per_call=k,
                               eval_us_per_particle=t_eval / n * 1e6,
                               step_us_per_particle=t_step / n * 1e6,
                               step_shuffled_us_per_particle=t_step_shuffled / n * 1e6,
                               sort_us_per_particle=t_sort / n * 1e6,
                               sorted_over_shuffled=t_step / t_step_shuffled,
                               interactions_per_s=pairs / t_eval, step_over_eval=t_step / t_eval,
                               adaptive_over_fixed=t_step / fixed_step if mode == "adaptive" else None)
                    rows.append(row)
                    af = f"{row['adaptive_over_fixed']:11.2f}" if row["adaptive_over_fixed"] else " " * 11
                    print(f"{d:>3} {mode:>9} {n:>8} {thr:>3} {row['eval_us_per_particle']:>9.3f} "
                          f"{row['step_us_per_particle']:>9.3f} {row['interactions_per_s'] / 1e6:>7.1f} "
                          f"{row['step_over_eval']:>9.2f} {af} {row['step_shuffled_us_per_particle']:>13.3f} "
                          f"{row['sorted_over_shuffled']:>11.2f} {row['sort_us_per_particle']:>9.3f}",
                          flush=True)
    print("\ngrowth of the time per particle and step from N >= 1e4 to the largest N "
          "(cell order kept; in brackets: left shuffled):")
    for d in args.dims:
        for mode in ("fixed", "adaptive"):
            for thr in args.threads:
                sel = sorted((r["n"], r["step_us_per_particle"], r["step_shuffled_us_per_particle"])
                             for r in rows if r["dim"] == d and r["smoothing"] == mode
                             and r["threads"] == thr and r["n"] >= 5000)
                if len(sel) > 1:
                    print(f"  {d}D {mode:>8} {thr} thread(s): {sel[0][1]:.3f} -> {sel[-1][1]:.3f} us"
                          f" ({sel[-1][1] / sel[0][1]:.2f}x from N = {sel[0][0]} to {sel[-1][0]}; "
                          f"[{sel[-1][2] / sel[0][2]:.2f}x])")
    path = common.pathlib.Path(args.out)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"machine": common.machine_info(), "args": vars(args), "rows": rows},
                               indent=1))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
