"""Sedov 2D against PySPH with the report's own code, that scene alone (issue 20).

    python benchmarks/sedov_peer.py [--mode quick] [--n 48 64] [--dissipation JSON] [--alpha0 A]
                                    [--deposit-scale S | --deposit-radius R] [--peer-json FILE]

Runs the report's sweep (`lagrange2c.studies.report.sweep`) for the scene's default scheme
only (or the scene with another ``[scene.dissipation]`` table, the switch's alpha started
at ``--alpha0``), measures it with `studies.peer.snapshot_norms` as the report does, and
prints the report's equal-n comparison (`studies.report_compare.compare`) against the
committed PySPH rows (benchmarks/results/peer_report.json): ours / the best PySPH scheme
at each n, per norm (below 1: ours is lower).  ``--n`` runs other resolutions at the mode's
end time (the PySPH rows at those n and that t_end, where peer_report.py stored them).
``--deposit-scale`` / ``--deposit-radius`` spread E wider (`sedov.with_deposit`); compare
with PySPH rows run from the same states (``peer_report.py --deposit-scale S --out FILE``,
then ``--peer-json FILE``): the committed rows start from the scene's own deposit.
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

from lagrange2c.simulate.scenes import get, sedov  # noqa: E402
from lagrange2c.studies import report  # noqa: E402
from lagrange2c.studies.peer import COMPARE, t_end_of  # noqa: E402
from lagrange2c.studies.report_compare import compare  # noqa: E402


def scene_with(dissipation, alpha0, deposit=None):
    sc = sedov.with_deposit(get("sedov_2d"), **(deposit or {}))
    if dissipation is not None:
        sc = dataclasses.replace(sc, dissipation=dissipation)
    if alpha0 is not None:
        base = sc.initial

        def initial(n):
            st = base(n)
            st["alpha"] = np.full(len(st["m"]), alpha0)
            return st
        sc = dataclasses.replace(sc, initial=initial)
    return sc


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mode", choices=["quick", "full"], default="quick")
    ap.add_argument("--dissipation", type=json.loads, help="a [scene.dissipation] table as JSON")
    ap.add_argument("--alpha0", type=float, help="the switch's alpha at t = 0 (default alpha_max)")
    ap.add_argument("--n", type=int, nargs="+", help="these resolutions (default: the mode's)")
    dep = ap.add_mutually_exclusive_group()
    dep.add_argument("--deposit-scale", type=float, help="E spread with the kernel of S x the lattice h")
    dep.add_argument("--deposit-radius", type=float, help="E spread over this fixed radius")
    ap.add_argument("--peer-json", type=Path, default=REPO / "benchmarks/results/peer_report.json")
    args = ap.parse_args(argv)
    deposit = {k: v for k, v in (("scale", args.deposit_scale), ("radius", args.deposit_radius))
               if v is not None}
    sc = scene_with(args.dissipation, args.alpha0, deposit)
    label = "sedov_2d (default)" if args.dissipation is None and not deposit else "variant (default)"
    ns, t_end = args.n or COMPARE["sedov_2d"].ns[args.mode], t_end_of("sedov_2d", args.mode)
    report.plan = lambda mode: [("sedov_2d", label, lambda: sc, ns, t_end, "rho_l1", lambda n: 1 / n)]
    ours = report.ours_default(report.sweep(args.mode))
    peer, why = report.load_peer(args.peer_json)
    if peer is None:
        print(why)
        return 2
    peers = [r for r in peer["rows"] if r["scene"] == "sedov_2d" and r["n"] in ns
             and abs(r["t_end"] - t_end) <= 1e-3 * t_end]
    cmp = compare(ours, peers, COMPARE["sedov_2d"].norms)
    for r in ours:
        print(f"# ours n={r['n']}: " + " ".join(f"{k} {v:.4f}" for k, v in r["errors"].items())
              + f"  steps {r['steps']} integration {r['seconds']['integration']:.1f} s"
              f" compile {r['seconds']['compile']:.1f} s")
    print("| n | norm | ours | best PySPH | scheme | ours / best | every PySPH scheme |\n"
          "|---:|---|---:|---:|---|---:|---|")
    for row in cmp["equal_n"]:
        every = ", ".join(f"{k} {v:.4g}" for k, v in sorted(row["all"].items()))
        print(f"| {row['n']} | {row['norm']} | {row['ours']:.4g} | {row['peer']:.4g} | "
              f"{row['scheme']} | {row['ratio']:.3f} | {every} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
