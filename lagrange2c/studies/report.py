"""`lagrange2c report`: error against run time (work-precision), convergence order
and the symplectic integrator's energy error against the time step, for the built-in
scenes with several kernels and smoothing modes, and our default schemes against every
PySPH scheme at equal n, equal wall time and equal error (report_compare.py; PySPH's
runs from the committed JSON of benchmarks/pysph/peer_report.py).

    run_report(out, quick, peer_json=None) -> Path of out/report.md

Writes report.md (tables, figures, the command), PNG figures and results.json (every
raw number). Kernel variants are the scenes' own models with another kernel or
smoothing (dataclasses.replace on the scene's SpecBuilder) and their own initial
conditions, with masses divided by the lattice sum S of the kernel used, so each
variant starts from the intended summed density (see docs/scenes.md, "Masses from
the kernel's lattice sum").
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from lagrange2c.errors import SpecError
from lagrange2c.fileio import write_text
from lagrange2c.simulate.driver import run_scene
from lagrange2c.simulate.scenes import _util as U
from lagrange2c.simulate.scenes import get
from lagrange2c.simulate.scenes import sound_wave as SW
from lagrange2c.studies import report_compare as RC
from lagrange2c.studies.peer import COMPARE, our_norms, t_end_of
from lagrange2c.studies.report_cold import cold_run

# PySPH's runs are measured once by benchmarks/pysph/peer_report.py (in its venv) and
# committed; the report reads them from --peer-json, by default this file of --peer-root.
PEER_JSON = Path("benchmarks") / "results" / "peer_report.json"
DEFAULT_SW1 = "cubic h=dx (default)"


def log(msg):
    print(f"[report] {msg}", file=sys.stderr, flush=True)


# kernels and lattice sums: one implementation, shared with the scenes
from lagrange2c.simulate.scenes._util import lattice_q, lattice_sum  # noqa: E402


# ------------------------------------------------------------------- scene variants
def sound_wave_variant(d, kernel, *, q=None, eta=None, amplitude=SW.AMPLITUDE):
    """The d-D sound wave with another kernel, fixed h = q dx or adaptive h (eta),
    and optionally another amplitude."""
    base = get(f"sound_wave_{d}d")
    model = dataclasses.replace(base.model, kernel=kernel)
    if eta is not None:
        model = dataclasses.replace(model, smoothing="adaptive", eta=eta)
    qq = lattice_q(kernel, d, q=q, eta=eta)
    s = lattice_sum(kernel, d, qq)

    def initial(n):
        dx = 1.0 / n
        x0 = U.grid([n] * d, [0.0] * d, [1.0] * d)
        k = 2 * math.pi / SW.WAVELENGTH
        x = x0.copy()
        x[:, 0] = np.mod(x0[:, 0] + amplitude * np.cos(k * x0[:, 0]) / k, 1.0)
        m = np.full(len(x), SW.RHO0 * dx**d / s)
        h = np.full(len(x), qq * dx)
        v = np.zeros_like(x)
        v[:, 0] = SW.sw.solution(x[:, 0], 0.0, SW.RHO0, SW.P0, SW.GAMMA, amplitude,
                                 SW.WAVELENGTH)["v"]
        return U.state(x, v, m, h)

    def exact(snap):
        e = SW.sw.solution(np.asarray(snap["x"])[:, 0], float(snap["t"]), SW.RHO0, SW.P0,
                           SW.GAMMA, amplitude, SW.WAVELENGTH)
        return {"rho": e["rho"], "vx": e["v"], "pressure": e["p"]}

    return dataclasses.replace(base, model=model, initial=initial, exact=exact, plot=None)


def adaptive_variant(scene, kernel, eta):
    """An adaptive-h scene (sod, gresho, sedov) with another kernel and eta: masses
    rescaled by S_old/S_new, h by q_new/q_old (the C converges h anyway); for an
    entropy field A carrying a deposited energy (sedov) A is rescaled so that the
    total energy sum m u is unchanged."""
    old, eta_old = scene.model.kernel, scene.model.eta
    d = scene.dimension
    model = dataclasses.replace(scene.model, kernel=kernel, eta=eta)
    q_old, q_new = lattice_q(old, d, eta=eta_old), lattice_q(kernel, d, eta=eta)
    mass_factor = lattice_sum(old, d, q_old) / lattice_sum(kernel, d, q_new)
    keep_energy = scene.name.startswith("sedov")

    def initial(n):
        st = dict(scene.initial(n))
        st["m"] = st["m"] * mass_factor
        st["h"] = st["h"] * q_new / q_old
        if keep_energy and "A" in st:
            st["A"] = st["A"] / mass_factor
        return st

    return dataclasses.replace(scene, model=model, initial=initial, plot=None)


# --------------------------------------------------------------------- the sweep plan
ETA = {"cubic_spline": 1.2, "quintic_spline": 1.2, "wendland_c2": 1.3, "wendland_c4": 1.5,
       "wendland_c6": 1.6}


def plan(mode):
    """[(scene name, label, builder(), resolutions, t_end, error key, dx(n))]."""
    quick, tiny = mode == "quick", mode == "tiny"
    P = []

    def sw(d, label, ns, **kw):
        k = kw.pop("kernel")
        P.append((f"sound_wave_{d}d", label, lambda: sound_wave_variant(d, k, **kw), ns, None,
                  "rho_l1", lambda n: 1.0 / n))

    def scene(name, label, ns):  # the scene as `lagrange2c run` runs it
        P.append((name, label, lambda: get(name), ns, None, "rho_l1", lambda n: 1.0 / n))

    n1 = COMPARE["sound_wave_1d"].ns[mode]
    scene("sound_wave_1d", DEFAULT_SW1, n1)
    if tiny:
        return P
    sw(1, "quintic h=dx (before issue 20)", n1, kernel="quintic_spline", q=1.0)
    sw(1, "quintic adaptive eta=1.0", n1, kernel="quintic_spline", eta=1.0)
    if not quick:
        sw(1, "quintic h=1.2dx (lattice-error control)", n1, kernel="quintic_spline", q=1.2)
        sw(1, "wendland_c2 h=1.5dx", n1, kernel="wendland_c2", q=1.5)
        sw(1, "wendland_c4 h=1.5dx", n1, kernel="wendland_c4", q=1.5)
        sw(1, "wendland_c6 h=1.6dx", n1, kernel="wendland_c6", q=1.6)
    n2 = COMPARE["sound_wave_2d"].ns[mode]
    scene("sound_wave_2d", "wendland_c4 h=1.3dx (default)", n2)
    sw(2, "cubic h=dx (its square lattice unstable: docs/scenes.md)", n2, kernel="cubic_spline", q=1.0)
    sw(2, "quintic h=dx", n2, kernel="quintic_spline", q=1.0)
    if not quick:
        sw(2, "wendland_c4 h=2dx", n2, kernel="wendland_c4", q=2.0)
        sw(2, "quintic adaptive eta=1.0", n2, kernel="quintic_spline", eta=1.0)
        sw(2, "wendland_c6 h=1.6dx", n2, kernel="wendland_c6", q=1.6)

    def ad(name, kernels, ns, t_end, key, dx):
        for k in kernels:
            sc = get(name)
            if k == sc.model.kernel:
                label, build = f"{k} eta={sc.model.eta} (default)", (lambda sc=sc: sc)
            else:
                label = f"{k} eta={ETA[k]}"
                build = (lambda sc=sc, k=k: adaptive_variant(sc, k, ETA[k]))  # noqa: E731
            P.append((name, label, build, ns, t_end, key, dx))

    n_sod = COMPARE["sod"].ns[mode]
    # the default (Wendland C4, issue 20), the other kernels with its dissipation, and the
    # scheme before issue 20 (benchmarks/results/sod_accuracy.md has every norm and PySPH's
    # TSPH, ADKE and MAGMA2 at equal n)
    ad("sod", ["wendland_c4", "quintic_spline", "cubic_spline"], n_sod, None, "rho_l1_window",
       lambda n: 0.5 / n)
    P.append(("sod", "sod_classic: quintic eta=1.2, alpha 1 (before issue 20)",
              lambda: get("sod_classic"), n_sod, None, "rho_l1_window", lambda n: 0.5 / n))
    ad("gresho", ["quintic_spline", "cubic_spline"] + ([] if quick else ["wendland_c4"]),
       COMPARE["gresho"].ns[mode], t_end_of("gresho", mode), "speed_l1",
       lambda n: 1.0 / n)
    ad("sedov_2d", ["wendland_c4", "cubic_spline"] + ([] if quick else ["quintic_spline"]),
       COMPARE["sedov_2d"].ns[mode], t_end_of("sedov_2d", mode), "rho_l1",
       lambda n: 1.0 / n)
    return P


def _error_of(summary, key):
    if key in summary.get("errors", {}):
        return summary["errors"][key]
    return summary.get("diagnostics", {}).get(key, float("nan"))


def fit_order(dx, err):
    """Least-squares slope of log err against log dx (NaN with < 2 finite points)."""
    dx, err = np.asarray(dx, float), np.asarray(err, float)
    ok = np.isfinite(err) & (err > 0)
    if ok.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(dx[ok]), np.log(err[ok]), 1)[0])


def start_up_seconds():
    """Interpreter start and the imports a `lagrange2c run` needs, timed in a fresh process
    (the report's runs share one process, so each would otherwise show none)."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import lagrange2c.cli, lagrange2c.simulate.driver"],
                   check=True, env=dict(os.environ, OMP_NUM_THREADS="1"))
    return time.perf_counter() - t0


