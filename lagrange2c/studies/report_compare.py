"""Our default scheme against every PySPH scheme: at equal n, at equal wall time and at
equal error, per norm, from the report's runs and the committed peer JSON.

    curves(rows) -> {(scene, code, scheme): [row, ...]}        rows: the common row format
    compare(ours, peers, norms) -> {"equal_n", "equal_wall", "equal_error"} rows
    loglog_at(xs, ys, x) -> (y, op)

A row: {code, scene, scheme, n, t_end, steps, errors {norm: e}, seconds {start_up,
compile, integration}, cold}.  Costs are "integration" (the step loop) and "total" (start-up
+ compile + integration, the compile as `compile_charges` says, so every point is the
command a user runs with a warm cache).

Equal wall time: the other code's error at this run's wall time, interpolated linearly in
log error against log wall time between its two neighbouring runs.  Where the wall time is
outside the other code's runs nothing is extrapolated: assuming the error falls as the
wall time grows, the nearest end gives a bound (op "≥": the error there is at least this;
"≤": at most), and the ratio carries the bound.
"""

from __future__ import annotations

import math
import statistics

import numpy as np

from lagrange2c.studies.report_cold import cold_row, cold_table

COSTS = ("integration", "total")


def loglog_at(xs, ys, x):
    """y at x on the piecewise log-log line through (xs, ys), and op: "" inside the range,
    "≥" below it (y of the smallest x, a lower bound if y falls with x), "≤" above it.
    (nan, "") without two finite positive points."""
    pts = sorted((a, b) for a, b in zip(xs, ys)
                 if a > 0 and b > 0 and math.isfinite(a) and math.isfinite(b))
    if len(pts) < 2 or not (x > 0 and math.isfinite(x)):
        return float("nan"), ""
    lx = np.log([p[0] for p in pts])
    ly = np.log([p[1] for p in pts])
    if x < pts[0][0]:
        return pts[0][1], "≥"
    if x > pts[-1][0]:
        return pts[-1][1], "≤"
    k = min(int(np.searchsorted(lx, math.log(x), side="right")), len(pts) - 1)
    k = max(k, 1)
    f = (math.log(x) - lx[k - 1]) / (lx[k] - lx[k - 1]) if lx[k] != lx[k - 1] else 0.0
    return float(math.exp(ly[k - 1] + f * (ly[k] - ly[k - 1]))), ""


def _flip(op):
    return {"≥": "≤", "≤": "≥"}.get(op, op)


def cost(row, kind, charge):
    """Wall seconds of a run: "integration", or "total" = start-up + compile + integration
    with the compile replaced by `charge` (see compile_charges) where one is given."""
    s = row["seconds"]
    if kind == "integration":
        return s["integration"]
    comp = s["compile"] if charge is None else charge
    return s["start_up"] + comp + s["integration"]


def compile_charges(rows):
    """{(code, scene, scheme): compile seconds charged to every run end to end}.
    PySPH: the median compile of its warm runs (its cache makes later processes cheap).
    lagrange2c: the compile of a fresh process with a warm cache (the row's "warm_run",
    report_cold.py), else of its first run of the scheme in the report, since every
    `lagrange2c run` is a fresh process that loads the model again (the report's later runs
    reuse the model in memory and show about none)."""
    groups = {}
    for r in rows:
        groups.setdefault((r["code"], r["scene"], r["scheme"]), []).append(r)
    out = {}
    for key, rs in groups.items():
        if key[0] == "lagrange2c":
            first = min(rs, key=lambda r: r["n"])
            warm = first.get("warm_run") or {}
            out[key] = (warm["seconds"]["compile"] if "seconds" in warm
                        else first["seconds"]["compile"])
        else:
            warm = [r["seconds"]["compile"] for r in rs if not r.get("cold")]
            out[key] = statistics.median(warm) if warm else None
    return out


def curves(rows):
    out = {}
    for r in sorted(rows, key=lambda r: r["n"]):
        out.setdefault((r["scene"], r["code"], r["scheme"]), []).append(r)
    return out


def _points(rs, norm, kind, wc):
    return ([cost(r, kind, wc.get((r["code"], r["scene"], r["scheme"]))) for r in rs],
            [r["errors"].get(norm, float("nan")) for r in rs])


