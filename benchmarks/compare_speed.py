#!/usr/bin/env python
"""Evaluation speed of the emitted C at a ref against this tree, in one process.

    python benchmarks/compare_speed.py                      # polytrope 1D/2D/3D, N = 1e5
    python benchmarks/compare_speed.py --ref HEAD~1 --sizes 1e4 1e5 --threads 1 2

Both builds (the JIT's flags) evaluate bench_eval's state (shuffled perturbed
lattice) in alternating rounds: the medians and the median of the per-round ratio
new / old are printed.  With one thread the clock is the process's CPU time, which a
shared machine's other jobs perturb far less than the wall clock (they still share
the caches); with more, the wall clock.  A ratio within a few percent of 1 is noise.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import statistics  # noqa: E402
import time  # noqa: E402

from common import make_state  # noqa: E402
from compare_emitted import ROOT, emit_at  # noqa: E402


def alternating(fns, repeat, clock):
    """{name: (median seconds, median ratio to the first)}, one call of each per round,
    the order alternating (whoever runs second finds the inputs in cache)."""
    for fn in fns.values():
        fn()  # warm-up (page faults, OpenMP threads)
    names, times = list(fns), {k: [] for k in fns}
    for r in range(repeat):
        for k in (names if r % 2 == 0 else names[::-1]):
            t0 = clock()
            fns[k]()
            times[k].append(clock() - t0)
    ref = times[names[0]]
    return {k: (statistics.median(t), statistics.median(a / b for a, b in zip(t, ref)))
            for k, t in times.items()}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ref", default="main")
    ap.add_argument("--models", nargs="+", default=["polytrope_1d", "polytrope_2d", "polytrope_3d"])
    ap.add_argument("--sizes", nargs="+", type=float, default=[1e5])
    ap.add_argument("--threads", nargs="+", type=int, default=[1])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args(argv)

    from lagrange2c.api import load
    from lagrange2c.run.jit import build
    from lagrange2c.run.runtime import CompiledModel, particle_state

    specs = {m: ("spec", (ROOT / "examples" / f"{m}.toml").read_text(), f"examples/{m}.toml")
             for m in args.models}
    old_emitted = emit_at(args.ref, specs)
    print(f"{'model':24} {'N':>8} {'thr':>3} {'old ms':>9} {'new ms':>9} {'new/old':>8}")
    for name in args.models:
        new = load(ROOT / "examples" / f"{name}.toml")
        old = CompiledModel(new.equations, build(f"{name}_old", old_emitted[name]["files"], old_emitted[name]["cdef"],
                                                 main=f"{name}.c"))
        for size in args.sizes:
            x, v, m, h = make_state(new.dimension, int(size))
            cols = particle_state(new.equations, x, v, m, h)
            for threads in args.threads:
                out_old, out_new = ({a.name: cols["m"] * 0.0 for a in new.equations.arrays_with_role("output")}
                                    for _ in range(2))
                t = alternating({
                    "old": lambda: old.evaluate_columns(cols, threads=threads, outputs=out_old),
                    "new": lambda: new.compiled.evaluate_columns(cols, threads=threads, outputs=out_new),
                }, args.repeat, time.process_time if threads == 1 else time.perf_counter)
                print(f"{name:24} {len(m):8d} {threads:3d} {t['old'][0] * 1e3:9.2f} "
                      f"{t['new'][0] * 1e3:9.2f} {t['new'][1]:8.3f}", flush=True)


if __name__ == "__main__":
    main()