def sweep(mode, start_up=0.0):
    rows, seen = [], set()
    for scene_name, label, build, ns, t_end, key, dx in plan(mode):
        scene = build()
        for n in ns:
            t0 = time.perf_counter()
            s = run_scene(scene, n=n, write_files=False, threads=1, progress=False, t_end=t_end)
            total = time.perf_counter() - t0
            err = _error_of(s, key)
            default = "(default)" in label
            row = {"code": "lagrange2c", "scene": scene_name, "scheme": label, "n": n,
                   "particles": s["n"], "default": default,
                   "dx": dx(n), "t_end": s["t_end"], "steps": s["steps"],
                   "wall_seconds": s["wall_seconds"], "error_key": key, "error": err,
                   "errors": s["errors"], "diagnostics": {k: v for k, v in
                                                          s.get("diagnostics", {}).items()
                                                          if np.isscalar(v)},
                   # first run of a scheme: its C may come from an empty cache
                   "cold": (scene_name, label) not in seen,
                   "seconds": {"start_up": start_up, "compile": total - s["wall_seconds"],
                               "integration": s["wall_seconds"]},
                   "energy_rel_error": s["energy_rel_error"],
                   "momentum_abs_error": s["momentum_abs_error"],
                   "failed": s.get("failed")}
            seen.add((scene_name, label))
            if default and scene_name in COMPARE and not s.get("failed"):
                row["norms"] = our_norms(scene_name, s)
            if scene_name.startswith("sound_wave_") and not s.get("failed"):
                row["wave"] = wave_modes(scene, s["_snapshots"])
            rows.append(row)
            log(f"{scene_name:14s} {label:34s} n={n:<4d} N={s['n']:<6d} steps={s['steps']:<5d} "
                f"{key}={err:.3g}  {s['wall_seconds']:.3g} s"
                + (f"  FAILED: {s['failed']}" if s.get("failed") else ""))
    return rows


