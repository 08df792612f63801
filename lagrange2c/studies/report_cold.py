"""A scene's run from an empty compile cache, for the report's "cold" row: one fresh
process with LAGRANGE2C_CACHE_DIR a new empty directory, so the derivation, the C
emission and the C compile all happen (the report's own runs share one process and a
warm cache, and PySPH's cold rows start from an empty ~/.pysph).

    cold_run(scene, n, t_end, cache=None) -> {n, particles, steps, t_end, seconds {start_up, compile,
                                  integration}} or {"failed": why}
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# run in the child: the scene by its registered name (a COMPARE key, never user text)
_CHILD = """
import json, sys, time
t0 = time.perf_counter()
from lagrange2c.simulate.driver import run_scene
from lagrange2c.simulate.scenes import get
t1 = time.perf_counter()
s = run_scene(get(sys.argv[1]), n=int(sys.argv[2]), t_end=float(sys.argv[3]), write_files=False,
              threads=1, progress=False)
t2 = time.perf_counter()
print(json.dumps({"compile": t2 - t1 - s["wall_seconds"], "integration": s["wall_seconds"],
                  "steps": s["steps"], "particles": s["n"], "t_end": s["t_end"],
                  "failed": s.get("failed")}))
"""


def cold_run(scene, n, t_end, timeout=900, cache=None):
    """Run the registered scene `scene` at n to t_end in a fresh interpreter with an empty
    compile cache (or the directory `cache`, kept: a second call is the warm control).
    start_up = the process's wall time less compile and integration (interpreter start
    and imports); compile = derivation, emission, C compile and the initial conditions
    (a glass scene relaxes its glass with a model compiled cold too)."""
    if cache is None:
        with tempfile.TemporaryDirectory(prefix="l2c_cold_cache_") as tmp:
            return cold_run(scene, n, t_end, timeout, tmp)
    import lagrange2c

    root = str(Path(lagrange2c.__file__).resolve().parents[1])  # this copy of the package
    env = dict(os.environ, LAGRANGE2C_CACHE_DIR=str(cache), OMP_NUM_THREADS="1",
               PYTHONPATH=os.pathsep.join([root, os.environ.get("PYTHONPATH", "")]))
    t0 = time.perf_counter()
    try:
        p = subprocess.run([sys.executable, "-c", _CHILD, scene, str(n), repr(float(t_end))],
                           env=env, capture_output=True, text=True, timeout=timeout, check=False)
    except subprocess.TimeoutExpired:
        return {"failed": f"cold run of {scene} n={n} took over {timeout} s"}
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        tail = (p.stderr.strip().splitlines() or ["no output"])[-1]
        return {"failed": f"cold run of {scene} n={n} exited {p.returncode}: {tail[:200]}"}
    row = json.loads(p.stdout.strip().splitlines()[-1])
    sec = {"compile": row.pop("compile"), "integration": row.pop("integration")}
    sec["start_up"] = wall - sec["compile"] - sec["integration"]
    return dict(row, n=n, seconds=sec)


TAGS = {"cold_run": "cold: empty cache", "warm_run": "warm: fresh process, warm cache"}


def cold_row(r, key="cold_run"):
    """A run-table row (report_compare's format) for the fresh-process run `key`
    (cold_run or warm_run) kept on our row r."""
    c = r[key]
    s = c["seconds"]
    return (f"| lagrange2c | {r['scheme']} | {c['n']} | {c['particles']} | {c['t_end']:.4g} | "
            f"{c['steps']} | {s['start_up']:.2f} | {s['compile']:.2f} ({TAGS[key]}) | "
            f"{s['integration']:.3g} | {sum(s.values()):.3g} |")


def cold_table(ours, prows):
    """Markdown lines: per scene, our cold command (empty cache) beside PySPH's cold
    compiles (its first run of each scheme from an empty ~/.pysph)."""
    import statistics

    L = ["### Compile from an empty cache (cold)", "",
         "Ours: the default scheme at the smallest n once more, in a fresh process with an empty "
         "`LAGRANGE2C_CACHE_DIR` (derivation, C emission, C compile; Sedov's glass model too), "
         "and again with the user's cache that the report's runs filled (warm compile: the "
         "model and its C loaded from the cache). "
         "PySPH: each scheme's first run, from an empty ~/.pysph (Cython code generation and "
         "compile).", "",
         "| scene | n | ours: start-up s | ours: cold compile s | ours: integration s | "
         "ours: end to end s | ours: warm compile s | PySPH cold compile s, median (min–max "
         "over schemes) |",
         "|---|---:|---:|---:|---:|---:|---:|---|"]
    for r in ours:
        c = r.get("cold_run")
        if not c:
            continue
        if c.get("failed"):
            L.append(f"| {r['scene']} | {r['n']} | failed: {c['failed']} | | | | | |")
            continue
        s = c["seconds"]
        pc = [p["seconds"]["compile"] for p in prows if p["scene"] == r["scene"] and p.get("cold")]
        runs = f"{len(pc)} run{'s' if len(pc) != 1 else ''}"
        peer = f"{statistics.median(pc):.1f} ({min(pc):.1f}–{max(pc):.1f}, {runs})" if pc else "–"
        warm = r.get("warm_run") or {}
        wc = f"{warm['seconds']['compile']:.2f}" if "seconds" in warm else "–"
        L.append(f"| {r['scene']} | {c['n']} | {s['start_up']:.2f} | {s['compile']:.2f} | "
                 f"{s['integration']:.3g} | {sum(s.values()):.3g} | {wc} | {peer} |")
    return L + [""] if len(L) > 6 else []