def best_of(cands):
    """The lowest error among [(y, op, scheme)], op as loglog_at's, as (y, op, scheme):
    a scheme with only an upper bound ("≤") may be lower than any value, so then the best
    is at most the lowest upper or exact value ("≤"); else the lowest y is the best when it
    is an exact value, and a lower bound ("≥") on it when it is a lower bound."""
    upper = [c for c in cands if c[1] in ("", "≤")]
    if any(c[1] == "≤" for c in cands):
        y, _, scheme = min(upper, key=lambda c: c[0])
        return y, "≤", scheme
    return min(cands, key=lambda c: c[0])


def _lowest(rs, norm):
    return min(rs, key=lambda r: r["errors"][norm]) if rs else None


def compare(ours, peers, norms, controls=()):
    """ours: our default scheme's rows of one scene; peers: every PySPH row of that scene;
    controls: peer schemes that PySPH does not ship (COMPARE's controls): shown at equal n
    ("all") but never the best PySPH scheme, so the ratios are against what PySPH ships.
    Returns lists of dict rows for the three tables (see the module docstring)."""
    wc = compile_charges(ours + peers)
    shipped = [r for r in peers if r["scheme"] not in controls]
    by_scheme = {}
    for r in sorted(shipped, key=lambda r: r["n"]):
        by_scheme.setdefault(r["scheme"], []).append(r)
    eq_n, eq_wall, eq_err = [], [], []
    for mine in ours:
        for norm in norms:
            e = mine["errors"][norm]
            same = [r for r in peers if r["n"] == mine["n"] and norm in r["errors"]]
            best = _lowest([r for r in same if r["scheme"] not in controls], norm)
            if same:
                y = best["errors"][norm] if best else float("nan")
                eq_n.append({"n": mine["n"], "norm": norm, "ours": e, "peer": y,
                             "scheme": best["scheme"] if best else None, "ratio": e / y,
                             "all": {r["scheme"]: r["errors"][norm] for r in same}})
            for kind in COSTS:
                w = cost(mine, kind, wc.get(("lagrange2c", mine["scene"], mine["scheme"])))
                cands = []
                for scheme, rs in by_scheme.items():
                    y, op = loglog_at(*_points(rs, norm, kind, wc), w)
                    if math.isfinite(y):
                        cands.append((y, op, scheme))
                if not cands:
                    continue
                y, op, scheme = best_of(cands)
                eq_wall.append({"n": mine["n"], "norm": norm, "cost": kind, "wall": w, "ours": e,
                                "peer": y, "peer_op": op, "scheme": scheme,
                                "ratio": e / y, "ratio_op": _flip(op)})
    for n in sorted({r["n"] for r in shipped}):
        for norm in norms:
            best = _lowest([r for r in shipped if r["n"] == n and norm in r["errors"]], norm)
            if best is None:
                continue
            for kind in COSTS:
                wp = cost(best, kind, wc.get(("pysph", best["scene"], best["scheme"])))
                walls, errs = _points(ours, norm, kind, wc)
                w, op = loglog_at(errs, walls, best["errors"][norm])
                if not math.isfinite(w):
                    continue
                eq_err.append({"n": n, "norm": norm, "cost": kind, "peer": best["errors"][norm],
                               "scheme": best["scheme"], "peer_wall": wp, "our_wall": w,
                               "our_op": op, "ratio": w / wp, "ratio_op": op})
    return {"equal_n": eq_n, "equal_wall": eq_wall, "equal_error": eq_err}


TIE = 0.01  # |ratio - 1| at or below this, at equal n: the same error (named as such)


def verdict(scene, cmp):
    """One sentence: where our default scheme is lower (wins), where higher (loses) and,
    at equal n, where the two errors agree within TIE (ties are neither)."""
    def at(rs):
        return "at " + ", ".join(f"{r['norm']} n={r['n']}" for r in rs) if rs else "nowhere"

    def split(rows, tie):
        win = [r for r in rows if r["ratio"] < 1 - tie and r.get("ratio_op", "") != "≥"]
        lose = [r for r in rows if r["ratio"] > 1 + tie and r.get("ratio_op", "") != "≤"]
        same = [r for r in rows if abs(r["ratio"] - 1) <= tie] if tie else []
        return at(win), at(lose), same

    a = split(cmp["equal_n"], TIE)
    b = split([r for r in cmp["equal_error"] if r["cost"] == "total"], 0.0)
    same = f", and the same within {TIE:.0%} {at(a[2])}" if a[2] else ""
    return (f"**{scene}**: at equal n our error is lower {a[0]} and higher {a[1]}{same}; at the "
            f"best peer's error (end to end, warm) we take less wall time {b[0]} and more "
            f"{b[1]} (bounds only where they decide).")


