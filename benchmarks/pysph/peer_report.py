#!/usr/bin/env python
"""PySPH's side of `lagrange2c report`, measured once and committed as JSON.

    python benchmarks/pysph/peer_report.py --mode quick      # ~30 min on 2 busy cores
    python benchmarks/pysph/peer_report.py --mode quick --scenes gresho --schemes mpm

Run with the project's interpreter (it imports lagrange2c for the initial states and the
norms); each PySPH run is its own process in benchmarks/.venv-pysph (setup_pysph.sh):
sod_peer.py for Sod (PySPH's own sod_shocktube example and geometry), peer_run.py for the
others (lagrange2c's initial particles, the example's scheme, see its docstring).  The
scenes, resolutions, end times, schemes and norms are lagrange2c.studies.peer.COMPARE,
the ones the report runs; the norms of the PySPH final states are computed here by
lagrange2c.studies.peer.snapshot_norms, the function that measures our runs.

Every row: scene, scheme, n, particles, t_end, steps, errors {norm: value} and seconds
{start_up (process start to setup: interpreter and imports), compile (app.setup(): code
generation + Cython compile, or the load of ~/.pysph), integration (solver.solve()),
total}; cold = the first n of each (scene, scheme), run with an empty HOME (so an empty
~/.pysph), warm after.  Rows are merged into --out by (scene, scheme, n), so a partial
re-run keeps the others.  `lagrange2c report --peer-json FILE` reads the file.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
sys.path.insert(0, str(REPO))
from lagrange2c.simulate.scenes import get, sedov  # noqa: E402
from lagrange2c.studies.peer import COMPARE, initial_for_peer, snapshot_norms, t_end_of  # noqa: E402

VENV_PYTHON = REPO / "benchmarks" / ".venv-pysph" / "bin" / "python"
OUT = REPO / "benchmarks" / "results" / "peer_report.json"


def _child(argv, env):
    t0 = time.perf_counter()
    p = subprocess.run([str(a) for a in argv], env=env, capture_output=True, text=True,
                       check=False)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        return None, p.stderr[-1500:]
    row = json.loads(p.stdout.strip().splitlines()[-1])
    sec = row["seconds"]
    sec.pop("imports", None)
    sec["start_up"] = wall - sec["compile"] - sec["integration"]
    sec["total"] = wall
    return row, None


def run_one(scene, scheme, n, t_end, env, work, variant=None):
    if scene == "sod":
        row, err = _child([VENV_PYTHON, HERE / "sod_peer.py", scheme, n, t_end], env)
        if row:
            row["scene"] = "sod"
        return row, err
    ic_path, out_path = work / f"ic_{scene}_{n}.npz", work / f"out_{scene}_{scheme}_{n}.npz"
    np.savez(ic_path, **initial_for_peer(scene, n, variant))
    row, err = _child([VENV_PYTHON, HERE / "peer_run.py", scene, scheme, t_end, ic_path, out_path],
                      env)
    if row:
        fin = dict(np.load(out_path))
        row["errors"] = snapshot_norms(scene, {**fin, "t": float(fin["t"])})
        row["n"] = n
    return row, err


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mode", choices=["quick", "full"], default="quick")
    ap.add_argument("--scenes", nargs="*", default=list(COMPARE))
    ap.add_argument("--schemes", nargs="*", help="only these (default: every scheme of COMPARE)")
    ap.add_argument("--n", type=int, nargs="*",
                    help="only these resolutions; for a single scene also ones beyond the mode's "
                         "(Sedov 2D at 48 64: the mode's end time, rows kept beside the others)")
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--keep", type=Path, help="copy each run's initial and final state (npz) here")
    ap.add_argument("--deposit-scale", type=float,
                    help="Sedov 2D: spread E with the kernel of this many times the lattice h "
                         "(sedov.with_deposit; write the rows to another --out)")
    ap.add_argument("--deposit-radius", type=float,
                    help="Sedov 2D: spread E over this fixed radius instead")
    ap.add_argument("--import-sod-accuracy", action="store_true",
                    help="first merge the PySPH Sod rows of benchmarks/results/sod_accuracy.json "
                         "(the same sod_peer.py runs, measured by sod_accuracy.py) at this "
                         "mode's n, marked with their source")
    args = ap.parse_args(argv)
    if not VENV_PYTHON.exists():
        print(f"no {VENV_PYTHON}: run benchmarks/pysph/setup_pysph.sh", file=sys.stderr)
        return 2
    old = json.loads(args.out.read_text()) if args.out.exists() else {"rows": []}
    rows = {(r["scene"], r["scheme"], r["n"]): r for r in old["rows"]}
    failures = {tuple(f["key"]): f for f in old.get("failures", [])}
    _COMMANDS[:] = old.get("commands", [])
    if args.import_sod_accuracy:
        acc = json.loads((REPO / "benchmarks" / "results" / "sod_accuracy.json").read_text())
        for r in acc["rows"]:
            if r["code"] == "pysph" and r["n"] in COMPARE["sod"].ns[args.mode]:
                r = dict(r, scene="sod", source="sod_accuracy.json: " + acc["command"])
                r["seconds"] = {k: v for k, v in r["seconds"].items() if k != "imports"}
                rows[("sod", r["scheme"], r["n"])] = r
    deposit = {k: v for k, v in (("scale", args.deposit_scale), ("radius", args.deposit_radius))
               if v is not None}
    if deposit and (args.scenes != ["sedov_2d"] or args.out == OUT):
        print("--deposit-scale/--deposit-radius: --scenes sedov_2d alone, and another --out "
              "(the report's rows start from the scene's own deposit)", file=sys.stderr)
        return 2
    variant = sedov.with_deposit(get("sedov_2d"), **deposit) if deposit else None
    env1 = dict(os.environ, OMP_NUM_THREADS="1")
    with tempfile.TemporaryDirectory(prefix="peer_report_") as work:
        for scene in args.scenes:
            c = COMPARE[scene]
            ns = [n for n in c.ns[args.mode] if not args.n or n in args.n]
            if args.n and len(args.scenes) == 1:
                ns = sorted(set(ns) | set(args.n))
            t_end = t_end_of(scene, args.mode)
            for scheme in c.peer_schemes:
                if args.schemes and scheme not in args.schemes:
                    continue
                home = Path(work) / f"home_{scene}_{scheme}"
                home.mkdir()
                for k, n in enumerate(ns):
                    row, err = run_one(scene, scheme, n, t_end, dict(env1, HOME=str(home)),
                                       Path(work), variant)
                    if row and deposit:
                        row["deposit"] = deposit
                    if row and args.keep and scene != "sod":
                        args.keep.mkdir(parents=True, exist_ok=True)
                        for f in (f"ic_{scene}_{n}.npz", f"out_{scene}_{scheme}_{n}.npz"):
                            shutil.copy(Path(work) / f, args.keep / f)
                    key = (scene, scheme, n)
                    if row is None:
                        failures[key] = {"key": list(key), "t_end": t_end, "stderr_tail": err}
                        print(f"# {scene} {scheme} n={n} FAILED:\n{err}", file=sys.stderr, flush=True)
                        break  # a scheme that fails once is not run at larger n
                    failures.pop(key, None)
                    row["cold"] = k == 0
                    rows[key] = row
                    s = row["seconds"]
                    print(f"# {scene:13s} {scheme:8s} n={n:<4d} t={row['t_end']:.4g} "
                          f"steps={row['steps']:<5d} "
                          + " ".join(f"{a} {b:.3e}" for a, b in row["errors"].items())
                          + f"  start-up {s['start_up']:.2f} compile {s['compile']:.2f}"
                          f"{' (cold)' if k == 0 else ''} integration {s['integration']:.2f} s",
                          file=sys.stderr, flush=True)
                    _write(args.out, rows, failures)
    _write(args.out, rows, failures)
    return 0


_VERSION = []
_COMMANDS: list = []


def _write(path, rows, failures):
    if not _VERSION:
        p = subprocess.run([str(VENV_PYTHON), "-c", "import pysph; print(pysph.__version__)"],
                           capture_output=True, text=True, check=False)
        _VERSION.append(p.stdout.strip() or "unknown")
    doc = {"pysph_version": _VERSION[0],
           "machine": f"{platform.machine()} {os.cpu_count()} cores (shared), one thread per run",
           # every invocation that wrote into this file (a partial re-run merges its rows)
           "commands": list(dict.fromkeys(_COMMANDS + ["python benchmarks/pysph/peer_report.py "
                                                       + " ".join(sys.argv[1:])])),
           "rows": [rows[k] for k in sorted(rows, key=lambda k: (k[0], k[1], k[2]))],
           "failures": list(failures.values())}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=1) + "\n")


if __name__ == "__main__":
    sys.exit(main())
