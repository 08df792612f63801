"""What the report's Sedov 2D norms give for the exact solution itself (issue 20).

    python benchmarks/sedov_floor.py [--mode quick] [--n 48 64] [--lag 0.9 0.95 1 1.05 1.1]
    python benchmarks/sedov_floor.py --n 48 64 --lag 1 --run [--states DIR] [--pressure-entropy]
                                     [--weight-power S ...] [--dissipation JSON]
                                     [--deposit-scale S | --deposit-radius R]

The scene's initial particles are moved to their radii in the similarity solution
(`sedov.exact_placement`) and their SPH density is summed with the scene's kernel and
eta; `studies.peer.snapshot_norms` then measures that state at the report's t_end as it
measures a run.  ``--lag`` scales the time of the placed solution: below 1 a blast that
lags the exact one, above 1 one that leads it.  No integration: the density sum alone,
so the rows are the kernel's error of the exact solution on these particles.  Printed
beside the best PySPH value per norm (benchmarks/results/peer_report.json).

``--run`` also runs the scene (as the report does, to its t_end) and ``--states DIR`` reads
PySPH's final states (``peer_report.py --keep DIR``), and measures each like the placed
solution: rho L1 split by radial band (its parts, in units of R_exact; they sum to rho L1)
and the lead of the swept gas, the mean of r - r_exact over the particles that started at
0.85-1 R (r_exact: the same particle's exact placement), in dx (`sedov.band_errors`,
`sedov.swept_lead`).  ``--weight-power S``
also runs the scene with its interpolant weighted by A^S (`sedov.entropy_weighted`, the
scene's dissipation; ``--pressure-entropy``: S = 1/gamma, the weight of square_pressure_entropy),
measured by the mass density summed at its final positions (its own output rho is the
weighted sum y).
``--deposit-scale`` / ``--deposit-radius`` run the scene with E spread wider
(`sedov.with_deposit`; give ``--states`` PySPH's runs from the same deposit).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

import lagrange2c  # noqa: E402
from lagrange2c.simulate.scenes import get, sedov  # noqa: E402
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


def measured(label, n, x0, x, rho, t):
    norms = snapshot_norms("sedov_2d", {"x": x, "rho": rho, "t": t})
    snap = {"x": x, "rho": rho, "t": t}
    print(f"| {n} | {label} | {norms['rho']:.4f} | {norms['R_shock']:.4f} | "
          f"{sedov.swept_lead(x0, x, t, 2) * n:+.2f} | "
          + " | ".join(f"{v:.4f}" for v in sedov.band_errors(snap, 2).values()) + " |")


def runs(ns, t_end, states, powers=(), deposit=None, dissipation=None):
    from lagrange2c.simulate.driver import run_scene

    print("| n | state | rho L1 | R_shock | lead (dx) | "
          + " | ".join(f"{lo:g}-{hi:g} R" for lo, hi in sedov.BANDS)
          + " |\n|---:|---|" + "---:|" * (3 + len(sedov.BANDS)))
    model = lagrange2c.Model(sedov.model(2).spec(source="<sedov_2d density>"))
    for n in ns:
        st = sedov.initial(n, 2)
        xe = sedov.exact_placement(st["x"], t_end, 2)
        out = model.evaluate(xe, np.zeros_like(xe), st["m"], st["h"], fields={"A": st["A"]}, threads=1)
        measured("exact, placed", n, st["x"], xe, out["rho"], t_end)
        base = sedov.with_deposit(get("sedov_2d"), **(deposit or {}))
        if dissipation is not None:
            base = dataclasses.replace(base, dissipation=dissipation)
        for power in (0.0, *powers):
            label = "sedov_2d" if power == 0 else f"A^{power:g}-weighted"
            s = run_scene(sedov.entropy_weighted(base, power), n=n, write_files=False, threads=1,
                          progress=False, t_end=t_end)
            first, last = s["_snapshots"][0], s["_snapshots"][-1]
            # (a weighted run's rho is its weighted sum: the mass density is summed again)
            rho = np.asarray(last["rho"]) if power == 0 else sedov.mass_density(last, 2)
            if s.get("failed"):  # (measured at the last snapshot it reached)
                label += f" (failed at t = {float(last['t']):.3g}: {str(s['failed'])[:60]})"
            measured(label, n, np.asarray(first["x"]), np.asarray(last["x"]), rho, float(last["t"]))
        for path in sorted(Path(states).glob(f"out_sedov_2d_*_{n}.npz")) if states else []:
            ic, fin = np.load(Path(states) / f"ic_sedov_2d_{n}.npz"), np.load(path)
            measured(f"PySPH {path.stem.split('_')[3]}", n, ic["x"], fin["x"], fin["rho"],
                     float(fin["t"]))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mode", choices=["quick", "full"], default="quick")
    ap.add_argument("--lag", type=float, nargs="+", default=[0.9, 0.95, 1.0, 1.05, 1.1])
    ap.add_argument("--n", type=int, nargs="+", help="these resolutions (default: the mode's)")
    ap.add_argument("--run", action="store_true", help="also measure the scene's run (see above)")
    ap.add_argument("--states", type=Path, help="and PySPH's final states kept here")
    ap.add_argument("--pressure-entropy", action="store_true",
                    help="and the scene with the pressure-entropy Lagrangian (--weight-power 0.6)")
    ap.add_argument("--weight-power", type=float, nargs="+", default=[],
                    help="and the scene with the interpolant weighted by A^S (sedov.entropy_weighted)")
    ap.add_argument("--dissipation", type=json.loads, help="--run: this [scene.dissipation] (JSON)")
    dep = ap.add_mutually_exclusive_group()
    dep.add_argument("--deposit-scale", type=float, help="--run: E spread with the kernel of S x the lattice h")
    dep.add_argument("--deposit-radius", type=float, help="--run: E spread over this fixed radius")
    ap.add_argument("--peer-json", type=Path, default=REPO / "benchmarks/results/peer_report.json")
    args = ap.parse_args(argv)
    ns, t_end = args.n or COMPARE["sedov_2d"].ns[args.mode], t_end_of("sedov_2d", args.mode)
    if args.run:
        deposit = {k: v for k, v in (("scale", args.deposit_scale), ("radius", args.deposit_radius))
                   if v is not None}
        powers = args.weight_power + ([1 / sedov.GAMMA] if args.pressure_entropy else [])
        runs(ns, t_end, args.states, powers, deposit, args.dissipation)
        return 0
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
