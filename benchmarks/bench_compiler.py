#!/usr/bin/env python
"""Cost of the compiler itself, and peak memory of an evaluation.

    python benchmarks/bench_compiler.py            # 1D/2D/3D, cold x3, warm x5, memory at 1e5 and 1e6
    python benchmarks/bench_compiler.py --quick    # cold x1, memory at 1e5 only

cold   a fresh subprocess with a fresh, empty LAGRANGE2C_CACHE_DIR: time of each stage
       (import, load spec, derive, optimise (CSE), emit C, cc + cffi compile, first evaluate
       on 1000 particles).
warm   a second fresh subprocess on the now-populated cache: "load spec -> first
       evaluation" in-process (derivation and emission still run; only the compiled
       module is cached), and the subprocess wall time including interpreter start-up.
memory a subprocess builds the state at N, then resets the kernel's peak-RSS counter
       (/proc/self/clear_refs, 5) and evaluates once: peak RSS (VmHWM) minus RSS before
       evaluation, per particle; tracemalloc's peak is the Python/NumPy-side share
       (output arrays).  The same for the hand-written baseline ("base"), and a
       "none" run that evaluates nothing.  Fallback without clear_refs: ru_maxrss deltas.

Writes benchmarks/results/compiler.json.
"""

from __future__ import annotations

import os

# numpy's BLAS threads would spin on the cores being timed
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import common

CHILD_COLD = r"""
import json, sys, time
t0 = time.perf_counter()
sys.path.insert(0, {root!r})
import numpy as np
import lagrange2c
from lagrange2c.api import load
t_import = time.perf_counter()
model = load({spec!r})
t_load = time.perf_counter()
model.derivation
t_derive = time.perf_counter()
model.equations
t_opt = time.perf_counter()
src = model.source
t_emit = time.perf_counter()
model.compiled
t_compile = time.perf_counter()
rng = np.random.default_rng(0)
n, d = 1000, model.dimension
x = rng.random((n, d)); v = rng.random((n, d)); m = np.full(n, 1.0 / n); h = np.full(n, 0.05)
model.evaluate(x, v, m, h)
t_eval = time.perf_counter()
print(json.dumps({{"import": t_import - t0, "load_spec": t_load - t_import,
    "derive": t_derive - t_load, "optimise": t_opt - t_derive, "emit": t_emit - t_opt,
    "compile": t_compile - t_emit, "first_eval": t_eval - t_compile,
    "load_to_first_eval": t_eval - t_import, "was_cached": model.compiled.library.was_cached,
    "c_lines": src.source.count("\n")}}))
"""

CHILD_MEM = r"""
import json, sys, time, tracemalloc, resource
sys.path.insert(0, {root!r}); sys.path.insert(0, {bench!r})
import numpy as np
import common
from lagrange2c.api import load
from lagrange2c.run.runtime import particle_state

def status(key):
    for line in open("/proc/self/status"):
        if line.startswith(key + ":"):
            return int(line.split()[1]) * 1024
    return None

impl, d, n = {impl!r}, {dim}, {n}
model = load(str(common.SPECS[d]))
model.compiled
base = common.Baseline(d)
x, v, m, h = common.make_state(d, n, seed=d)
cols = particle_state(model.equations, x, v, m, h)
call = base.prepare(x, v, m, h)
xs, vs, ms, hs = common.make_state(d, 1000, seed=1)  # load/touch everything once
model.compiled.evaluate_columns(particle_state(model.equations, xs, vs, ms, hs))
base.evaluate(xs, vs, ms, hs)
n = len(m)
rss_before = status("VmRSS")
try:
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")
    method = "VmHWM after clear_refs"
except OSError:
    method = "ru_maxrss"
maxrss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
tracemalloc.start()
if impl == "gen":
    out = model.compiled.evaluate_columns(cols, threads=1)
elif impl == "base":
    out = call(1)
elif impl == "numpy":
    out = common.numpy_evaluate(x, v, m, h, common.KERNEL_OF_DIM[d])
_, py_peak = tracemalloc.get_traced_memory()
tracemalloc.stop()
peak = status("VmHWM") if method.startswith("VmHWM") else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
base_level = rss_before if method.startswith("VmHWM") else maxrss_before
print(json.dumps({{"impl": impl, "dim": d, "n": n, "method": method, "rss_before": rss_before,
    "peak": peak, "delta_bytes": peak - base_level, "bytes_per_particle": (peak - base_level) / n,
    "tracemalloc_peak_per_particle": py_peak / n,
    "input_state_bytes_per_particle": (2 * d + 2) * 8}}))
"""