def add_cold_runs(rows, mode):
    """For each compared scene, our default at its smallest n once more in a fresh process
    (report_cold.cold_run): from an empty compile cache ("cold_run") and from the user's
    cache, which the sweep filled ("warm_run": the command a user repeats)."""
    from lagrange2c.run.jit import cache_dir

    for scene in COMPARE:
        mine = [r for r in rows if r["scene"] == scene and r.get("norms")]
        if not mine:
            continue
        first = min(mine, key=lambda r: r["n"])
        for key, cache in (("cold_run", None), ("warm_run", cache_dir())):
            c = first[key] = cold_run(scene, first["n"], t_end_of(scene, mode), cache=cache)
            log(f"{scene:14s} {key} n={first['n']}: "
                + (c["failed"] if c.get("failed") else
                   " ".join(f"{k} {v:.3g} s" for k, v in c["seconds"].items())))


def wave_modes(scene, snaps):
    """Where a sound wave's error comes from: rho L1 at t = 0 (the density sum of the
    initial particles: smoothing and lattice sums) and at the end, and the end's density
    mode (projection on sin, cos of k x - w t) as amplitude / A and phase lead [rad]."""
    out = {}
    for key, snap in (("t0", snaps[0]), ("end", snaps[-1])):
        drho = np.asarray(snap["rho"]) - scene.exact(snap)["rho"]
        out[f"rho_l1_{key}"] = float(np.mean(np.abs(drho)))
    snap = snaps[-1]
    k = 2 * math.pi / SW.WAVELENGTH
    ph = k * (np.asarray(snap["x"])[:, 0] - SW.sw.sound_speed(SW.RHO0, SW.P0, SW.GAMMA)
              * float(snap["t"]))
    r = np.asarray(snap["rho"]) - SW.RHO0
    a, b = 2 * np.mean(r * np.sin(ph)), 2 * np.mean(r * np.cos(ph))
    out["amplitude"] = float(math.hypot(a, b) / (SW.RHO0 * SW.AMPLITUDE))
    out["phase"] = float(math.atan2(b, a))
    return out


