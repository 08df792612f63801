#!/usr/bin/env python
"""Block (individual) time steps against the global step on Sedov 2D and 3D, at equal error.

    python benchmarks/bench_block_steps.py            # Sedov 2D n = 64, 3D n = 16 (~10 min, 2 cores)
    python benchmarks/bench_block_steps.py --quick    # 2D n = 32, 3D n = 12 (~2 min)
    python benchmarks/bench_block_steps.py --repeats 3

Each case runs the scene (run_scene, one thread, no files) with the global step at
the scene's Courant number, and with block steps (8 bins, the limiter on) at Courant
numbers from the scene's down: block steps give each particle its own Courant step,
while the global step runs every particle at the hot centre's, far below its own, so
at equal Courant the block run is less accurate.  "Equal error" is the block run at
the largest Courant number whose rho_l1 is within 1 % of the global run's (or below)
and whose shock radius (the binned density maximum) is the global run's; its wall time
and particle evaluations (active particles summed over the sync points; the global
step evaluates N per step) are compared with the global run's.  Walls are medians of
--repeats runs (the trajectories are deterministic); the machine is shared, so only
ratios within one run mean anything.  Writes benchmarks/results/block_steps.json.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

COURANTS = (0.3, 0.2, 0.15, 0.1)
BINS = 8
RHO_TOLERANCE = 0.01


def _run(scene, n, block_steps, courant, repeats):
    from lagrange2c.simulate.driver import run_scene

    walls, summary = [], None
    for _ in range(repeats):
        summary = run_scene(scene, n=n, threads=1, write_files=False, block_steps=block_steps,
                            courant=courant)
        walls.append(summary["wall_seconds"])
    assert summary is not None
    diag = summary["diagnostics"]
    evaluations = (summary["block_steps"]["particle_evaluations"] if block_steps is not None
                   else summary["steps"] * summary["n"])
    return {"courant": courant, "block_steps": block_steps, "n_particles": summary["n"],
            "steps": summary["steps"], "wall_median": statistics.median(walls), "walls": walls,
            "evaluations": int(evaluations), "rho_l1": summary["errors"]["rho_l1"],
            "shock_radius": float(diag["shock_radius"]), "rho_max": float(diag["rho_max"]),
            "energy_rel_error": summary["energy_rel_error"],
            "momentum_abs_error": summary["momentum_abs_error"],
            "stats": summary.get("block_steps")}


def case(name, n, repeats):
    from lagrange2c.simulate.scenes import get

    scene = get(name)
    scene.initial(n)  # (the glass, built once and held: not in any timed run)
    glob = _run(scene, n, None, scene.courant, repeats)
    rows = [glob]
    print(f"{name} n = {n} (N = {glob['n_particles']}), t_end = {scene.t_end}")
    _print(glob)
    equal = None
    for courant in COURANTS:
        row = _run(scene, n, BINS, courant, repeats)
        rows.append(row)
        _print(row, glob)
        if equal is None and row["rho_l1"] <= glob["rho_l1"] * (1 + RHO_TOLERANCE) \
                and row["shock_radius"] == glob["shock_radius"]:
            equal = row
            break  # (smaller Courant numbers only cost more)
    result = {"scene": name, "n": n, "runs": rows, "equal_error": None}
    if equal is None:
        print(f"  no block run down to Courant {COURANTS[-1]} reached the global step's error")
    else:
        result["equal_error"] = {
            "courant": equal["courant"],
            "wall_ratio_global_over_block": glob["wall_median"] / equal["wall_median"],
            "evaluation_ratio_global_over_block": glob["evaluations"] / equal["evaluations"]}
        e = result["equal_error"]
        print(f"  equal error at Courant {equal['courant']}: global/block wall "
              f"{e['wall_ratio_global_over_block']:.2f}x, evaluations "
              f"{e['evaluation_ratio_global_over_block']:.2f}x")
    return result


def _print(row, glob=None):
    label = "global" if row["block_steps"] is None else f"{row['block_steps']} bins"
    line = (f"  {label:8s} C = {row['courant']:<4} steps {row['steps']:5d}  wall {row['wall_median']:7.2f} s"
            f"  evaluations {row['evaluations']:9d}  rho_l1 {row['rho_l1']:.4f}  R {row['shock_radius']:.4f}"
            f"  rho_max {row['rho_max']:.3f}  dE {row['energy_rel_error']:.2e}"
            f"  dp {row['momentum_abs_error']:.1e}")
    if glob is not None:
        line += (f"  | wall {glob['wall_median'] / row['wall_median']:.2f}x, evaluations "
                 f"{glob['evaluations'] / row['evaluations']:.2f}x fewer, rho_l1 "
                 f"{row['rho_l1'] / glob['rho_l1']:.3f} of global")
    print(line, flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results/block_steps.json"))
    args = ap.parse_args(argv)
    cases = [("sedov_2d", 32), ("sedov_3d", 12)] if args.quick else [("sedov_2d", 64), ("sedov_3d", 16)]
    results = [case(name, n, max(1, args.repeats)) for name, n in cases]
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(results, indent=2, default=float) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
