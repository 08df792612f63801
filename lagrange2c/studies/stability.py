"""`lagrange2c stability`: a battery of stiff and extreme cases.

    run_battery(out, quick) -> list of rows; writes out/stability.md and out/stability.json

Each case is a Scene built from a built-in one (dataclasses.replace) or a small new one
here; it is run with ``run_scene(..., write_files=False)``.  A run that the C stops
(non-finite result, collapsing time step, unconverged h: the error codes of
``NAME_advance``) reports the guard's message in ``summary["failed"]`` and keeps the
last good snapshot, which the row's numbers describe.  float32 is not offered by
lagrange2c (all generated C is double precision), so it is listed, not run.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from lagrange2c.fileio import write_text
from lagrange2c.front.builder import SpecBuilder
from lagrange2c.simulate.driver import run_scene
from lagrange2c.simulate.exact import riemann
from lagrange2c.simulate.scenes import _util as U
from lagrange2c.simulate.scenes import dam_break as DB
from lagrange2c.simulate.scenes import get
from lagrange2c.simulate.scenes import sedov as SEDOV
from lagrange2c.simulate.scenes import sound_wave as SW
from lagrange2c.simulate.scenes.base import Scene

COLUMNS = ["case", "stresses", "survived", "steps", "energy_drift", "rho_min", "rho_max",
           "guard", "remark"]


def log(msg):
    print(f"[stability] {msg}", file=sys.stderr, flush=True)


# ------------------------------------------------------------------------ helpers
def _finite(snap):
    return all(np.all(np.isfinite(np.asarray(snap[k], dtype=float)))
               for k in ("x", "v", "rho", "h") if k in snap)


def min_pair_distance(x, box=None):
    """Smallest distance between two distinct particles (minimum image on a periodic box)."""
    x = np.asarray(x, float)
    d = x[:, None, :] - x[None, :, :]
    if box is not None:
        box = np.asarray(box, float)
        d -= box * np.round(d / box)
    r = np.sqrt((d**2).sum(-1))
    r[np.diag_indices(len(x))] = np.inf
    return float(r.min())


def _pairs_closer(x, box, limit):
    x = np.asarray(x, float)
    d = x[:, None, :] - x[None, :, :]
    box = np.asarray(box, float)
    d -= box * np.round(d / box)
    r = np.sqrt((d**2).sum(-1))
    iu = np.triu_indices(len(x), 1)
    return int((r[iu] < limit).sum())


# ------------------------------------------------------------------------- models
U_TAIT = DB.U_TAIT


def tait_model(name, d, B, gam=7.0, clamp=False, kernel="quintic_spline", box=1.0):
    u = f"Piecewise(({U_TAIT}, rho > rho0), (0, True))" if clamp else U_TAIT
    return SpecBuilder(name, d, "rho*v2/2 - rho*u", {"u": u}, {"B": B, "rho0": 1.0, "gam": gam},
                       kernel, smoothing="fixed", box=([0.0] * d, [box] * d, True))


def tait_pulse(c0, delta, n=200, t_end=0.1):
    """1D periodic Tait liquid (gamma 7), rho = rho0 (1 + delta exp(-(x-0.5)^2/0.05^2)),
    at rest: the pulse splits into two waves of speed c0 and |v| ~ c0 delta / 2."""
    B = c0**2 / 7.0

    def initial(nn):
        dx = 1.0 / nn
        x = U.grid([nn], [0.0], [1.0])
        rho = 1.0 + delta * np.exp(-((x[:, 0] - 0.5) / 0.05) ** 2)
        return U.state(x, np.zeros_like(x), rho * dx, np.full(nn, dx))  # quintic h=dx: S = 1
    return Scene(name=f"tait_pulse_c{c0:g}", description="1D Tait pulse",
                 model=tait_model("tait_pulse", 1, B), t_end=t_end, initial=initial,
                 default_n=n, dimension=1, n_outputs=5)


def dam_break_c0(factor, n, t_end):
    """The dam break with c0 = factor sqrt(2 g H) (the scene: 10); initial hydrostatic
    density computed with that c0 (the scene's initial uses c0 = 20)."""
    c0 = factor * math.sqrt(2 * DB.G * DB.H)
    B = DB.RHO0 * c0**2 / DB.GAM
    model = DB.model().with_parameters(B=B)

    def initial(nn):
        st = DB.initial(nn)
        x = st["x"]
        s = 1 + (DB.GAM - 1) / DB.GAM * DB.RHO0 * DB.G * (DB.H - x[:, 1]) / B
        rho_new = DB.RHO0 * np.maximum(s, 1.0) ** (1 / (DB.GAM - 1))
        wet = (x[:, 0] < DB.WIDTH) & (x[:, 1] < DB.H)
        rho_old = np.where(wet, DB.density(x[:, 1]), DB.RHO0)
        st["m"] = st["m"] * np.where(wet, rho_new, DB.RHO0) / rho_old
        return st
    return dataclasses.replace(get("dam_break"), model=model, initial=initial,
                               t_end=t_end, n_outputs=4, plot=None, diagnostics=None)


def shock_tube(name, left, right, gamma, n, t_end, spacing_ratio=None, eta=1.2,
               kernel="quintic_spline", dissipation=None):
    """Riemann problem in the periodic box [-1, 1) like the sod scene (mirrored second
    interface at +-1). Equal masses when spacing_ratio is None (spacing ratio =
    density ratio, which must be an integer-friendly 8-like number); otherwise the given
    spacing ratio and masses m = rho dx."""
    ratio = spacing_ratio or left[0] / right[0]
    model = SpecBuilder(name, 1, "rho*v2/2 - rho*u", {"u": "A*rho**(gamma - 1)/(gamma - 1)"},
                        {"gamma": gamma}, kernel, smoothing="adaptive", eta=eta, fields=["A"],
                        box=([-1.0], [2.0], True))
    def initial(nn):
        dx_l = 0.5 / nn
        n_r = int(round(2 * nn / ratio))
        dx_r = 1.0 / n_r
        x = np.concatenate([-1.0 + (np.arange(2 * nn) + 0.5) * dx_l,
                            (np.arange(n_r) + 0.5) * dx_r])[:, None]
        dense = x[:, 0] < 0
        rho = np.where(dense, left[0], right[0])
        p = np.where(dense, left[2], right[2])
        v = np.where(dense, left[1], right[1])[:, None]
        dx = np.where(dense, dx_l, dx_r)
        m_l, h_l = U.mass_and_h(np.array([left[0]]), dx_l, 1, kernel, eta=eta)
        s = left[0] * dx_l / m_l[0]
        m = rho * dx / s
        h = h_l[0] / dx_l * dx
        return U.state(x, v, m, h, A=p / rho**gamma)

    def exact(snap):
        x = np.asarray(snap["x"])[:, 0]
        t = float(snap["t"])
        if t <= 0:
            e = {k: np.where(x < 0, a, b) for k, a, b in zip(("rho", "u", "p"), left, right)}
        else:
            e = riemann.solve(left, right, gamma, x, t, x0=0.0)
        return {"rho": e["rho"], "vx": e["u"], "pressure": e["p"], "mask": np.abs(x) <= 0.4}

    return Scene(name=name, description=name, model=model, t_end=t_end, initial=initial,
                 default_n=n, dimension=1, n_outputs=5,
                 dissipation=dissipation or {"viscosity": {"alpha": 1.0, "beta": 2.0},
                                             "conductivity": {"alpha": 1.0}},
                 exact=exact)


def lattice_2d(name, model, n, jitter, t_end, seed=1, rho=1.0, kernel="cubic_spline",
               q=2.0, dissipation=None, fields=None):
    def initial(nn):
        rng = np.random.default_rng(seed)
        dx = 1.0 / nn
        x = U.grid([nn, nn], [0, 0], [1, 1]) + rng.uniform(-jitter, jitter, (nn * nn, 2)) * dx
        x = np.mod(x, 1.0)
        m = np.full(nn * nn, rho * dx * dx)
        st = U.state(x, np.zeros_like(x), m, np.full(nn * nn, q * dx))
        for k, f in (fields or {}).items():
            st[k] = np.full(nn * nn, f)
        return st
    return Scene(name=name, description=name, model=model, t_end=t_end,
                 initial=initial, default_n=n, dimension=2, n_outputs=5,
                 dissipation=dissipation or {})


def scaled_sound_wave(L, M, T, n=64):
    """1D sound wave (quintic, h = dx) in units scaled by length L, mass M, time T:
    x -> L x, m -> M m, t -> T t, K -> K (L^2/T^2) / (M/L)^(gamma-1)."""
    g = SW.GAMMA
    K = (1.0 / g) * (L**2 / T**2) / (M / L) ** (g - 1)
    model = SpecBuilder("sound_wave_scaled", 1, "rho*v2/2 - rho*u",
                        {"u": "K*rho**(gamma - 1)/(gamma - 1)"}, {"K": K, "gamma": g},
                        "quintic_spline", smoothing="fixed", box=([0.0], [L], True))
    from lagrange2c.studies.report import sound_wave_variant

    base = sound_wave_variant(1, "quintic_spline", q=1.0)

    def initial(nn):
        st = base.initial(nn)
        return U.state(st["x"] * L, st["v"] * L / T, st["m"] * M, st["h"] * L)

    def exact(snap):
        e = base.exact({"x": np.asarray(snap["x"]) / L, "t": float(snap["t"]) / T})
        return {"rho": e["rho"] * M / L, "vx": e["vx"] * L / T}
    return Scene(name="sound_wave_scaled", description="scaled", model=model, t_end=T,
                 initial=initial, default_n=n, dimension=1, exact=exact)


def offset_sound_wave(offset, n=64):
    from lagrange2c.studies.report import sound_wave_variant

    base = sound_wave_variant(1, "quintic_spline", q=1.0)
    _, size, periodic = base.model.box
    model = dataclasses.replace(base.model, box=([offset], size, periodic))

    def initial(nn):
        st = dict(base.initial(nn))
        st["x"] = st["x"] + offset
        return st

    def exact(snap):
        return base.exact({"x": np.asarray(snap["x"]) - offset, "t": snap["t"]})
    return dataclasses.replace(base, model=model, initial=initial, exact=exact)


def coincident_sound_wave(n=64):
    from lagrange2c.studies.report import sound_wave_variant

    base = sound_wave_variant(1, "quintic_spline", q=1.0)

    def initial(nn):
        st = dict(base.initial(nn))
        x = st["x"].copy()
        x[1] = x[0]
        st["x"] = x
        st["v"] = st["v"].copy()
        st["v"][1] = st["v"][0]
        return st
    return dataclasses.replace(base, initial=initial)


# -------------------------------------------------------------------------- cases
def _run(scene, n, t_end=None, **kw):
    t0 = time.perf_counter()
    s = run_scene(scene, n=n, write_files=False, threads=1, progress=False, t_end=t_end, **kw)
    s["_wall"] = time.perf_counter() - t0
    return s


def _row(case, stresses, s, remark, extra=None):
    final = s["_snapshots"][-1]
    fixed = np.asarray(final.get("fixed", np.zeros(len(final["m"]), bool)), bool)
    rho = np.asarray(final["rho"])[~fixed]
    ok = not s.get("failed") and _finite(final)
    row = {"case": case, "stresses": stresses, "survived": "yes" if ok else "no",
           "steps": int(s["steps"]), "t_reached": float(final["t"]),
           "energy_drift": float(s["energy_rel_error"]),
           "rho_min": float(np.nanmin(rho)), "rho_max": float(np.nanmax(rho)),
           "guard": s.get("failed") or ("non-finite values in the final snapshot"
                                        if not _finite(final) else ""),
           "any_nan": bool(not _finite(final)),
           "remark": remark, "wall_seconds": s["_wall"], "errors": s.get("errors", {})}
    row.update(extra or {})
    log(f"{case:34s} survived={row['survived']:3s} steps={row['steps']:<6d} "
        f"dE={row['energy_drift']:.2g} rho=[{row['rho_min']:.3g}, {row['rho_max']:.3g}] "
        f"{row['guard'][:80]}  ({row['wall_seconds']:.1f} s)")
    return row


def _cases(quick, tiny):
    """Yield rows one at a time (each builds and runs its scene)."""
    small = quick or tiny

    # --- the "123" near-vacuum problem first: tests need it
    s = _run(shock_tube("toro_123", (1.0, -2.0, 0.4), (1.0, 2.0, 0.4), 1.4, 50, 0.15,
                        spacing_ratio=1.0), 50 if small else 200)
    f = s["_snapshots"][-1]
    yield _row("123 double rarefaction", "near vacuum (rho -> 0.02 exact), v = -2 | 2",
               s, f"rho_l1 (|x|<=0.4) = {s['errors'].get('rho_l1', float('nan')):.3g}; "
               "exact centre density "
               f"{riemann.solve((1, -2, .4), (1, 2, .4), 1.4, np.array([0.0]), 0.15)['rho'][0]:.3g}; "
               f"min h / max h = {np.min(f['h']) / np.max(f['h']):.3g}")
    if tiny:
        return

    # --- stiff Tait
    for fac in (10, 100):
        n, te = (10, 0.3) if small else (20, 0.5)
        s = _run(dam_break_c0(fac, n, te), n, te)
        vmax = max(float(np.linalg.norm(sn["v"], axis=1).max()) for sn in s["_snapshots"])
        c0 = fac * math.sqrt(2 * DB.G * DB.H)
        yield _row(f"dam break, Tait gamma 7, c0 = {fac} v_max", "stiff EOS, dt ~ h/c0",
                   s, f"c0 = {c0:.3g}, max |v| = {vmax:.3g}; max compression rho/rho0 - 1 = "
                   f"{float(np.max(s['_snapshots'][-1]['rho']) - 1):.2g} (the low rho_min is the "
                   f"free-surface summation deficit); t = {te}")
    for c0, delta in ((10, 0.1), (100, 0.01)):
        sc = tait_pulse(c0, delta, t_end=0.5 / c0 * 2)
        s = _run(sc, 200 if small else 400)
        vmax = max(float(np.abs(sn["v"]).max()) for sn in s["_snapshots"])
        yield _row(f"1D Tait pulse, c0 = {c0}, drho/rho = {delta}",
                   "stiff EOS, c0 = 10 / 100 v_max", s,
                   f"max |v| = {vmax:.3g} (linear: c0 delta/2 = {c0 * delta / 2:.3g}); no viscosity")

    # --- Sedov, all energy in one particle
    n = 16 if small else 32
    sc = dataclasses.replace(get("sedov_2d"), initial=lambda nn: SEDOV.initial(nn, 2, "particle"),
                             n_outputs=4)
    s = _run(sc, n, 0.05 if small else 0.1)
    d = s.get("diagnostics", {})
    yield _row("Sedov 2D, E in one particle", "u contrast 1e7:1 between neighbours", s,
               f"shock radius {d.get('shock_radius', float('nan')):.3g} vs "
               f"{d.get('shock_radius_exact', float('nan')):.3g} exact; peak rho "
               f"{d.get('rho_max', float('nan')):.3g} (exact 4)")

    # --- strong shock tubes
    s = _run(shock_tube("tube_p1e5", (1.0, 0.0, 1.0), (0.125, 0.0, 1e-5), 1.4, 100, 0.1),
             100 if small else 400)
    yield _row("shock tube, P ratio 1e5", "Mach ~ 70 shock, rho 1 | 0.125", s,
               f"rho_l1 (|x|<=0.4) = {s['errors'].get('rho_l1', float('nan')):.3g}; equal masses")
    g = 5.0 / 3.0
    s = _run(shock_tube("leblanc", (1.0, 0.0, (g - 1) * 0.1), (1e-3, 0.0, (g - 1) * 1e-10), g,
                        100, 2.0, spacing_ratio=10.0), 100 if small else 400, 2.0)
    yield _row("LeBlanc (1, 2/3e-1) | (1e-3, 2/3e-10)", "P ratio 1e9, rho ratio 1e3", s,
               f"rho_l1 (|x|<=0.4) = {s['errors'].get('rho_l1', float('nan')):.3g}; spacing "
               "ratio 10, mass ratio 100 (equal masses impossible at 1000:1 in this box); "
               "t_end 2 (LeBlanc's t = 6 on [0, 9] scaled)")

    # --- density contrast 1000:1 in pressure equilibrium (1D contact at rest)
    sc = shock_tube("contact_1000", (1000.0, 0.0, 1.0), (1.0, 0.0, 1.0), 1.4, 100, 0.5,
                    spacing_ratio=10.0)
    s = _run(sc, 100 if small else 400)
    f = s["_snapshots"][-1]
    p = np.asarray(f["pressure"])
    yield _row("contact 1000:1, P equal, at rest", "density contrast, mass ratio 100", s,
               f"max |v| = {float(np.abs(f['v']).max()):.3g} (exact 0); P in "
               f"[{p.min():.3g}, {p.max():.3g}] (exact 1); spacing ratio 10")

    # --- pairing / tensile instability: cubic h = 2 dx vs Wendland C4 h = 2 dx
    n = 16 if small else 24
    for kern in ("cubic_spline", "wendland_c4"):
        model = SpecBuilder(f"pairing_{kern}", 2, "rho*v2/2 - rho*u",
                            {"u": "K*rho**(gamma - 1)/(gamma - 1)"}, {"K": 0.6, "gamma": 5 / 3},
                            kern, smoothing="fixed", box=([0, 0], [1, 1], True))
        sc = lattice_2d(f"pairing_{kern}", model, n, 0.1, 2.0 if small else 4.0, kernel=kern,
                        q=2.0, dissipation={"viscosity": {"alpha": 1.0, "beta": 2.0}})
        s = _run(sc, n)
        x0, x1 = s["_snapshots"][0]["x"], s["_snapshots"][-1]["x"]
        dx = 1.0 / n
        r0, r1 = min_pair_distance(x0, [1, 1]) / dx, min_pair_distance(x1, [1, 1]) / dx
        close = _pairs_closer(x1, [1, 1], 0.3 * dx)
        yield _row(f"pairing: {kern}, h = 2 dx", "pairing instability (large eta)", s,
                   f"min pair distance {r0:.2f} dx -> {r1:.2f} dx; pairs closer than 0.3 dx: "
                   f"{close}; jittered lattice +-0.1 dx, viscosity alpha 1",
                   {"min_pair_distance_dx": [r0, r1], "pairs_below_0.3dx": close})

    # --- negative pressure: Tait below rho0, with and without the clamp
    n = 16 if small else 24
    for clamp in (False, True):
        model = tait_model(f"tension_{'clamp' if clamp else 'free'}", 2, 10.0**2 / 7, clamp=clamp)
        sc = lattice_2d(f"tension_{clamp}", model, n, 0.05, 0.5, rho=0.95,
                        kernel="quintic_spline", q=1.0)
        s = _run(sc, n)
        x0, x1 = s["_snapshots"][0]["x"], s["_snapshots"][-1]["x"]
        dx = 1.0 / n
        r0, r1 = min_pair_distance(x0, [1, 1]) / dx, min_pair_distance(x1, [1, 1]) / dx
        p0 = float(np.mean(s["_snapshots"][0]["pressure"]))
        yield _row(f"Tait rho = 0.95 rho0, {'P >= 0 clamp' if clamp else 'no clamp'}",
                   "negative pressure (tensile instability)" if not clamp else "clamped tension",
                   s, f"mean P(0) = {p0:.3g}; min pair distance {r0:.2f} dx -> {r1:.2f} dx; "
                   "c0 = 10, quintic h = dx, lattice jitter +-0.05 dx, no viscosity",
                   {"min_pair_distance_dx": [r0, r1]})

    # --- numerical extremes
    ref = _run(offset_sound_wave(0.0), 64)
    e_ref = ref["errors"]["rho_l1"]
    yield _row("sound wave (reference, offset 0)", "baseline for the next rows", ref,
               f"rho_l1 = {e_ref:.3g}")
    s = _run(offset_sound_wave(1e6), 64)
    e = s["errors"].get("rho_l1", float("nan"))
    yield _row("sound wave translated by 1e6", "round-off in x (ulp(1e6) = 1.2e-10 = 7.5e-9 dx)",
               s, f"rho_l1 = {e:.3g} ({e / e_ref:.3g} x reference)", {"error_ratio": e / e_ref})
    scales = [(1e-20, 1.0, 1.0), (1e20, 1.0, 1.0), (1.0, 1e-20, 1.0), (1.0, 1.0, 1e20),
              (1e20, 1e20, 1e20), (1e-20, 1e20, 1e-20)]
    if small:
        scales = [scales[0], scales[1], scales[4], scales[5]]
    for L, M, T in scales:
        s = _run(scaled_sound_wave(L, M, T), 64)
        e = s["errors"].get("rho_l1", float("nan")) / (M / L)
        yield _row(f"units L={L:g} M={M:g} T={T:g}", "unit scales (dimensionless error)", s,
                   f"rho_l1 / (M/L) = {e:.3g} ({e / e_ref:.3g} x reference)",
                   {"error_ratio": e / e_ref})
    s = _run(coincident_sound_wave(), 64)
    f = s["_snapshots"][-1]
    sep = float(abs(f["x"][1, 0] - f["x"][0, 0]))
    yield _row("two coincident particles", "r_ij = 0 (0/0 direction)", s,
               f"separation at the end {sep:.3g} (dx = {1 / 64:.3g}); rho at the pair "
               f"{float(f['rho'][0]):.3g}; rho_l1 = {s['errors'].get('rho_l1', float('nan')):.3g}")


def float32_row():
    return {"case": "float32", "stresses": "single precision", "survived": "n/a", "steps": 0,
            "energy_drift": float("nan"), "rho_min": float("nan"), "rho_max": float("nan"),
            "guard": "", "any_nan": False,
            "remark": "not offered: lagrange2c emits double-precision C only", "t_reached": 0.0}


def _fmt(v):
    if isinstance(v, float):
        return "–" if not math.isfinite(v) else f"{v:.3g}"
    return str(v).replace("|", "\\|")


def write_outputs(out, rows, mode, wall):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "stability.json", json.dumps({"mode": mode, "rows": rows,
                                                    "wall_seconds": wall},
                                                   indent=1, default=float) + "\n")
    cmd = "lagrange2c stability" + (" --quick" if mode == "quick" else "") + f" --out {out}"
    L = [f"# Stability battery ({mode})", "",
         f"Reproduce: `{cmd}`. Every run single-threaded, double precision; "
         f"total {wall:.0f} s. *survived*: the run reached t_end with finite values; "
         "*guard*: the C's error message when it stopped (the row then describes the last "
         "good snapshot); *energy drift*: |E(t_end) − E0|/|E0| of the total (kinetic + "
         "internal + potential) energy; density range over the moving particles at the end.",
         "", "| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for r in rows:
        L.append("| " + " | ".join(_fmt(r.get(c, "")) for c in COLUMNS) + " |")
    L += ["", "## Cases", ""]
    for r in rows:
        L.append(f"* **{r['case']}** ({r['stresses']}): "
                 + ("survived" if r["survived"] == "yes" else
                    ("not run" if r["survived"] == "n/a" else
                     f"stopped at t = {r.get('t_reached', 0):.3g} by: {r['guard']}"))
                 + f". {r['remark']}.")
    L.append("")
    write_text(out / "stability.md", "\n".join(L))


def run_battery(out="lagrange2c-stability", quick=False, *, tiny=False):
    mode = "tiny" if tiny else ("quick" if quick else "full")
    t0 = time.perf_counter()
    log(f"{mode} battery into {out}")
    rows = []
    for row in _cases(quick, tiny):
        rows.append(row)
    rows.append(float32_row())
    write_outputs(out, rows, mode, time.perf_counter() - t0)
    log(f"wrote {Path(out) / 'stability.md'}")
    return rows