def wave_table(rows):
    """Markdown lines: wave_modes of every sound-wave run."""
    L = ["## Sound waves: where the error comes from", "",
         "rho L1 of the initial particles' density sum (t = 0) and at the end; the end's "
         "density mode as amplitude / A and phase lead (rad; exact: 1 and 0). At fixed h/dx "
         "the t = 0 error (the kernel's smoothing and its lattice sums) and the phase error "
         "(the lattice sums in the sound speed) do not fall to zero with n; the kernel and h/dx "
         "set both.", "",
         "| scene | scheme | n | steps | rho L1 t = 0 | rho L1 end | amplitude / A | phase |",
         "|---|---|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        w = r.get("wave")
        if w:
            L.append(f"| {r['scene']} | {r['scheme']} | {r['n']} | {r['steps']} | "
                     f"{w['rho_l1_t0']:.3g} | {w['rho_l1_end']:.3g} | {w['amplitude']:.4f} | "
                     f"{w['phase']:+.4f} |")
    return L + [""]


def energy_vs_dt(mode):
    """Fixed-dt runs of a large-amplitude (A = 0.05, smooth until t ~ 2.4) 1D sound
    wave: max over the snapshots of |E(t) - E0|/|E0|, against dt."""
    n, t_end = (32, 0.25) if mode == "tiny" else (64, 0.5)
    dts = [0.004, 0.002] if mode == "tiny" else [0.008, 0.004, 0.002, 0.001, 0.0005]
    scene = sound_wave_variant(1, "quintic_spline", q=1.0, amplitude=0.05)
    rows = []
    for dt in dts + [0.0]:
        s = run_scene(scene, n=n, write_files=False, threads=1, progress=False, t_end=t_end,
                      dt_fixed=dt)
        snaps = s["_snapshots"]
        e0 = float(snaps[0]["total_energy"])
        e = np.array([float(sn["total_energy"]) for sn in snaps])
        ekin0 = float(0.5 * np.sum(snaps[0]["m"] * (np.asarray(snaps[0]["v"]) ** 2).sum(1)))
        rows.append({"dt": dt if dt else t_end / s["steps"], "fixed": bool(dt), "n": n,
                     "t_end": s["t_end"], "steps": s["steps"],
                     "max_rel_energy_error": float(np.max(np.abs(e - e0)) / abs(e0)),
                     "final_rel_energy_error": s["energy_rel_error"],
                     "max_energy_error_over_kinetic": float(np.max(np.abs(e - e0)) / ekin0),
                     "wall_seconds": s["wall_seconds"], "failed": s.get("failed")})
        log(f"energy vs dt: dt={rows[-1]['dt']:.3g}{'' if dt else ' (Courant 0.3)'} "
            f"max|dE|/E0={rows[-1]['max_rel_energy_error']:.3g}")
    fixed = [r for r in rows if r["fixed"]]
    order = fit_order([r["dt"] for r in fixed], [r["max_rel_energy_error"] for r in fixed])
    return {"scene": "sound_wave_1d, quintic h=dx, A=0.05", "n": n, "t_end": t_end,
            "rows": rows, "fitted_order": order}


class PeerJSONError(SpecError):
    """The peer JSON is unreadable or lacks the fields the report needs."""


def load_peer(path):
    """The committed PySPH runs (benchmarks/pysph/peer_report.py), or (None, why)."""
    path = Path(path)
    if not path.exists():
        return None, f"{path} not found (make it with benchmarks/pysph/peer_report.py): " \
                     "PySPH comparison skipped"
    try:
        doc = json.loads(path.read_text())
        for r in doc["rows"]:
            if not ({"scene", "scheme", "n", "t_end", "steps", "errors"} <= set(r)
                    and {"start_up", "compile", "integration"} <= set(r["seconds"])):
                raise KeyError(f"row {r.get('scene')}/{r.get('scheme')}/{r.get('n')}")
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise PeerJSONError(f"{path}: not a peer_report.json ({e})") from None
    for r in doc["rows"]:
        r.setdefault("code", "pysph")
    return doc, None


# ---------------------------------------------------------------------------- figures
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _curves(rows):
    out = {}
    for r in rows:
        out.setdefault((r["scene"], r["scheme"]), []).append(r)
    return out


DX = {"sod": lambda n: 0.5 / n}


def peer_rows(peer, mode):
    """The PySPH rows at this mode's resolutions and end times."""
    if not peer:
        return []
    return [r for r in peer["rows"] if r["scene"] in COMPARE
            and r["n"] in COMPARE[r["scene"]].ns[mode]
            and abs(r["t_end"] - t_end_of(r["scene"], mode)) <= 1e-3 * t_end_of(r["scene"], mode)]


def ours_default(rows):
    """Our default scheme's rows per scene, in the common row format (errors = the norms)."""
    return [dict(r, errors=r["norms"]) for r in rows if r.get("norms")]


def _peer_curves(prows):
    """{scene: {label: [(dx, err of the scene's first norm, integration wall, n)]}}."""
    out = {}
    for r in sorted(prows, key=lambda r: r["n"]):
        norm = COMPARE[r["scene"]].norms[0]
        dx = DX.get(r["scene"], lambda n: 1.0 / n)(r["n"])
        label = f"PySPH {RC.scheme_label(r['scene'], r['scheme'])}"
        out.setdefault(r["scene"], {}).setdefault(label, []).append(
            (dx, r["errors"][norm], r["seconds"]["integration"], r["n"]))
    return out


def peer_figures(out, ours, prows):
    """peer_<scene>.png: work-precision of our default and every PySPH scheme, a column
    per norm, rows: integration wall time and end-to-end (warm) wall time."""
    plt = _plt()
    files = []
    wc = RC.compile_charges(ours + prows)
    for scene, c in COMPARE.items():
        mine = [r for r in ours if r["scene"] == scene]
        theirs = [r for r in prows if r["scene"] == scene]
        if not mine or not theirs:
            continue
        fig, axes = plt.subplots(2, len(c.norms), figsize=(4.8 * len(c.norms), 7.2),
                                 squeeze=False)
        for j, norm in enumerate(c.norms):
            for i, kind in enumerate(RC.COSTS):
                ax = axes[i][j]
                for (sc, code, scheme), rs in RC.curves(mine + theirs).items():
                    if sc != scene:
                        continue
                    xs, ys = RC._points(rs, norm, kind, wc)
                    ax.loglog(xs, ys, "o-" if code == "lagrange2c" else "s--",
                              label=f"{code} {RC.scheme_label(scene, scheme)}",
                              lw=2.2 if code == "lagrange2c" else 1)
                ax.set_xlabel("integration wall [s]" if kind == "integration"
                              else "end-to-end wall, warm [s]")
                ax.set_ylabel(f"L1 {norm}")
                ax.grid(True, which="both", alpha=0.3)
                ax.set_title(f"{scene}: {norm}", fontsize=9)
        axes[0][0].legend(fontsize=6)
        fig.tight_layout()
        name = f"peer_{scene}.png"
        fig.savefig(out / name, dpi=80)
        plt.close(fig)
        files.append(name)
    return files


def figures(out, rows, energy, prows):
    plt = _plt()
    files = []
    curves = _curves(rows)
    pc = _peer_curves(prows)
    for scene in dict.fromkeys(r["scene"] for r in rows):
        key = next(r["error_key"] for r in rows if r["scene"] == scene)
        for kind in ("work_precision", "convergence"):
            fig, ax = plt.subplots(figsize=(6.4, 4.6))
            for (sc, label), rs in curves.items():
                if sc != scene:
                    continue
                xs = [r["wall_seconds"] if kind == "work_precision" else r["dx"] for r in rs]
                ys = [r["error"] for r in rs]
                lab = label if kind == "work_precision" else \
                    f"{label} (order {fit_order([r['dx'] for r in rs], ys):.2f})"
                ax.loglog(xs, ys, "o-", label=lab)
            for label, pts in pc.get(scene, {}).items():
                xs = [p[2] if kind == "work_precision" else p[0] for p in pts]
                ys = [p[1] for p in pts]
                lab = label if kind == "work_precision" else \
                    f"{label} (order {fit_order([p[0] for p in pts], ys):.2f})"
                ax.loglog(xs, ys, "s--", label=lab)
            ax.set_xlabel("wall time [s] (1 thread)" if kind == "work_precision"
                          else "particle spacing dx")
            ax.set_ylabel(f"L1 error ({key})")
            ax.set_title(f"{scene}: {'work-precision' if kind == 'work_precision' else 'convergence'}")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=7)
            fig.tight_layout()
            name = f"{kind}_{scene}.png"
            fig.savefig(out / name, dpi=90)
            plt.close(fig)
            files.append(name)
    fixed = [r for r in energy["rows"] if r["fixed"]]
    if fixed:
        fig, ax = plt.subplots(figsize=(6.4, 4.6))
        dts = np.array([r["dt"] for r in fixed])
        es = np.array([r["max_rel_energy_error"] for r in fixed])
        ax.loglog(dts, es, "o-", label=f"leapfrog, fixed dt (fitted order {energy['fitted_order']:.2f})")
        ax.loglog(dts, es[-1] * (dts / dts[-1]) ** 2, "k:", label="dt^2")
        cour = [r for r in energy["rows"] if not r["fixed"]]
        if cour:
            ax.loglog([cour[0]["dt"]], [cour[0]["max_rel_energy_error"]], "r*", ms=10,
                      label="Courant 0.3 (mean dt)")
        ax.set_xlabel("time step dt")
        ax.set_ylabel("max |E(t) - E0| / |E0|")
        ax.set_title(energy["scene"])
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "energy_vs_dt.png", dpi=90)
        plt.close(fig)
        files.append("energy_vs_dt.png")
    return files


