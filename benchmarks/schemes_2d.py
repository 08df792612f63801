"""The 2D schemes of issue 20 against the ones they replace, at the report's resolutions
and end times (lagrange2c/studies/report.py plan(): quick Gresho n = 12, 16, 24 at
t = 0.25; full n = 16, 24, 32, 48 at t = 1; Sedov 2D quick n = 16, 24, 32 at t = 0.05),
one thread, `run_scene` as the report calls it.  Prints one row per run (errors, steps,
wall seconds of the step loop) and the ratio of each scheme's error to its classic
variant's at the same n, measured in the same run.

    python benchmarks/schemes_2d.py [--full] [--out benchmarks/results/schemes_2d.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from common import RESULTS_DIR  # (puts the checkout on sys.path)

from lagrange2c.simulate.driver import run_scene
from lagrange2c.simulate.scenes import get

# (scene, its classic variant or None, resolutions, t_end, error keys)
QUICK = [("gresho", "gresho_classic", [12, 16, 24], 0.25, ["speed_l1"]),
         ("sedov_2d", None, [16, 24, 32], 0.05, ["rho_l1", "shock_radius_rel_error"])]
FULL = [("gresho", "gresho_classic", [16, 24, 32, 48], 1.0, ["speed_l1"])]


def error(summary, key):
    return {**summary.get("errors", {}), **summary.get("diagnostics", {})}.get(key, float("nan"))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--full", action="store_true", help="also Gresho to t = 1 (~5 min)")
    ap.add_argument("--out", default=str(RESULTS_DIR / "schemes_2d.json"))
    args = ap.parse_args(argv)
    rows = []
    for scene, classic, ns, t_end, keys in QUICK + (FULL if args.full else []):
        for name in [scene] + ([classic] if classic else []):
            sc = get(name)
            run_scene(sc, n=ns[0], t_end=t_end * 1e-3, write_files=False, threads=1)  # compile
            for n in ns:
                t0 = time.perf_counter()
                s = run_scene(sc, n=n, t_end=t_end, write_files=False, threads=1, progress=False)
                row = {"scene": name, "n": n, "t_end": t_end, "steps": s["steps"],
                       "wall_seconds": s["wall_seconds"], "call_seconds": time.perf_counter() - t0,
                       **{k: error(s, k) for k in keys}}
                rows.append(row)
                print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                               for k, v in row.items()), flush=True)
        if classic:
            for n in ns:
                new, old = ([r for r in rows if r["scene"] == nm and r["n"] == n
                             and r["t_end"] == t_end][-1] for nm in (scene, classic))
                print(f"{scene}/{classic} n={n} t={t_end}: "
                      + " ".join(f"{k} {new[k] / old[k]:.3f}" for k in keys)
                      + f" wall {new['wall_seconds'] / old['wall_seconds']:.2f}", flush=True)
    with open(args.out, "w") as f:
        json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