# ---------------------------------------------------------------------------- markdown
SCHEMES_TEXT = {
    "sod": "PySPH's own `sod_shocktube` example and geometry ([-0.5, 0.5], mirror walls, "
           "n in [-0.5, 0), dx_r = 8 dx_l, hdx 1.2, fixed dt 1e-4: 2000 steps at every n, where our "
           "adaptive step takes fewer), each scheme as the example configures it; ours: the "
           "periodic [-1, 1) tube with a mirrored second interface (twice the particles at the "
           "same n). PySPH's integration time grows little with n at these sizes: its per-step "
           "overhead, more than its particle work, sets its wall time here.",
    "gresho": "PySPH ships no Gresho example: the schemes of its periodic 2D gas example "
              "`kelvin_helmholtz_instability` with its constants and steps (mpm adaptive dt; "
              "tsph, gsph fixed dt 1e-3), periodic ghosts, on our initial lattice.",
    "sedov_2d": "the schemes of PySPH's `sedov` example (fixed dt 1e-4) on our initial glass "
                "and energy deposit, in the periodic box [-0.5, 0.5)^2 (the example's free "
                "edges replaced). R_shock is the peak of the radially binned density, binned "
                "as the scene does (bins of 0.5 / max(20, n/2)), located between bins by the "
                "parabola through the largest bin and its neighbours.",
    "sound_wave_1d": "the schemes PySPH ships in its 1D gas example `sod_shocktube` (adke, gsph, "
                     "mpm, tsph, magma2), each as that example configures it (hdx 1.2 as mpm's and "
                     "gsph's kernel_factor and tsph's hfact, magma2's ndes 7, its kernels, fixed dt "
                     "1e-4: 10 000 steps to t = 1; ADKE's pilot h0 = 1.2 dx / k, so that its adapted "
                     "h is 1.2 dx on the uniform state), at the scene's gamma 5/3, on our lattice in "
                     "the periodic box with periodic ghosts, e the isentropic energy of the exact "
                     "initial density, masses rho0 / n (as ours in 1D); the density summed again "
                     "at the final positions, as ours. Their errors are a constant density "
                     "offset, the same at every n: the lattice sum of PySPH's Gaussian (truncated "
                     "at 3h) at h = 1.2 dx is 1 - 1.2735e-5, tsph's error at every n. With the "
                     "offset removed (the density scaled by a constant, which is what masses "
                     "divided by that sum give: these equations are invariant under a constant "
                     "mass factor, and a run with the masses so divided gives the same error to 9 "
                     "digits, tsph 1D n = 128 and 2D n = 12; `benchmarks/pysph/sound_wave_offset.py`, "
                     "`benchmarks/results/sound_wave_offset_s15.json`) tsph's error is 3.9e-6 / "
                     "1.1e-6 / 3.2e-7 at n = 32 / 64 / 128, still 8.7 to 10x ours. ADKE's "
                     "density goes wrong at the periodic boundary (1.13 at the first particle at "
                     "t = 0; not found why), so its row measures that, not its dissipation. "
                     "`fixed_h (control)` is NOT a PySPH scheme: the fixed-h equations we derive for "
                     "this scene (summation density, P = K rho^gamma, symmetric pressure gradient) "
                     "written as PySPH Equations, our kernel, h and lattice (the cubic at h = dx), "
                     "DKD leapfrog at dt = 0.3 h/c_s, the periodic ghosts given their particle's rho "
                     "and p before the pressure gradient; with our scheme on our particles the two "
                     "codes differ only in the integrator, so its equal error at equal n is the "
                     "expected result, a check of the comparison, never counted as the best.",
    "sound_wave_2d": "the schemes of PySPH's periodic 2D gas example "
                     "`kelvin_helmholtz_instability` (mpm: kernel_factor 1.2, adaptive dt from "
                     "1e-3; tsph: hfact 1.2, gsph: kernel_factor 1.5, magma2: ndes 50, fixed dt "
                     "1e-3), its kernels, starting from our h, otherwise as in 1D, with the "
                     "equal masses rho0 / n^2 its examples use: ours are divided by our kernel's "
                     "lattice sum (1 - 0.84 %), which put PySPH's density 0.86 % low (mpm, tsph: "
                     "rho L1 8.6e-3 at every n, a first run, discarded). Here too the errors "
                     "are the constant offset of the Gaussian's lattice sum (1 - 2.41e-4 at 1.2 "
                     "dx, 1 - 4.0e-5 at gsph's 1.5 dx); with it removed as in 1D the best is tsph, "
                     "1.26e-5 / 8.0e-6 / 4.4e-6 at n = 12 / 16 / 24, 1.85 to 2.1x ours. "
                     "`fixed_h (control)` as in "
                     "1D with our 2D kernel, h and masses (Wendland C4 at h = 1.3 dx).",
}


