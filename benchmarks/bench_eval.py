#!/usr/bin/env python
"""Evaluation speed: lagrange2c-generated C vs a hand-written C baseline vs NumPy.

    python benchmarks/bench_eval.py --quick        # N up to 1e5, ~2 minutes on 2 cores
    python benchmarks/bench_eval.py                # N up to 1e6
    python benchmarks/bench_eval.py --pysph        # also run benchmarks/pysph/bench_pysph.py

For each dimension (examples/polytrope_{1,2,3}d.toml, fixed h) and N, one
particle state (perturbed lattice, shuffled unless --order lattice|cells, h = 1.3 dx)
is evaluated by

* gen:   model.compiled.evaluate_columns(cols, threads, outputs)  (the C call alone; columns
         pre-validated, outputs pre-allocated as for base)
* base:  benchmarks/baseline/sph_baseline.c via ctypes   (outputs pre-allocated)
* once:  the same spec with [codegen] pair_loop = "once" (each pair visited once)
* numpy: common.numpy_evaluate (single-threaded; only up to --numpy-max)

First the results are checked to agree (max|diff|/max|ref| <= 1e-10 for rho, a and the
other outputs); then each is timed (1 warm-up call, then >= --repeat calls, median).
Interactions = ordered pairs i != j with r_ij < 2 h_i (each evaluation visits them
in the density pass and again in the force pass).

Writes benchmarks/results/eval.json and, if matplotlib imports, eval.png.
"""

from __future__ import annotations

import os

# numpy's BLAS threads would spin on the cores being timed
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import math
import statistics
import subprocess
import sys
import time

import common
import numpy as np
from common import Baseline, compare, make_state, numpy_evaluate

TOL = 1e-10


def timeit(fn, repeat, min_time=0.25, max_repeat=50):
    return timeit_rounds({"only": fn}, repeat, min_time, max_repeat)["only"]


def timeit_rounds(fns, repeat, min_time=0.25, max_repeat=50):
    """Time several implementations in alternating rounds (one call of each per round),
    so a slow spell of a shared machine hits all of them alike; also the median over
    rounds of each one's time relative to the first (``ratio``).  The order rotates
    from round to round: whoever runs right after another finds the inputs in cache."""
    for fn in fns.values():
        fn()  # warm-up (page faults, OpenMP thread start)
    times = {k: [] for k in fns}
    names = list(fns)

    def one_round():
        start = len(times[names[0]]) % len(names)
        for k in names[start:] + names[:start]:
            t0 = time.perf_counter()
            fns[k]()
            times[k].append(time.perf_counter() - t0)
    one_round()
    first = sum(t[0] for t in times.values())
    for _ in range(max(repeat, min(max_repeat, int(min_time / max(first, 1e-9)))) - 1):
        one_round()
    ref = times[next(iter(fns))]
    return {k: {"median": statistics.median(t), "min": min(t), "max": max(t), "repeat": len(t),
                "ratio": statistics.median(a / b for a, b in zip(t, ref))}
            for k, t in times.items()}


def run_pysph(args, sizes, gen_by_key):
    py = common.HERE / ".venv-pysph" / "bin" / "python"
    script = common.HERE / "pysph" / "bench_pysph.py"
    if not py.exists():
        print(f"\n--pysph: {py} not found; run `bash benchmarks/pysph/setup_pysph.sh` first "
              "(see benchmarks/README.md)")
        return {"error": "venv missing"}
    dims = [d for d in args.dims if d in (1, 2, 3)]
    cmd = [str(py), str(script), "--json", "--repeat", str(args.repeat),
           "--dims", *map(str, dims), "--sizes", *map(str, [n for n in sizes if n <= args.pysph_max]),
           "--threads", *map(str, args.threads)]
    print("\n" + " ".join(cmd))
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        print(proc.stdout[-3000:], proc.stderr[-3000:])
        return {"error": proc.stderr[-3000:]}
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    print(f"\nPySPH {res.get('pysph_version')} (SPHEvaluator: SummationDensity + EOS + "
          "Continuity + pressure-gradient momentum, same kernel/state; includes NNPS update)")
    print(f"{'dim':>3} {'N':>8} {'thr':>3} {'pysph us/p':>11} {'gen us/p':>9} {'gen/pysph':>9} "
          f"{'rho relerr':>10}")
    for r in res["rows"]:
        g = gen_by_key.get((r["dim"], r["n"], r["threads"]))
        r["gen_over_pysph"] = g / r["us_per_particle"] if g else None
        print(f"{r['dim']:>3} {r['n']:>8} {r['threads']:>3} {r['us_per_particle']:>11.3f} "
              f"{(g or math.nan):>9.3f} {(r['gen_over_pysph'] or math.nan):>9.3f} "
              f"{r.get('rho_relerr_vs_baseline', math.nan):>10.1e}")
    return res