# ----------------------------------------------------------------------------- report
def _g(x, fmt=".3g"):
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


def write_markdown(out, mode, rows, energy, peer, prows, note, files, wall_total):
    cmd = {"quick": "lagrange2c report --quick --out " + str(out),
           "full": "lagrange2c report --out " + str(out)}.get(mode, f"run_report({str(out)!r}, tiny)")
    L = [f"# Error against run time ({mode} sweep)", "",
         f"Reproduce: `{cmd}` (or `python -m lagrange2c.cli report{' --quick' if mode == 'quick' else ''} "
         f"--out DIR`; `--peer-json FILE` for another PySPH file; PySPH's side: "
         f"`python benchmarks/pysph/peer_report.py --mode {'quick' if mode == 'tiny' else mode}`). "
         "Every end time is stated in the tables (column t_end). "
         f"Machine: {platform.machine()} {os.cpu_count()} cores "
         f"(shared, noisy), Python {platform.python_version()}; every run single-threaded. "
         f"Total {wall_total:.0f} s.", "",
         "Errors are the scenes' L1 errors (mean |SPH − exact| over the particles): "
         "`rho_l1` for the sound waves (A = 1e-4) and Sedov, `rho_l1_window` (|x| ≤ 0.4) for "
         "Sod, `speed_l1` (|v| against v_φ) for Gresho. Wall time is `run_scene`'s "
         "`wall_seconds` (the step loop, snapshots included; model compilation excluded). "
         "Kernel variants keep each scene's initial conditions and divide the masses by the "
         "kernel's lattice sum, so all start from the intended summed density; adaptive "
         "variants replace eta (cubic 1.2, quintic 1.2, Wendland C2 1.3, C4 1.5, C6 1.6; the "
         "scenes' own kernel keeps the scene's eta). In 1D, h = dx makes the M4/M6 B-splines "
         "exact partitions of unity on the lattice, which removes the constant lattice error "
         "that otherwise stops convergence (a fixed h/dx Wendland kernel plateaus).", ""]
    if note:
        L += [f"**PySPH:** {note}", ""]
    elif peer:
        L += RC.markdown(ours_default(rows), prows, peer, mode)
    L += ["## Summary: fitted convergence order and cost", "",
          "| scene | scheme | t_end | resolutions | error at finest | order | integration wall "
          "at finest [s] | max energy rel. error |",
          "|---|---|---:|---|---:|---:|---:|---:|"]
    for (scene, label), rs in _curves(rows).items():
        L.append(f"| {scene} | {label} | {rs[-1]['t_end']:.4g} | {', '.join(str(r['n']) for r in rs)} | "
                 f"{_g(rs[-1]['error'])} | "
                 f"{_g(fit_order([r['dx'] for r in rs], [r['error'] for r in rs]), '.2f')} | "
                 f"{_g(rs[-1]['wall_seconds'])} | {_g(max(r['energy_rel_error'] for r in rs))} |")
    for scene, cs in _peer_curves(prows).items():
        for label, pts in cs.items():
            L.append(f"| {scene} | {label} | {t_end_of(scene, mode):.4g} | "
                     f"{', '.join(str(p[3]) for p in pts)} | "
                     f"{_g(pts[-1][1])} | {_g(fit_order([p[0] for p in pts], [p[1] for p in pts]), '.2f')} | "
                     f"{_g(pts[-1][2])} | – |")
    L += [""] + wave_table(rows)
    L += ["## Figures", ""]
    for f in files:
        L += [f"![{f}]({f})", ""]
    L += ["## Energy error against the time step (symplectic leapfrog)", "",
          f"{energy['scene']}, n = {energy['n']}, t = {energy['t_end']}, fixed dt "
          f"(`run_scene(..., dt_fixed=dt)`); error = max over the snapshots of |E(t) − E0|/|E0| "
          f"(E0 is mostly internal energy; the kinetic energy is ~{0.5 * 0.05**2 / 2:.1e} of it "
          f"order). Fitted order: **{_g(energy['fitted_order'], '.2f')}** (2 expected).", "",
          "| dt | steps | max rel. energy error | final rel. energy error | error / E_kin(0) |",
          "|---:|---:|---:|---:|---:|"]
    for r in energy["rows"]:
        L.append(f"| {_g(r['dt'])}{'' if r['fixed'] else ' (Courant)'} | {r['steps']} | "
                 f"{_g(r['max_rel_energy_error'])} | {_g(r['final_rel_energy_error'])} | "
                 f"{_g(r['max_energy_error_over_kinetic'])} |")
    L += ["", "## All runs", "",
          "| scene | scheme | n | N | t_end | steps | error | integration wall [s] | "
          "energy rel. error | failed |",
          "|---|---|---:|---:|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        L.append(f"| {r['scene']} | {r['scheme']} | {r['n']} | {r['particles']} | "
                 f"{r['t_end']:.4g} | {r['steps']} | "
                 f"{_g(r['error'])} | {_g(r['wall_seconds'])} | {_g(r['energy_rel_error'])} | "
                 f"{r['failed'] or ''} |")
    L.append("")
    path = out / "report.md"
    write_text(path, "\n".join(L))
    return path


