#!/usr/bin/env python
"""Sedov 3D with block time steps at n = 16 to 64 per side: does the per-particle
rho_l1 converge once h in the shocked shell falls below the shell's width?

    python benchmarks/sedov3d_convergence.py --n 16 24 32 40 44 48 56 --floor 16 24 32 40 44 48 56 64 96
                                   # (~25 min on one core; docs/scenes.md "3D at n = 40-56")
    python benchmarks/sedov3d_convergence.py --n 32 --t-end 0.005 --no-save  # a cost estimate
    python benchmarks/sedov3d_convergence.py --plot               # the PNG from the JSON only
    python benchmarks/sedov3d_convergence.py --n 24 32 40 48 56 --weight-power 0.15
                                   # sedov_3d_weighted's blend (session 14; rows in sedov3d_weighted_s14.json)

Each n is one run of ``sedov_3d`` to its t_end (0.05) with the settings
docs/block_steps.md found at equal error in 3D: 8 bins, the hot gas (the default
fraction) on the smallest criterion, Courant 0.5 (the global step's own cheapest
setting at equal error in 3D is also 0.5); the scene's default build (3D: the vector
pair loops, double: adaptive h allows no other precision), one thread, no files.
Each run's row is merged into benchmarks/results/sedov3d_convergence.json (keyed by
n, so the big runs can be made one at a time) and its lines appended to the .log;
the progress bar's lines go to stdout.  CPU is the process's around run_scene (one
thread: the work itself, steadier than the wall on the shared machine).
``--weight-power S``: the scene with its interpolant weighted by A^S (`sedov.entropy_weighted`;
S = 0.15 is the registered ``sedov_3d_weighted``), the same block steps; its rho is the weighted
sum y, so its rho_l1, at-rest error, bands, R and rho_max are of the mass density summed again
at the final positions and h (`sedov.mass_density`); rows under ``runs_weighted_S`` of
benchmarks/results/sedov3d_weighted_s14.json (``--out``).
``--plot`` draws rho_l1, rho_l1_at_rest and rho_l1_volume against n from the JSON
into docs/sedov3d_convergence.png, with the S = 0.15 blend's rho_l1, bands and ratio beside them.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

RESULTS = ROOT / "benchmarks" / "results" / "sedov3d_convergence.json"
LOG = RESULTS.with_suffix(".log")
PNG = ROOT / "docs" / "sedov3d_convergence.png"
WEIGHTED = ROOT / "benchmarks" / "results" / "sedov3d_weighted_s14.json"  # (session 14's blend)
BINS, COURANT = 8, 0.5  # docs/block_steps.md: the 3D block runs at equal error
WEIGHT_POWER = 0.15  # sedov_3d_weighted's blend: its rows drawn by --plot


def run(n, t_end=None, threads=1, quiet=False, courant=COURANT, power=0.0):
    """One block-step run of sedov_3d at n per side: its row (the table's columns).

    ``power`` > 0: the scene with its interpolant weighted by A^power
    (`sedov.entropy_weighted`); its output rho is the weighted sum y, so every density norm
    of the row (rho_l1, its at-rest value, bands, volume L1, R, rho_max) is taken from the
    mass density summed again at the snapshot's positions and h (`sedov.mass_density`),
    as benchmarks/sedov_floor.py does in 2D."""
    from lagrange2c.simulate.driver import run_scene
    from lagrange2c.simulate.feedback import Feedback
    from lagrange2c.simulate.scenes import get, sedov  # (the module: band_errors)

    scene = sedov.entropy_weighted(get("sedov_3d"), power)
    cpu0 = time.process_time()
    s = run_scene(scene, n=n, t_end=t_end, threads=threads, write_files=False,
                  block_steps=BINS, courant=courant, feedback=Feedback(enabled=not quiet))
    cpu = time.process_time() - cpu0
    first, last, d = s["_snapshots"][0], s["_snapshots"][-1], s["diagnostics"]
    # (a weighted run's rho is y = sum m A^s W: its scene's diagnostics, rho_l1 too, are of the
    # mass density summed again, and so are the bands here)
    rho_l1 = d["rho_l1"] if power else s["errors"]["rho_l1"]
    last = sedov.resummed(last, 3) if power else last
    return {"n": n, "n_particles": s["n"], "t_end": s.get("t_end", t_end), "threads": threads,
            "block_steps": BINS, "courant": courant, "weight_power": power, "scene": scene.name,
            "failed": str(s["failed"]) if s.get("failed") else None, "t_reached": float(last["t"]),
            "steps": s["steps"], "evaluations": int(s["block_steps"]["particle_evaluations"]),
            "wall_seconds": s["wall_seconds"], "cpu_seconds": cpu,
            "rho_l1": rho_l1,
            **{k: float(d[k]) for k in ("rho_l1_at_rest", "rho_l1_volume", "shell_resolution",
                                        "shock_radius_rel_error", "front_radius_rel", "rho_max")
               if k in d},
            "energy_rel_error": s["energy_rel_error"], "momentum_abs_error": s["momentum_abs_error"],
            # where rho_l1 sits: its parts by radius in units of the exact R (they sum to it),
            # and how far the swept gas (started at 0.85-1 R) runs ahead of the exact solution, in dx
            "bands": sedov.band_errors(last, 3),
            "lead_dx": n * sedov.swept_lead(first["x"], last["x"], float(last["t"]), 3)}


def floor(n, t=0.05):
    """The kernel's error of the exact solution on these particles (no integration): the
    scene's initial particles moved to their radii in the similarity solution at t
    (`sedov.exact_placement`), their density summed (h solved) by the scene's model without
    dissipation, measured as a run is.  A run at n cannot be expected below it."""
    import dataclasses

    import numpy as np

    from lagrange2c.run.jit import BuildOptions
    from lagrange2c.simulate.exact import sedov as S
    from lagrange2c.simulate.scenemodel import SceneModel
    from lagrange2c.simulate.scenes import sedov

    st = sedov.initial(n, 3)
    x = sedov.exact_placement(st["x"], t, 3)
    plain = dataclasses.replace(sedov.make(3), dissipation={})
    out = SceneModel(plain, False, BuildOptions()).compiled.evaluate(
        x, np.zeros_like(x), st["m"], st["h"], fields={"A": st["A"]}, threads=1)
    snap = {"x": x, "rho": np.asarray(out["rho"]), "h": np.asarray(out["h"]), "m": st["m"], "t": t}
    R = S.shock_radius(sedov.E, sedov.RHO0, t, sedov.GAMMA, 3)
    return {"n": n, "n_particles": len(st["m"]), "t": t,
            "rho_l1": float(np.mean(np.abs(snap["rho"] - sedov.exact(snap, 3)["rho"]))),
            "shell_resolution": sedov.shell_resolution(snap, 3), "rho_max": float(snap["rho"].max()),
            # (the binned peak's radius: the kernel alone puts it behind R at these n)
            "shock_radius_rel_error": sedov.shock_radius(snap) / R - 1,
            "bands": sedov.band_errors(snap, 3)}


def line(r):
    ratio = r["rho_l1"] / r["rho_l1_at_rest"] if "rho_l1_at_rest" in r else float("nan")
    scheme = f", A^{r['weight_power']:g}-weighted" if r.get("weight_power") else ""
    failed = f" FAILED at t = {r['t_reached']:.4g} ({r['failed'][:80]})" if r.get("failed") else ""
    return (f"n = {r['n']} (N = {r['n_particles']}, t = {r['t_end']}, C = {r['courant']:g}{scheme}){failed}: "
            f"{r['steps']} sync points, "
            f"{r['evaluations']} evaluations, wall {r['wall_seconds']:.1f} s, CPU {r['cpu_seconds']:.1f} s; "
            f"rho_l1 {r['rho_l1']:.4f}, at rest {r.get('rho_l1_at_rest', float('nan')):.4f} "
            f"(ratio {ratio:.3f}), volume {r.get('rho_l1_volume', float('nan')):.4f}, "
            f"shell_resolution {r.get('shell_resolution', float('nan')):.3f}, "
            f"R error {100 * r.get('shock_radius_rel_error', float('nan')):+.2f} %, "
            f"front {r.get('front_radius_rel', float('nan')):.3f}, rho_max {r.get('rho_max', float('nan')):.3f}, "
            f"energy {r['energy_rel_error']:.2e}, |dp| {r['momentum_abs_error']:.1e}, "
            f"lead {r['lead_dx']:+.2f} dx; bands "
            + ", ".join(f"{k} {v:.4f}" for k, v in r["bands"].items()))


def floor_line(f):
    return (f"floor n = {f['n']} (N = {f['n_particles']}): exact solution placed, rho_l1 {f['rho_l1']:.4f}, "
            f"shell_resolution {f['shell_resolution']:.3f}, rho_max {f['rho_max']:.3f}, "
            f"R error {100 * f.get('shock_radius_rel_error', float('nan')):+.2f} %; bands "
            + ", ".join(f"{k} {v:.4f}" for k, v in f["bands"].items()))


def run_key(courant=COURANT, power=0.0):
    """The JSON list a run's row goes in: "runs" (the scene at C = 0.5), else kept apart by
    its Courant number and weight power ("runs_courant_0.4", "runs_weighted_0.15", ...)."""
    return ("runs" + (f"_weighted_{power:g}" if power else "")
            + (f"_courant_{courant:g}" if courant != COURANT else ""))


def _save(key, row, path=RESULTS):
    """Merge ``row`` into the JSON's ``key`` list (by n; re-read: runs may be made apart)."""
    data = json.loads(path.read_text()) if path.exists() else {}
    rows = {r["n"]: r for r in data.get(key, [])}
    rows[row["n"]] = row
    data[key] = [rows[k] for k in sorted(rows)]
    path.write_text(json.dumps(data, indent=1) + "\n")


def _log(text, path=LOG):
    with path.open("a") as f:
        f.write(time.strftime("%Y-%m-%dT%H:%M:%SZ ", time.gmtime()) + text + "\n")


def plot(rows, floors=(), path=PNG, weighted=None):
    """rows: the scene's runs; weighted: (label, rows) of a blend's, drawn beside them."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = sorted(rows, key=lambda r: r["n"])
    n = [r["n"] for r in rows]
    fig, (ax, cx, bx) = plt.subplots(1, 3, figsize=(15, 4.2))
    ax.plot(n, [r["rho_l1"] for r in rows], "o-", label="rho_l1, sedov_3d (per particle)")
    ax.plot(n, [r["rho_l1_at_rest"] for r in rows], "s--", label="rho_l1_at_rest (unmoved initial state)")
    ax.plot(n, [r["rho_l1_volume"] for r in rows], "^-", label="rho_l1_volume")
    floors = sorted(floors, key=lambda f: f["n"])
    if floors:
        ax.plot([f["n"] for f in floors], [f["rho_l1"] for f in floors], "x:",
                label="rho_l1 of the exact solution placed on the particles")
    label, wrows = weighted or ("", [])
    wrows = sorted(wrows, key=lambda r: r["n"])
    wn = [r["n"] for r in wrows]
    if wrows:
        ax.plot(wn, [r["rho_l1"] for r in wrows], "D-", label=f"rho_l1, {label}")
    ax.set_xlabel("n (particles per side)")
    ax.set_ylabel("L1 density error, t = 0.05")
    ax.set_title("Sedov 3D, block steps (8 bins, C = 0.5)")
    ax.legend(fontsize=8)
    for band, style in (("0.95-1R", "o"), ("1-1.1R", "s")):
        line = cx.plot(n, [r["bands"][band] for r in rows], style + "-", label=f"sedov_3d, {band}")
        if floors:
            cx.plot([f["n"] for f in floors], [f["bands"][band] for f in floors], style + ":",
                    color=line[0].get_color(), label=f"exact placed, {band}")
    if wrows:
        for band, style in (("0.95-1R", "D--"), ("1-1.1R", "D-")):
            cx.plot(wn, [r["bands"][band] for r in wrows], style, label=f"weighted, {band}")
    cx.set_xlabel("n (particles per side)")
    cx.set_title("rho_l1's part by radius (R: exact shock)")
    cx.legend(fontsize=8)
    bx.plot(n, [r["rho_l1"] / r["rho_l1_at_rest"] for r in rows], "o-", label="rho_l1 / rho_l1_at_rest, sedov_3d")
    bx.plot(n, [r["shell_resolution"] for r in rows], "s-", label="shell_resolution (h in shell / width)")
    if wrows:
        bx.plot(wn, [r["rho_l1"] / r["rho_l1_at_rest"] for r in wrows], "D-", label=f"ratio, {label}")
    bx.axhline(1.0, color="grey", lw=0.8)
    bx.set_xlabel("n (particles per side)")
    bx.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, nargs="*", default=[])
    p.add_argument("--t-end", type=float, default=None, help="(an estimate: not the scene's 0.05)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--courant", type=float, default=COURANT,
                   help="(another: its rows kept apart, under runs_courant_C, as a check of the step)")
    p.add_argument("--weight-power", type=float, default=0.0,
                   help="the interpolant weighted by A^S (sedov.entropy_weighted; rho re-summed as the "
                        "mass density; its rows kept apart, under runs_weighted_S, in --out)")
    p.add_argument("--out", type=Path, default=None,
                   help=f"the JSON (and .log beside it) rows go to (default {RESULTS.relative_to(ROOT)}, "
                        f"weighted runs {WEIGHTED.relative_to(ROOT)})")
    p.add_argument("--no-save", action="store_true", help="print only (with --t-end: always)")
    p.add_argument("--floor", type=int, nargs="*", default=[],
                   help="the exact solution placed on the particles of these n (no run)")
    p.add_argument("--plot", action="store_true")
    a = p.parse_args(argv)
    save = not a.no_save and a.t_end is None
    out = a.out or (WEIGHTED if a.weight_power else RESULTS)
    for n in a.n:
        load = os.getloadavg()
        r = run(n, a.t_end, a.threads, courant=a.courant, power=a.weight_power)
        r["load_before"], r["load_after"] = list(load), list(os.getloadavg())
        text = line(r) + f"; load {load[0]:.1f} -> {r['load_after'][0]:.1f}"
        print(text, flush=True)
        if save:
            _save(run_key(a.courant, a.weight_power), r, out)
            _log(text, out.with_suffix(".log"))
    for n in a.floor:
        f = floor(n)
        print(floor_line(f), flush=True)
        if not a.no_save:
            _save("floors", f, a.out or RESULTS)  # (--out: there too; not the weighted default)
            _log(floor_line(f), (a.out or RESULTS).with_suffix(".log"))
    if a.plot:
        data = json.loads(RESULTS.read_text())
        blend = json.loads(WEIGHTED.read_text()).get(run_key(power=WEIGHT_POWER), []) if WEIGHTED.exists() else []
        print("wrote", plot(data["runs"], data.get("floors", []),
                            weighted=(f"A^{WEIGHT_POWER:g}-weighted (sedov_3d_weighted)", blend)))


if __name__ == "__main__":
    main()