def plot(rows, path):
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib not importable: skipping the plot (pip install matplotlib)")
        return None
    dims = sorted({r["dim"] for r in rows})
    fig, axes = plt.subplots(1, len(dims), figsize=(5 * len(dims), 4), squeeze=False)
    styles = {"gen": "-o", "once": "-.d", "base": "--s", "numpy": ":^"}
    for ax, d in zip(axes[0], dims):
        for impl in ("gen", "once", "base", "numpy"):
            for thr in sorted({r["threads"] for r in rows}):
                pts = sorted((r["n"], r["us_per_particle"]) for r in rows
                             if r["dim"] == d and r["impl"] == impl and r["threads"] == thr)
                if pts:
                    ax.plot(*zip(*pts), styles[impl], label=f"{impl} {thr}t")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("N particles")
        ax.set_ylabel("time per particle per evaluation [us]")
        ax.set_title(f"{d}D ({common.KERNEL_OF_DIM[d]})")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    print(f"wrote {path}")
    return str(path)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="stop at N = 1e5")
    ap.add_argument("--dims", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--sizes", type=float, nargs="+", default=None,
                    help="target N values (default 1e3 1e4 1e5 [1e6])")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--numpy-max", type=float, default=1e5)
    ap.add_argument("--order", choices=("shuffled", "lattice", "cells"), default="shuffled",
                    help="memory order of the particles: shuffled (as after many steps "
                         "without reordering), lattice, or cells (the order a run keeps: "
                         "CompiledModel.cell_order)")
    ap.add_argument("--no-shuffle", action="store_const", const="lattice", dest="order",
                    help="the same as --order lattice")
    ap.add_argument("--keep-heap", action="store_true",
                    help="glibc: allocations of any size come from the heap, which is never "
                         "trimmed (mallopt), so the baseline's per-call buffers are not faulted "
                         "in again on each call: a control for gen's workspace")
    ap.add_argument("--pysph", action="store_true", help="run benchmarks/pysph/bench_pysph.py in its venv")
    ap.add_argument("--pysph-max", type=float, default=1e5)
    ap.add_argument("--out", default=str(common.RESULTS_DIR / "eval.json"))
    args = ap.parse_args(argv)
    if args.repeat < 5:
        ap.error("--repeat must be >= 5")
    sizes = [int(s) for s in (args.sizes or ([1e3, 1e4, 1e5] + ([] if args.quick else [1e6])))]
    args.repeat = max(args.repeat, 5)
    if args.keep_heap:
        common.keep_heap()

    from lagrange2c.api import load, loads
    from lagrange2c.run.runtime import particle_state

    info = common.machine_info()
    print(f"machine: {info['cpu']}, {info['cores']} cores; {info['cc']}; numpy {info['numpy']}")
    rows, checks = [], []
    ok = True
    t_start = time.perf_counter()
    hdr = (f"{'dim':>3} {'N':>8} {'thr':>3} {'impl':>5} {'median ms':>10} {'us/part':>8} "
           f"{'Mint/s':>8} {'gen/base':>8} {'gen/numpy':>9}")
    for d in args.dims:
        kernel = common.kernel_of_spec(d)
        model = load(str(common.SPECS[d]))
        t0 = time.perf_counter()
        model.compile()
        compile_s = time.perf_counter() - t0
        once = loads(common.SPECS[d].read_text() + '\n[codegen]\npair_loop = "once"\n',
                     source=str(common.SPECS[d]))
        once.compile()
        base = Baseline(d, kernel)
        print(f"\n{d}D: {common.SPECS[d].name} kernel={kernel} (compile/cache load {compile_s:.2f}s)")
        print(hdr)
        for n_target in sizes:
            x, v, m, h = make_state(d, n_target, seed=d, shuffle=args.order == "shuffled")
            if args.order == "cells":
                perm = model.compiled.cell_order(particle_state(model.equations, x, v, m, h))
                if perm is not None:
                    x, v, m, h = x[perm], v[perm], m[perm], h[perm]
            n = len(m)
            pairs = base.count_pairs(x, h, threads=max(args.threads))
            cols = particle_state(model.equations, x, v, m, h)
            base_call = base.prepare(x, v, m, h)
            # --- agreement first (so the comparison is of the same work)
            ref = {k: a.copy() for k, a in base_call(1).items()}
            gen_out = model.compiled.collect(cols, model.compiled.evaluate_columns(cols, threads=1))
            err = compare(ref, gen_out)
            err2 = compare(ref, model.compiled.collect(
                cols, model.compiled.evaluate_columns(cols, threads=max(args.threads))))
            chk = {"dim": d, "n": n, "gen_vs_base": err, "gen_vs_base_threads": err2,
                   "once_vs_base_threads": compare(ref, once.compiled.collect(
                       cols, once.compiled.evaluate_columns(cols, threads=max(args.threads))))}
            run_numpy = n <= args.numpy_max
            if run_numpy:
                chk["numpy_vs_base"] = compare(ref, numpy_evaluate(x, v, m, h, kernel))
            bad = {f"{k}/{f}": e for k in ("gen_vs_base", "gen_vs_base_threads",
                                           "once_vs_base_threads", "numpy_vs_base")
                   for f, e in chk.get(k, {}).items() if not e <= TOL}
            chk["ok"] = not bad
            checks.append(chk)
            if bad:
                ok = False
                print(f"  !! {d}D N={n}: results disagree beyond {TOL}: {bad}")
            # --- timing (outputs allocated beforehand, as for base)
            gen_outputs = {a.name: np.empty(n) for a in model.equations.arrays_with_role("output")}
            res = {}
            for thr in args.threads:
                rounds = timeit_rounds({
                    "base": lambda: base_call(thr),
                    "gen": lambda: model.compiled.evaluate_columns(cols, threads=thr,
                                                                   outputs=gen_outputs),
                    "once": lambda: once.compiled.evaluate_columns(cols, threads=thr,
                                                                   outputs=gen_outputs)},
                    args.repeat)
                for impl, t in rounds.items():
                    res[(impl, thr)] = t
            if run_numpy:
                res[("numpy", 1)] = timeit(lambda: numpy_evaluate(x, v, m, h, kernel), args.repeat,
                                           min_time=0.0)
            for thr in args.threads:
                for impl in ("gen", "once", "base", "numpy"):
                    if (impl, thr) not in res:
                        continue
                    t = res[(impl, thr)]
                    row = {"dim": d, "kernel": kernel, "n": n, "threads": thr, "impl": impl,
                           "pairs": pairs, "neighbours_per_particle": pairs / n,
                           "median_s": t["median"], "min_s": t["min"], "max_s": t["max"],
                           "repeat": t["repeat"], "us_per_particle": t["median"] / n * 1e6,
                           "interactions_per_s": pairs / t["median"]}
                    if impl in ("gen", "once"):
                        # median over alternating rounds of (this call / base's call)
                        row["gen_over_base"] = t["ratio"]
                        row["gen_over_base_of_medians"] = t["median"] / res[("base", thr)]["median"]
                        if ("numpy", 1) in res:
                            row["gen_over_numpy"] = t["median"] / res[("numpy", 1)]["median"]
                    rows.append(row)
                    gb = f"{row['gen_over_base']:8.3f}" if "gen_over_base" in row else " " * 8
                    gn = f"{row['gen_over_numpy']:9.4f}" if "gen_over_numpy" in row else " " * 9
                    print(f"{d:>3} {n:>8} {thr:>3} {impl:>5} {t['median'] * 1e3:>10.3f} "
                          f"{row['us_per_particle']:>8.3f} {row['interactions_per_s'] / 1e6:>8.1f} "
                          f"{gb} {gn}", flush=True)
            for thr in args.threads[1:]:
                for impl in ("gen", "once", "base"):
                    s = res[(impl, args.threads[0])]["median"] / res[(impl, thr)]["median"]
                    print(f"    speed-up {impl} {args.threads[0]}->{thr} threads: {s:.2f}x")
    print(f"\nagreement (max|diff|/max|ref| <= {TOL}): {'OK' if ok else 'FAILED'}; "
          f"total {time.perf_counter() - t_start:.0f}s")

    out = {"machine": info, "args": vars(args), "tolerance": TOL, "checks": checks, "rows": rows,
           "h_over_dx": common.H_OVER_DX, "shuffled": args.order == "shuffled", "order": args.order,
           "baseline_cflags": common.BASELINE_CFLAGS}
    if args.pysph:
        gen_by_key = {(r["dim"], r["n"], r["threads"]): r["us_per_particle"]
                      for r in rows if r["impl"] == "gen"}
        out["pysph"] = run_pysph(args, sizes, gen_by_key)
    path = common.pathlib.Path(args.out)
    path.parent.mkdir(parents=True, exist_ok=True)
    out["plot"] = plot(rows, path.with_suffix(".png"))
    path.write_text(json.dumps(out, indent=1))
    print(f"wrote {path}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
