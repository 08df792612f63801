#!/usr/bin/env python
"""Adaptive h over fixed h per step, the two timed in alternating rounds.

    python benchmarks/adaptive_ratio.py --dims 1 2 3 --sizes 1e4 1e5 [--h-tolerance 1e-4]

bench_step.py times the fixed-h rows, then the adaptive ones: on a shared machine a
slow spell that hits one and not the other moves their ratio by 1.5x (two runs of it
ten minutes apart: 3D, 1e5, 1.74 and 2.55).  Here both models are built (bench_step's
models and state, the periodic box), and each round times one evaluation and one call
of k steps of each (Integrator.advance from the same state, in cell order), so that a
slow spell hits both; the ratio is the median of the rounds' ratios.  Prints medians
(µs per particle) and adaptive / fixed; writes benchmarks/results/adaptive_ratio.json.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import dataclasses
import json
import statistics
import sys
import time

import bench_step
import common
import numpy as np


def timers(model, x, v, m, h, threads, tolerance):
    """(one evaluation, k steps) of the model on the state, each returning seconds."""
    from lagrange2c.run.runtime import Integrator, particle_state

    compiled = model.compiled
    tol = tolerance if model.equations.adaptive else None
    cols = particle_state(model.equations, x, v, m, h)
    if model.equations.adaptive:  # from converged h, as every step after the first
        cols["h"] = compiled.evaluate_columns(cols, threads=threads, h_tolerance=tol)["h"]
    outs = {a.name: np.empty(len(m)) for a in model.equations.arrays_with_role("output")}
    inout = [a.name for a in model.equations.arrays_with_role("inout")]

    def evaluation():
        t0 = time.perf_counter()
        compiled.evaluate_columns(cols, threads=threads, h_tolerance=tol,
                                  outputs=dict(outs, **{name: cols[name].copy() for name in inout}))
        return time.perf_counter() - t0

    def steps(k):
        integ = Integrator(compiled, cols, threads=threads, h_tolerance=tol)
        integ.advance(0.0)  # the first evaluation and the sort
        t0 = time.perf_counter()
        integ.advance(np.inf, max_steps=k)
        return (time.perf_counter() - t0) / k

    return evaluation, steps


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dims", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--sizes", type=float, nargs="+", default=[1e4, 1e5])
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--steps", type=int, default=5, help="steps per timed call")
    ap.add_argument("--h-tolerance", type=float, default=None,
                    help="the adaptive solve's tolerance (default: the spec's 1e-8)")
    ap.add_argument("--vector", action="store_true",
                    help="the adaptive model with [codegen] vector = true (the default only in 3D)")
    ap.add_argument("--out", default=str(common.RESULTS_DIR / "adaptive_ratio.json"))
    args = ap.parse_args(argv)
    rows = []
    print(f"{'dim':>3} {'N':>8} {'fixed eval':>10} {'adapt eval':>10} {'ratio':>6} "
          f"{'fixed step':>10} {'adapt step':>10} {'ratio':>6}   (us per particle, medians of {args.rounds} rounds)")
    for d in args.dims:
        built = bench_step.models(d, periodic=True)
        if args.vector:
            from lagrange2c.api import Model

            built["adaptive"] = Model(dataclasses.replace(built["adaptive"].spec, vector=True))
        for n_target in args.sizes:
            x, v, m, h = common.make_state(d, n_target, seed=d)
            n = len(m)
            fns = {mode: timers(model, x, v, m, h, 1, args.h_tolerance) for mode, model in built.items()}
            for evaluation, steps in fns.values():  # warm-up
                evaluation()
                steps(1)
            t = {mode: {"eval": [], "step": []} for mode in fns}
            for _ in range(args.rounds):
                for mode, (evaluation, steps) in fns.items():
                    t[mode]["eval"].append(evaluation())
                    t[mode]["step"].append(steps(args.steps))
            row = dict(dim=d, n=n, h_tolerance=args.h_tolerance, rounds=args.rounds,
                       adaptive_vector=built["adaptive"].spec.vector)
            for q in ("eval", "step"):
                for mode in fns:
                    row[f"{mode}_{q}_us_per_particle"] = statistics.median(t[mode][q]) / n * 1e6
                row[f"adaptive_over_fixed_{q}"] = statistics.median(
                    a / f for a, f in zip(t["adaptive"][q], t["fixed"][q]))
            rows.append(row)
            print(f"{d:>3} {n:>8} {row['fixed_eval_us_per_particle']:>10.3f} "
                  f"{row['adaptive_eval_us_per_particle']:>10.3f} {row['adaptive_over_fixed_eval']:>6.2f} "
                  f"{row['fixed_step_us_per_particle']:>10.3f} {row['adaptive_step_us_per_particle']:>10.3f} "
                  f"{row['adaptive_over_fixed_step']:>6.2f}", flush=True)
    path = common.pathlib.Path(args.out)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"machine": common.machine_info(), "args": vars(args), "rows": rows}, indent=1))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