def child(code, env=None):
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise RuntimeError(p.stderr[-3000:])
    out = json.loads(p.stdout.strip().splitlines()[-1])
    out["process_wall"] = wall
    return out


def med(runs, key):
    return statistics.median(r[key] for r in runs)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--dims", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--cold", type=int, default=None, help="cold repeats (default 3, quick 1)")
    ap.add_argument("--warm", type=int, default=5)
    ap.add_argument("--mem-sizes", type=float, nargs="+", default=None)
    ap.add_argument("--out", default=str(common.RESULTS_DIR / "compiler.json"))
    args = ap.parse_args(argv)
    ncold = args.cold or (1 if args.quick else 3)
    mem_sizes = [int(s) for s in (args.mem_sizes or ([1e5] if args.quick else [1e5, 1e6]))]
    root, bench = str(common.ROOT), str(common.HERE)
    result = {"machine": common.machine_info(), "cold": {}, "warm": {}, "memory": []}
    stages = ["import", "load_spec", "derive", "optimise", "emit", "compile", "first_eval"]

    print(f"{'dim':>3} {'phase':>5} " + " ".join(f"{s:>10}" for s in stages)
          + f" {'load->eval':>10} {'process':>8}  (seconds, medians)")
    for d in args.dims:
        code = CHILD_COLD.format(root=root, spec=str(common.SPECS[d]))
        cold_runs, warm_runs = [], []
        with tempfile.TemporaryDirectory(prefix="l2c-bench-cache-") as tmp:
            for k in range(ncold):
                cache = os.path.join(tmp, f"cold{k}")
                env = dict(os.environ, LAGRANGE2C_CACHE_DIR=cache)
                r = child(code, env)
                assert not r["was_cached"], "cold run found a cached module"
                cold_runs.append(r)
            env = dict(os.environ, LAGRANGE2C_CACHE_DIR=os.path.join(tmp, "cold0"))
            for _ in range(args.warm):
                r = child(code, env)
                assert r["was_cached"], "warm run recompiled"
                warm_runs.append(r)
        for phase, runs in (("cold", cold_runs), ("warm", warm_runs)):
            summary = {s: med(runs, s) for s in stages + ["load_to_first_eval", "process_wall"]}
            summary["runs"] = runs
            summary["c_lines"] = runs[0]["c_lines"]
            result[phase][d] = summary
            print(f"{d:>3} {phase:>5} " + " ".join(f"{summary[s]:>10.3f}" for s in stages)
                  + f" {summary['load_to_first_eval']:>10.3f} {summary['process_wall']:>8.2f}",
                  flush=True)

    print("\npeak memory of one evaluation (1 thread), bytes per particle "
          "(input state itself: (2d+2)*8 bytes/particle, not counted)")
    print(f"{'dim':>3} {'N':>8} {'impl':>5} {'rss peak B/p':>12} {'py B/p':>8}")
    for d in args.dims:
        for n in mem_sizes:
            for impl in ("none", "gen", "base") + (("numpy",) if n <= 1e5 else ()):
                code = CHILD_MEM.format(root=root, bench=bench, impl=impl, dim=d, n=n)
                r = child(code)
                result["memory"].append(r)
                print(f"{d:>3} {r['n']:>8} {impl:>5} {r['bytes_per_particle']:>12.1f} "
                      f"{r['tracemalloc_peak_per_particle']:>8.1f}", flush=True)
    path = common.pathlib.Path(args.out)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=1, default=str))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
