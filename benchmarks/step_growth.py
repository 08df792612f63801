#!/usr/bin/env python
"""Growth of the time per particle and step from N = 1e4 to 1e6, sizes interleaved.

    python benchmarks/step_growth.py --dim 3 [--adaptive] [--periodic] [--rounds 6]

bench_step.py times one size after the other, so a slow spell of this shared machine
during the large sizes reads as growth.  Here both states are built first and their
steps timed in alternating rounds (each from the same state, put in cell order by the
Integrator, the integrator's own time step); printed: the median µs per particle and
step at each N and their ratio.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # (BLAS threads would spin on the timed cores)

import argparse
import statistics
import sys
import time

import bench_step
import common
import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dim", type=int, default=3)
    ap.add_argument("--adaptive", action="store_true")
    ap.add_argument("--periodic", action="store_true")
    ap.add_argument("--rounds", type=int, default=6)
    args = ap.parse_args(argv)
    from lagrange2c.run.runtime import Integrator, particle_state

    model = bench_step.models(args.dim, args.periodic)["adaptive" if args.adaptive else "fixed"]
    compiled = model.compiled
    states = {}
    for n_target in (1e4, 1e6):
        x, v, m, h = common.make_state(args.dim, n_target, seed=args.dim)
        cols = particle_state(model.equations, x, v, m, h)
        if model.equations.adaptive:
            cols["h"] = compiled.evaluate_columns(cols)["h"]
        states[n_target] = cols
    times = {n: [] for n in states}
    for r in range(args.rounds):
        for n_target in (sorted(states) if r % 2 else sorted(states, reverse=True)):
            integ = Integrator(compiled, states[n_target])
            integ.advance(0.0)  # first evaluation and the sort, untimed
            k = 20 if n_target < 1e5 else 2
            t0 = time.perf_counter()
            integ.advance(np.inf, max_steps=k)
            times[n_target].append((time.perf_counter() - t0) / k / len(states[n_target]["m"]) * 1e6)
    small, large = (statistics.median(times[n]) for n in sorted(states))
    print(f"{args.dim}D {'adaptive' if args.adaptive else 'fixed'} h, "
          f"{'periodic' if args.periodic else 'open'}: {small:.3f} -> {large:.3f} us per particle "
          f"and step from N = 1e4 to 1e6 ({large / small:.2f}x; rounds: "
          + "; ".join(f"{n:.0e} " + " ".join(f"{t:.3f}" for t in times[n]) for n in sorted(states)) + ")")
    return 0


if __name__ == "__main__":
    sys.exit(main())
