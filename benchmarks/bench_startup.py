#!/usr/bin/env python
"""Start-up of `lagrange2c run`: seconds from the process start to the first step.

    python benchmarks/bench_startup.py                  # sod, 5 rounds, 1 cold run, against main
    python benchmarks/bench_startup.py --rounds 9 --scene sod --cold 3 --baseline d9ca1cf

Each measurement is a fresh interpreter running the CLI (`run SCENE --t-end 0.01`)
that stops at its first call into the integrator (NAME_advance): the time from
just before the process is spawned to that call, interpreter start-up included.

cold      an empty cache: derive, emit, compile (the compiler's CPU included).
warm      everything in the cache: this tree takes the model and what the run needs
          of its spec from the model cache, without SymPy.
baseline  warm too, with the package of git ref --baseline (exported with `git
          archive`; default main): the same command before this tree's changes.
uncached  the compiled module cached, the model cache (models/) removed before
          each run: every run derives and emits.

warm, baseline and uncached alternate round by round on one cache, so a drifting
load on a shared machine hits them alike; medians are printed with the ratio warm /
baseline.  Where the warm time goes is printed from a breakdown of one more warm run.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

CHILD = r"""
import os, sys, time
from lagrange2c.run import runtime

def first_step(self, *args, **kwargs):
    t = os.times()  # CPU seconds of this process and its finished children (the compiler)
    print("FIRST_STEP", time.time(), "SYMPY", "sympy" in sys.modules,
          "DERIVE", "lagrange2c.derive.variation" in sys.modules,
          "CPU", t.user + t.system + t.children_user + t.children_system, flush=True)
    os._exit(0)

runtime.Integrator.advance = first_step
from lagrange2c.cli import main
main(["run", sys.argv[1], "--t-end", "0.01", "--out", sys.argv[2], *sys.argv[3:]])
"""

BREAKDOWN = r"""
import sys, time, json
t = [time.perf_counter()]
marks = []
def mark(what):
    t.append(time.perf_counter()); marks.append((what, t[-1] - t[-2]))
import numpy; mark("import numpy")
from lagrange2c.simulate import driver; from lagrange2c.simulate.scenes import get; mark("import driver, scenes")
scene = get(sys.argv[1]); mark("scene registry")
state = scene.initial(scene.default_n); mark("scene initial state")
model = driver.scene_model(scene, state); model.interface; mark("cached model (read, checked)")
model.compiled; mark("compiled module (hash, load)")
marks.append(("(sympy imported: %s)" % ("sympy" in sys.modules), 0.0))
print(json.dumps(marks))
"""


def child_env(cache, root=ROOT):
    path = os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")])
    return {**os.environ, "LAGRANGE2C_CACHE_DIR": str(cache), "PYTHONPATH": path,
            "OPENBLAS_NUM_THREADS": "1"}


def startup(cache, scene, out, root=ROOT):
    """(seconds to the first step, CPU seconds to it, sympy imported, derivation imported)."""
    t0 = time.time()
    proc = subprocess.run([sys.executable, "-c", CHILD, scene, str(out), "--overwrite"],
                          env=child_env(cache, root), capture_output=True, text=True, cwd=out.parent)
    line = next((ln for ln in proc.stdout.splitlines() if ln.startswith("FIRST_STEP")), None)
    if line is None:
        sys.exit(f"the run did not reach its first step:\n{proc.stdout}\n{proc.stderr}")
    words = line.split()
    return float(words[1]) - t0, float(words[7]), words[3] == "True", words[5] == "True"


def export(ref, folder):
    """The package of git ``ref`` (with its templates and examples) under ``folder``
    (git archive: no checkout touched)."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", ref, "lagrange2c", "templates", "examples"],
                             capture_output=True, check=True).stdout
    folder.mkdir()
    subprocess.run(["tar", "-x", "-C", str(folder)], input=archive, check=True)
    return folder


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", default="sod")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--cold", type=int, default=1, help="cold runs (each compiles: slow)")
    ap.add_argument("--baseline", default="main", help="git ref to compare with ('' for none)")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="l2c-bench-startup-"))
    try:
        cache = tmp / "cache"
        roots = {"warm": ROOT}
        if args.baseline:
            roots["baseline"] = export(args.baseline, tmp / "baseline")
        roots["uncached"] = ROOT
        cold = []
        for k in range(max(args.cold, 1)):  # (the first one fills the cache)
            shutil.rmtree(cache, ignore_errors=True)
            cold.append(startup(cache, args.scene, tmp / "out")[:2])
        if args.baseline:
            startup(cache, args.scene, tmp / "out", roots["baseline"])  # (fills its model cache)
        times = {mode: [] for mode in roots}
        flags = {}
        for _ in range(args.rounds):
            for mode, root in roots.items():
                if mode == "uncached":
                    shutil.rmtree(cache / "models", ignore_errors=True)
                wall, cpu, sympy, derive = startup(cache, args.scene, tmp / "out", root)
                times[mode].append((wall, cpu))
                flags[mode] = (sympy, derive)
                if mode == "uncached" and args.baseline:  # (refills the baseline's entries,
                    startup(cache, args.scene, tmp / "out", roots["baseline"])  # removed too)
        proc = subprocess.run([sys.executable, "-c", BREAKDOWN, args.scene], env=child_env(cache),
                              capture_output=True, text=True, check=True)
        breakdown = json.loads(proc.stdout.strip().splitlines()[-1])
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"lagrange2c run {args.scene} --t-end 0.01: seconds from process start to the first "
          f"step ({os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at the end)")
    print("  wall s (CPU s: user + system, compiler included; less sensitive to a busy machine)")

    def row(mode, ts, note=""):
        wall, cpu = (statistics.median(t[k] for t in ts) for k in (0, 1))
        print(f"  {mode:9s} median {wall:6.2f} s ({cpu:5.2f} s CPU) of {len(ts)}: "
              + " ".join(f"{w:.2f}" for w, _ in ts) + note)
        return wall, cpu
    if args.cold:
        row("cold", cold)
    med = {mode: row(mode, ts, f"   (sympy imported: {flags[mode][0]}, derivation imported: "
                               f"{flags[mode][1]})") for mode, ts in times.items()}
    for base in ("baseline", "uncached"):
        if base in med:
            print(f"  ratio warm / {base}: {med['warm'][0] / med[base][0]:.2f} wall, "
                  f"{med['warm'][1] / med[base][1]:.2f} CPU")
    print("  one warm run, in-process stages:")
    for what, seconds in breakdown:
        print(f"    {what:32s} {seconds:6.3f} s")


if __name__ == "__main__":
    main()