def _clean(x):
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    return x


def run_report(out="lagrange2c-report", quick=False, *, tiny=False, peer=None, peer_root=".",
               peer_json=None, cold=None):
    """Run the sweep (full, quick or tiny) and write out/report.md, figures and
    results.json. peer: compare with PySPH (default: yes unless tiny), from peer_json
    (default: peer_root/benchmarks/results/peer_report.json, made by
    benchmarks/pysph/peer_report.py). cold: also run each compared scene's default once
    from an empty compile cache (default: yes unless tiny)."""
    mode = "tiny" if tiny else ("quick" if quick else "full")
    doc, note = (None, "not compared (tiny mode)")
    if peer if peer is not None else not tiny:
        if peer_json is not None and not Path(peer_json).is_file():
            raise PeerJSONError(f"--peer-json {peer_json}: no such file")
        doc, note = load_peer(peer_json or Path(peer_root) / PEER_JSON)  # before any run
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    log(f"{mode} sweep into {out}")
    rows = sweep(mode, start_up_seconds())
    if cold if cold is not None else not tiny:
        add_cold_runs(rows, mode)
    energy = energy_vs_dt(mode)
    prows = peer_rows(doc, mode)
    files = figures(out, rows, energy, prows) + peer_figures(out, ours_default(rows), prows)
    orders = {f"{s} / {lab}": fit_order([r["dx"] for r in rs], [r["error"] for r in rs])
              for (s, lab), rs in _curves(rows).items()}
    results = {"mode": mode, "runs": rows, "convergence_orders": orders,
               "energy_vs_dt": energy, "pysph_rows": prows, "pysph_note": note,
               "comparison": {sc: RC.compare([r for r in ours_default(rows) if r["scene"] == sc],
                                             [r for r in prows if r["scene"] == sc],
                                             COMPARE[sc].norms, COMPARE[sc].controls)
                              for sc in COMPARE},
               "wall_seconds_total": time.perf_counter() - t0}
    write_text(out / "results.json", json.dumps(_clean(results), indent=1, default=float) + "\n")
    path = write_markdown(out, mode, rows, energy, doc, prows, note, files,
                          time.perf_counter() - t0)
    log(f"wrote {path}")
    return path
