#!/usr/bin/env python
"""Sod accuracy and wall time at equal n: lagrange2c's schemes against PySPH's.

    python benchmarks/pysph/sod_accuracy.py            # ~15 min on 2 busy cores
    python benchmarks/pysph/sod_accuracy.py --n 100 200 --pysph tsph --ours sod

Writes benchmarks/results/sod_accuracy.json and .md.  Each run is its own process, so
its wall time splits into start-up (interpreter and imports), compile and integration:

* lagrange2c (scene ``sod`` = the default scheme, ``sod_classic`` = the one before issue
  20): compile = run_scene's set-up (derive, emit, C compile or cache load, initial
  state), integration = its ``wall_seconds`` (the C step loop, one thread).  The first n
  of each scheme compiles into an empty cache (cold), the later ones load it (warm).
* PySPH 1.0b2 (benchmarks/.venv-pysph, from setup_pysph.sh): benchmarks/pysph/sod_peer.py,
  its own sod_shocktube example, one thread; compile = app.setup(), cold for the first n
  of each scheme (an empty HOME, so an empty ~/.pysph), warm after.

Both measure L1 = mean |q - exact| over the particles with |x| <= 0.4 at t = 0.2 against
the same exact Riemann solver (lagrange2c/simulate/exact/riemann.py).  The geometries
differ as each code's own Sod does: lagrange2c's periodic [-1, 1) with a mirrored second
interface, PySPH's [-0.5, 0.5] with mirror walls; n = particles in [-0.5, 0) for both.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

T_IMPORT0 = time.perf_counter()
HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
VENV_PYTHON = REPO / "benchmarks" / ".venv-pysph" / "bin" / "python"
RESULTS = REPO / "benchmarks" / "results"
NORMS = ("rho", "v", "P")


def ours(scene_name, n, t_end):
    """One lagrange2c run in this process (the child of --one)."""
    from lagrange2c.simulate.driver import run_scene
    from lagrange2c.simulate.scenes import get

    t0 = time.perf_counter()
    s = run_scene(get(scene_name), n=n, t_end=t_end, write_files=False, threads=1)
    total = time.perf_counter() - t0
    d = s["diagnostics"]
    return {"code": "lagrange2c", "scheme": scene_name, "n": n, "particles": s["n"],
            "t_end": s["t_end"], "steps": s["steps"],
            "errors": {"rho": d["rho_l1_window"], "v": d["vx_l1_window"],
                       "P": d["pressure_l1_window"]},
            "seconds": {"compile": total - s["wall_seconds"], "integration": s["wall_seconds"],
                        "imports": t0 - T_IMPORT0}}


def _child(argv, env):
    """Run one measurement process; its JSON row with the start-up from the outside."""
    t0 = time.perf_counter()
    out = subprocess.run(argv, env=env, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise SystemExit(f"{' '.join(map(str, argv))} failed:\n{out.stderr[-2000:]}")
    row = json.loads(out.stdout.strip().splitlines()[-1])
    sec = row["seconds"]
    sec["start_up"] = wall - sec["compile"] - sec["integration"]  # interpreter + imports
    sec["total"] = wall
    return row


def measure(args):
    rows = []
    env1 = dict(os.environ, OMP_NUM_THREADS="1")
    for scheme in args.ours:
        with tempfile.TemporaryDirectory(prefix="l2c_cache_") as cache:
            for k, n in enumerate(args.n):
                env = dict(env1, XDG_CACHE_HOME=cache, PYTHONPATH=str(REPO))
                row = _child([sys.executable, __file__, "--one", scheme, str(n), str(args.t_end)],
                             env)
                row["cold"] = k == 0
                rows.append(row)
                print(_line(row), flush=True)
    for scheme in args.pysph:
        if not VENV_PYTHON.exists():
            print(f"# no {VENV_PYTHON}: run benchmarks/pysph/setup_pysph.sh", file=sys.stderr)
            break
        with tempfile.TemporaryDirectory(prefix="pysph_home_") as home:
            for k, n in enumerate(args.n):
                row = _child([str(VENV_PYTHON), str(HERE / "sod_peer.py"), scheme, str(n),
                              str(args.t_end)], dict(env1, HOME=home))
                row["cold"] = k == 0
                rows.append(row)
                print(_line(row), flush=True)
    return rows


def _line(row):
    e, s = row["errors"], row["seconds"]
    return (f"{row['code']:10s} {row['scheme']:12s} n={row['n']:4d} t={row['t_end']:.4g} "
            f"steps={row['steps']:5d} rho {e['rho']:.3e} v {e['v']:.3e} P {e['P']:.3e}  "
            f"start-up {s['start_up']:.2f} s compile {s['compile']:.2f} s "
            f"integration {s['integration']:.2f} s")


def markdown(rows, command):
    lines = ["# Sod accuracy at equal n: lagrange2c against PySPH 1.0b2", "",
             f"Reproduce: `{command}` (writes this file and `sod_accuracy.json`).", "",
             "L1 = mean |q - exact| over the particles with |x| <= 0.4 at the stated end time, "
             "against the same exact Riemann solver; n = particles in [-0.5, 0). One thread "
             "each, on the same machine in one run (2 shared cores: wall times are noisy). "
             "Seconds: start-up = interpreter and imports; compile = lagrange2c's derive, emit "
             "and C compile (or cache load) / PySPH's app.setup() (code generation and Cython "
             "compile, or its cache); cold = the first n of each scheme, into an empty cache; "
             "integration = the step loop. PySPH's example takes a fixed dt = 1e-4 (2000 "
             "steps); lagrange2c's step is adaptive (Courant 0.3). lagrange2c's warm compile "
             "still derives the equations with SymPy (only the C compile is cached), PySPH's "
             "loads its compiled module; the machine ran other jobs meanwhile (load ~7 on 2 "
             "cores), so compare seconds within a row's n, not across runs.", "",
             "`sod` is lagrange2c's default scheme since issue 20 (Wendland C4, eta 1.1, "
             "Morris-Monaghan switch, viscosity on velocities reconstructed to the pair "
             "midpoint with Rosswog's limiter, Price's conductivity); `sod_classic` the one "
             "before (quintic, eta 1.2, constant alpha 1).", "",
             "| n | code | scheme | t_end | steps | L1 rho | L1 v | L1 P | start-up s | compile s"
             " | integration s | total s |",
             "|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for n in sorted({r["n"] for r in rows}):
        for r in (r for r in rows if r["n"] == n):
            e, s = r["errors"], r["seconds"]
            lines.append(f"| {n} | {r['code']} | {r['scheme']} | {r['t_end']:.4g} | {r['steps']} | "
                         + " | ".join(f"{e[k]:.3e}" for k in NORMS)
                         + f" | {s['start_up']:.2f} | {s['compile']:.2f}{' (cold)' if r['cold'] else ''}"
                         f" | {s['integration']:.2f} | {s['total']:.2f} |")
    lines += ["", "Ratio of lagrange2c `sod` to the best PySPH scheme at each n (below 1: ours "
              "is lower):", "", "| n | " + " | ".join(NORMS) + " | best PySPH per norm |",
              "|---:|" + "---:|" * len(NORMS) + "---|"]
    for n in sorted({r["n"] for r in rows}):
        mine = [r for r in rows if r["n"] == n and r["scheme"] == "sod"]
        peers = [r for r in rows if r["n"] == n and r["code"] == "pysph"]
        if not mine or not peers:
            continue
        best = {k: min(peers, key=lambda r, k=k: r["errors"][k]) for k in NORMS}
        lines.append(f"| {n} | " + " | ".join(f"{mine[0]['errors'][k] / best[k]['errors'][k]:.2f}"
                                               for k in NORMS)
                     + " | " + ", ".join(f"{k}: {best[k]['scheme']}" for k in NORMS) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, nargs="+", default=[100, 200, 400, 800])
    ap.add_argument("--ours", nargs="*", default=["sod", "sod_classic"])
    ap.add_argument("--pysph", nargs="*", default=["tsph", "adke", "magma2"])
    ap.add_argument("--t-end", type=float, default=0.2)
    ap.add_argument("--out", type=Path, default=RESULTS / "sod_accuracy")
    ap.add_argument("--markdown-only", action="store_true",
                    help="rewrite the .md from the .json (no runs)")
    ap.add_argument("--one", nargs=3, metavar=("SCENE", "N", "T_END"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.one:
        print(json.dumps(ours(args.one[0], int(args.one[1]), float(args.one[2]))))
        return
    if args.markdown_only:
        saved = json.loads(args.out.with_suffix(".json").read_text())
        args.out.with_suffix(".md").write_text(markdown(saved["rows"], saved["command"]))
        return
    rows = measure(args)
    command = "python benchmarks/pysph/sod_accuracy.py " + " ".join(argv if argv is not None
                                                                      else sys.argv[1:])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.with_suffix(".json").write_text(json.dumps({"command": command.strip(), "rows": rows},
                                                        indent=1) + "\n")
    args.out.with_suffix(".md").write_text(markdown(rows, command.strip()))


if __name__ == "__main__":
    main()