def _r(x, op=""):
    if x is None or not math.isfinite(x):
        return "–"
    return f"{op}{x:.3g}"


def _cell(rows, scene, norm, n, cost_kind=None, key="ratio"):
    for r in rows:
        if r["n"] == n and r["norm"] == norm and (cost_kind is None or r["cost"] == cost_kind):
            if r["scheme"] is None:  # only a control at this n
                return "–"
            return f"{_r(r[key], r.get('ratio_op', ''))} ({r['scheme']})"
    return "–"


def scheme_label(scene, scheme):
    """The scheme's name in tables and legends, a control marked as one."""
    from lagrange2c.studies.peer import COMPARE

    c = COMPARE.get(scene)
    return f"{scheme} (control)" if c is not None and scheme in c.controls else scheme


def markdown(ours, prows, peer, mode):
    """The report's PySPH section: a summary of ratios and, per scene, the verdict, the
    equal-n table with every scheme, and every run with its wall time split."""
    from lagrange2c.studies.peer import COMPARE, t_end_of

    L = [f"## Against PySPH {peer['pysph_version']}: every scheme it ships that runs the scene",
         "",
         f"PySPH's runs: {'; '.join(f'`{c}`' for c in peer.get('commands', []))} "
         f"(`benchmarks/results/peer_report.json`, "
         f"{peer['machine']}; each run its own process, measured at another time than ours on "
         "the same shared machine, so compare wall times as factors, not to 10 %). Ours: this "
         "report's default scheme of each scene. Errors of both codes' final states are "
         "computed by the same function (`lagrange2c.studies.peer.snapshot_norms`; Sod: the "
         "same exact Riemann solver and window). Seconds: start-up = interpreter and imports "
         "(ours: measured once in a fresh process, added to every run), compile = ours: "
         "derivation, C emission and compile or cache load / PySPH: `app.setup()` (code "
         "generation and Cython compile, or its cache), integration = the step loop; cold = "
         "from an empty cache (PySPH: the first n of a scheme, an empty ~/.pysph; ours: one "
         "extra run per scene at its smallest n in a fresh process with an empty "
         "`LAGRANGE2C_CACHE_DIR`, shown as its own row). End to end = "
         "start-up + compile + integration, the compile charged as a user's warm command "
         "pays it: PySPH's median warm compile; ours the compile of a fresh process with a "
         "warm cache (the row marked warm, charged to every n, since each `lagrange2c run` "
         "loads the model again; the report's later runs reuse the model in memory).", "",
         "**Ratios** are ours / best PySPH scheme (below 1: ours is better), the best among "
         "the schemes PySPH ships: a control (the sound waves' `fixed_h`, our own equations "
         "written as PySPH Equations, equal to ours by construction) is shown in its scene's "
         "table but never counted as the best. *Equal n*: the "
         "lowest PySPH error of any shipped scheme at that n. *Equal wall*: each PySPH scheme's error at "
         "our run's wall time, interpolated linearly in log error against log wall time between "
         "its two neighbouring runs, the lowest of them; where our wall time lies outside a "
         "scheme's runs nothing is extrapolated: assuming its error falls with wall time, its "
         "cheapest (or dearest) run bounds it, and the ratio is shown as ≤ (or ≥) that bound. "
         "*Wall at equal error*: our wall time to reach the best PySPH error at that n, "
         "interpolated the same way on our curve, over that PySPH run's wall time (≥: we do not "
         "reach that error within our runs; ≤: our coarsest run is already below it).", "",
         "### Summary", "",
         "| scene | norm | n | equal n | equal wall: integration | equal wall: end to end | "
         "wall at equal error: integration | wall at equal error: end to end |",
         "|---|---|---:|---|---|---|---|---|"]
    cmps, verdicts = {}, []
    for scene, c in COMPARE.items():
        mine = [r for r in ours if r["scene"] == scene]
        theirs = [r for r in prows if r["scene"] == scene]
        if not mine or not theirs:
            continue
        cmp = cmps[scene] = compare(mine, theirs, c.norms, c.controls)
        verdicts.append(verdict(scene, cmp))
        for norm in c.norms:
            for n in c.ns[mode]:
                L.append(f"| {scene} | {norm} | {n} | {_cell(cmp['equal_n'], scene, norm, n)} | "
                         + " | ".join(_cell(cmp[t], scene, norm, n, k)
                                      for t in ("equal_wall", "equal_error") for k in COSTS)
                         + " |")
    if not cmps:
        return L + ["", "No scene has both our runs and PySPH's at this mode's resolutions.", ""]
    L += ["", "### Where we win and where we lose", ""] + [f"- {v}" for v in verdicts]
    L += [""] + cold_table(ours, prows)
    for scene, cmp in cmps.items():
        c = COMPARE[scene]
        schemes = sorted({r["scheme"] for r in prows if r["scene"] == scene})
        srcs = sorted({f"{r['scheme']} n={r['n']}" for r in prows
                       if r["scene"] == scene and r.get("source")})
        src = {r["source"] for r in prows if r["scene"] == scene and r.get("source")}
        L += ["", f"### {scene} (t_end {t_end_of(scene, mode):g}; {c.what})", "",
              f"PySPH: {SCHEMES_TEXT[scene]}"
              + (f" Rows {', '.join(srcs)} come from an earlier measurement with the same runner "
                 f"({'; '.join(sorted(src))})." if srcs else ""), "",
              "| n | norm | lagrange2c | "
              + " | ".join(f"PySPH {scheme_label(scene, s)}" for s in schemes)
              + " | ours / best shipped | best shipped |",
              "|---:|---|---:|" + "---:|" * len(schemes) + "---:|---|"]
        for r in cmp["equal_n"]:
            L.append(f"| {r['n']} | {r['norm']} | {r['ours']:.3e} | "
                     + " | ".join(f"{r['all'][s]:.3e}" if s in r["all"] else "–" for s in schemes)
                     + f" | {_r(r['ratio'])} | {r['scheme'] or '–'} |")
        L += ["", "| code | scheme | n | particles | t_end | steps | start-up s | compile s | "
              "integration s | end to end s |", "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
        allr = [r for r in ours if r["scene"] == scene] + [r for r in prows if r["scene"] == scene]
        wc = compile_charges(allr)
        for r in sorted(allr, key=lambda r: (r["code"] != "lagrange2c", r["scheme"], r["n"])):
            s = r["seconds"]
            for key in ("cold_run", "warm_run"):
                if r.get(key) and not r[key].get("failed"):
                    L.append(cold_row(r, key))
            cold = r.get("cold") and r["code"] != "lagrange2c"  # (ours: the row above)
            L.append(f"| {r['code']} | {scheme_label(scene, r['scheme'])} | {r['n']} | "
                     f"{r.get('particles', '–')} | "
                     f"{r['t_end']:.4g} | {r['steps']} | {s['start_up']:.2f} | "
                     f"{s['compile']:.2f}{' (cold)' if cold else ''} | "
                     f"{s['integration']:.3g} | "
                     f"{cost(r, 'total', wc.get((r['code'], r['scene'], r['scheme']))):.3g} |")
    fails = peer.get("failures") or []
    if fails:
        L += ["", "PySPH runs that failed (not in the tables): " + "; ".join(
            f"{f['key'][0]} {f['key'][1]} n={f['key'][2]}: "
            f"{(f.get('stderr_tail') or '').strip().splitlines()[-1][:160] if f.get('stderr_tail') else '?'}"
            for f in fails)]
    return L + [""]
