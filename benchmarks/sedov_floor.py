"""What the report's Sedov 2D norms give for the exact solution itself (issue 20).

    python benchmarks/sedov_floor.py [--mode quick] [--lag 0.9 0.95 1 1.05 1.1]

The scene's initial particles are moved to their radii in the similarity solution
(`sedov.exact_placement`) and their SPH density is summed with the scene's kernel and
eta; `studies.peer.snapshot_norms` then measures that state at the report's t_end as it
measures a run.  ``--lag`` scales the time of the placed solution: below 1 a blast that
lags the exact one, above 1 one that leads it.  No integration: the density sum alone,
so the rows are the kernel's error of the exact solution on these particles.  Printed
beside the best PySPH value per norm (benchmarks/results/peer_report.json).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

import lagrange2c  # noqa: E402
from lagrange2c.simulate.scenes import sedov  # noqa: E402
from lagrange2c.studies.peer import COMPARE, snapshot_norms, t_end_of  # noqa: E402


def best_peer(path, ns):
    """{(n, norm): (value, scheme)}: PySPH's lowest error per n and norm."""
    rows = [r for r in json.loads(Path(path).read_text())["rows"]
            if r.get("scene") == "sedov_2d" and r.get("n") in ns]
    best = {}
    for r in rows:
        for norm, value in r["errors"].items():
            if (r["n"], norm) not in best or value < best[r["n"], norm][0]:
                best[r["n"], norm] = (value, r["scheme"])
    return best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mode", choices=["quick", "full"], default="quick")
    ap.add_argument("--lag", type=float, nargs="+", default=[0.9, 0.95, 1.0, 1.05, 1.1])
    ap.add_argument("--peer-json", type=Path, default=REPO / "benchmarks/results/peer_report.json")
    args = ap.parse_args(argv)
    ns, t_end = COMPARE["sedov_2d"].ns[args.mode], t_end_of("sedov_2d", args.mode)
    model = lagrange2c.Model(sedov.model(2).spec(source="<sedov_2d density>"))
    best = best_peer(args.peer_json, ns)
    print("| n | placed at t / t_end | rho L1 | R_shock | best PySPH rho L1 | best PySPH R_shock |\n"
          "|---:|---:|---:|---:|---:|---:|")
    for n in ns:
        st = sedov.initial(n, 2)
        for lag in args.lag:
            x = sedov.exact_placement(st["x"], lag * t_end, 2)
            out = model.evaluate(x, np.zeros_like(x), st["m"], st["h"], fields={"A": st["A"]},
                                 threads=1)
            norms = snapshot_norms("sedov_2d", {"x": x, "rho": out["rho"], "t": t_end, "m": st["m"]})
            peer = {k: best.get((n, k), (float("nan"), "-")) for k in ("rho", "R_shock")}
            print(f"| {n} | {lag:g} | {norms['rho']:.4f} | {norms['R_shock']:.4f} | "
                  f"{peer['rho'][0]:.4f} ({peer['rho'][1]}) | "
                  f"{peer['R_shock'][0]:.4f} ({peer['R_shock'][1]}) |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
