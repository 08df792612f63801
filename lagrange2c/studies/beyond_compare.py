"""Seed section 5 measured: the potential-flow scheme against Monaghan's recipe on the
sound wave and the isentropic shock tube (docs/beyond_monaghan.md and .png)."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from lagrange2c.fileio import write_text
from lagrange2c.studies.beyond import (
    SOD_NS,
    SOD_T,
    SOD_WINDOW,
    WAVE_NS,
    run_sod_monaghan,
    run_sod_potential,
    run_wave_monaghan,
    run_wave_potential,
    sod_exact,
)


def _fmt(r, keys):
    return {k: r[k] for k in keys if k in r}


def compare(docs="docs"):
    """Both schemes on the sound wave and the isentropic shock tube, 3 resolutions each.

    Writes docs/beyond_monaghan.md (derivation + results) and docs/beyond_monaghan.png;
    returns the results.  About 15 s on one core (plus first-time compilation).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lagrange2c.studies.beyond_doc import markdown

    docs = Path(docs)
    docs.mkdir(parents=True, exist_ok=True)
    wave = {"potential": [run_wave_potential(n) for n in WAVE_NS],
            "monaghan": [run_wave_monaghan(n) for n in WAVE_NS]}
    early = {"potential": run_sod_potential(SOD_NS[0], t_end=0.05),
             "monaghan+AV": run_sod_monaghan(SOD_NS[0], True, t_end=0.05)}
    sod = {"potential": [run_sod_potential(n) for n in SOD_NS],
           "monaghan+AV": [run_sod_monaghan(n, True) for n in SOD_NS],
           "monaghan (no AV)": [run_sod_monaghan(n, False) for n in SOD_NS]}

    fig, axs = plt.subplots(1, 3, figsize=(16, 4.6))
    for name, rows in wave.items():
        axs[0].loglog([r["wall_seconds"] for r in rows], [r["vx_l1"] for r in rows], "o-",
                      label=name)
        for r in rows:
            axs[0].annotate(str(r["n"]), (r["wall_seconds"], r["vx_l1"]), fontsize=7)
    axs[0].set_xlabel("wall time [s]"), axs[0].set_ylabel("L1(v) at t = 1")
    axs[0].set_title("1D sound wave, A = 1e-4, quintic, h = dx"), axs[0].legend(fontsize=8)
    for name, rows in sod.items():
        ok = [r for r in rows if "failed" not in r]
        bad = [r for r in rows if "failed" in r]
        if ok:
            axs[1].loglog([r["wall_seconds"] for r in ok], [r["rho_l1"] for r in ok], "o-",
                          label=name)
        if bad:
            axs[1].loglog([r["wall_seconds"] for r in bad], [r["rho_l1"] for r in bad], "x",
                          ms=9, label=f"{name}: failed (state at failure)")
    axs[1].set_xlabel("wall time [s]"), axs[1].set_ylabel("L1(rho), |x| <= 0.4")
    axs[1].set_title("isentropic shock tube, t = 0.2"), axs[1].legend(fontsize=7)
    pot = sod["potential"][1]
    mon = sod["monaghan+AV"][1]
    for r, style, label in ((mon, ".", f"Monaghan+AV, t = {SOD_T}"),
                            (pot, "x", f"potential, t = {pot['_snap']['t']:.3g} (failure)")):
        s = r["_snap"]
        x = s["x"][:, 0]
        o = np.argsort(x)
        axs[2].plot(x[o], s["rho"][o], style, ms=3, label=label)
        xe = np.linspace(-1, 1, 2001)
        axs[2].plot(xe, sod_exact(xe, float(s["t"]))["rho"], "-", lw=0.8,
                    label=f"exact, t = {float(s['t']):.3g}")
    axs[2].set_ylim(0, 1.5), axs[2].set_xlim(-0.6, 0.6)
    axs[2].set_xlabel("x"), axs[2].set_ylabel("rho"), axs[2].legend(fontsize=7)
    axs[2].set_title(f"shock tube, n = {SOD_NS[1]}")
    fig.tight_layout()
    png = docs / "beyond_monaghan.png"
    fig.savefig(png, dpi=100)
    plt.close(fig)

    lines = [markdown(), "", "## Measurements", "",
             "Produced by `python -m lagrange2c.studies.beyond_compare --compare` (one core; the Monaghan "
             "runs step in C with `NAME_advance`, leapfrog, Courant 0.3; the potential scheme "
             "is RK4 in Python calling the compiled passes four times per step, dt = 0.3 "
             "h/(c + |v|), so its wall times include Python overhead).", "",
             "![L1 error against wall time](beyond_monaghan.png)", "",
             "### 1D sound wave", "",
             "rho0 = 1, P = rho^(5/3)/(5/3) (c = 1), A = 1e-4, one wavelength in [0, 1), "
             "quintic spline with h = dx, t = 1 (one period), against "
             "`lagrange2c.simulate.exact.sound_wave.solution`. The potential run starts from "
             "lambda = -(A/k) cos kx scaled so that its discrete gradient is A sin kx.", "",
             "| scheme | N | steps | wall [s] | L1(v) | L1(rho) | phase error (rel.) | amplitude |",
             "|---|---|---|---|---|---|---|---|"]
    for name, rows in wave.items():
        for r in rows:
            lines.append(f"| {name} | {r['n']} | {r['steps']} | {r['wall_seconds']:.3g} | "
                         f"{r['vx_l1']:.3e} | {r['rho_l1']:.3e} | {r['phase_rel_error']:+.2e} | "
                         f"{r['amplitude_ratio']:.6f} |")
    orders = {name: [math.log2(a["vx_l1"] / b["vx_l1"]) for a, b in zip(rows, rows[1:])]
              for name, rows in wave.items()}
    ratio = [p["phase_rel_error"] / m["phase_rel_error"]
             for p, m in zip(wave["potential"], wave["monaghan"])]
    lines += ["", "Observed orders in L1(v): " + "; ".join(
        f"{k}: {', '.join(f'{o:.2f}' for o in v)}" for k, v in orders.items()) + ".", "",
        "Both are second order and essentially undamped; the potential scheme's phase error "
        "(the lattice dispersion of the SPH gradient applied twice, D^2) is "
        f"{', '.join(f'{q:.2f}' for q in ratio)} times Monaghan's at N = "
        f"{', '.join(str(n) for n in WAVE_NS)}; the potential run costs more wall time here "
        "because its time loop is Python.", "",
        "### Shock tube", "",
        f"Sod's densities (1 | 0.125) at rest, but isentropic (P = rho^1.4 on both sides: the "
        f"potential scheme is barotropic), periodic [-1, 1) with the mirrored interface, equal "
        f"masses, quintic, h = m/rho; errors in |x| <= {SOD_WINDOW} at t = {SOD_T} against "
        "`lagrange2c.simulate.exact.riemann.solve` (ideal gas). N = particles in [-0.5, 0).", "",
        "| scheme | N | particles | steps | wall [s] | t reached | L1(rho) | L1(v) | L1(P) |",
        "|---|---|---|---|---|---|---|---|---|"]
    for name, rows in sod.items():
        for r in rows:
            t_reached = r["_snap"]["t"]
            lines.append(f"| {name} | {r['n']} | {r['particles']} | {r['steps']} | "
                         f"{r['wall_seconds']:.3g} | {float(t_reached):.4g}"
                         f"{' (failed)' if 'failed' in r else ''} | {r['rho_l1']:.3e} | "
                         f"{r['vx_l1']:.3e} | {r['pressure_l1']:.3e} |")
    fails = [r for r in sod["potential"] if "failed" in r]
    if fails:
        lines += ["", "The potential scheme fails at every resolution: " + "; ".join(
            f"N = {r['n']}: {r['failed']} (x = {r['x_failed']:.3f}, {r['order_changes']} "
            "neighbour pairs have swapped order)" for r in fails) + ". "
            "The failure time halves when N doubles (t_fail ~ 16 dx of the dense side): "
            "particles moving with v = grad lambda overtake each other where the shock forms "
            "and the density summation diverges there; without dissipation nothing in the "
            "formulation stops them, so the scheme does not converge for shocks at all. Errors "
            "quoted for failed runs are those of the last state, against the exact solution "
            "at that time."]
    ep, em = early["potential"], early["monaghan+AV"]
    lines += ["", f"Before that (N = {SOD_NS[0]}, t = 0.05, "
              f"{'failed' if 'failed' in ep else 'no failure'}): potential L1(rho) = "
              f"{ep['rho_l1']:.3e}, L1(v) = {ep['vx_l1']:.3e}; Monaghan+AV L1(rho) = "
              f"{em['rho_l1']:.3e}, L1(v) = {em['vx_l1']:.3e}."]
    av, noav = sod["monaghan+AV"], sod["monaghan (no AV)"]
    o_av = [math.log2(a["rho_l1"] / b["rho_l1"]) for a, b in zip(av, av[1:])]
    lines += ["", "Monaghan's recipe without viscosity survives to t = 0.2 with post-shock "
              "ringing: L1(v) is " + ", ".join(f"{b['vx_l1'] / a['vx_l1']:.1f}"
                                                for a, b in zip(av, noav))
              + " times that with viscosity (alpha = 1, beta = 2; no heat field in a "
              "barotropic model) and does not decrease with N. With viscosity L1(rho) "
              "converges at order " + ", ".join(f"{o:.2f}" for o in o_av)
              + " (below 1: the smeared shock and the isentropic model's missing entropy "
              "jump against the ideal-gas reference).", ""]
    write_text(docs / "beyond_monaghan.md", "\n".join(lines) + "\n")
    return {"wave": wave, "sod": sod}


def main(argv=None):
    import argparse
    import json

    ap = argparse.ArgumentParser(prog="python -m lagrange2c.studies.beyond_compare",
                                 description="seed section 5: derivation and comparison")
    ap.add_argument("--compare", action="store_true",
                    help="run both schemes, write docs/beyond_monaghan.md and .png")
    ap.add_argument("--docs", default="docs")
    args = ap.parse_args(argv)
    if not args.compare:
        from lagrange2c.studies.beyond_doc import markdown

        print(markdown())
        return 0
    t0 = time.perf_counter()
    res = compare(args.docs)
    keys = ("n", "steps", "wall_seconds", "vx_l1", "rho_l1", "phase_rel_error", "failed")
    summary = {prob: {name: [_fmt(r, keys) for r in rows] for name, rows in d.items()}
               for prob, d in res.items()}
    print(json.dumps(summary, indent=1, default=float))
    print(f"total {time.perf_counter() - t0:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
