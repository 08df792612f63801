"""What the report compares with PySPH: the scenes, their norms and resolutions, and
the norms of a final snapshot, shared by the report (our runs) and by
benchmarks/pysph/peer_report.py (PySPH's runs, measured with this same code).

    COMPARE[scene] -> Compared(norms, ns[mode], t_end[mode], peer schemes)
    snapshot_norms(scene, snap) -> {norm: error}   (not Sod: see sod_norms)
    our_norms(scene, summary) -> {norm: error}     (a run_scene summary)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lagrange2c.simulate.exact import sedov as S
from lagrange2c.simulate.scenes import get
from lagrange2c.simulate.scenes import sedov as sedov_scene
from lagrange2c.simulate.scenes import sound_wave as sw_scene


@dataclass(frozen=True)
class Compared:
    norms: tuple          # names, in the order the tables show them
    ns: dict              # mode -> resolutions (the scene's n)
    t_end: dict           # mode -> end time (None: the scene's own)
    peer_schemes: tuple   # PySPH schemes (benchmarks/pysph/peer_run.py, sod_peer.py)
    what: str             # one line: what each norm measures
    # of peer_schemes, the controls: not schemes PySPH ships (fixed_h: our own equations
    # written as PySPH Equations, equal errors by construction), shown beside the shipped
    # ones and never picked as the best PySPH scheme
    controls: tuple = ()


COMPARE = {
    "sod": Compared(("rho", "v", "P"), {"tiny": [], "quick": [50, 100, 200],
                                        "full": [50, 100, 200, 400, 800]},
                    {"tiny": None, "quick": None, "full": None},
                    ("tsph", "adke", "mpm", "gsph", "magma2"),
                    "L1 = mean |q - exact| over the particles with |x| <= 0.4 (q = rho, v, P)"),
    "gresho": Compared(("v_phi",), {"tiny": [], "quick": [12, 16, 24], "full": [16, 24, 32, 48]},
                       {"tiny": 0.25, "quick": 0.25, "full": 1.0}, ("mpm", "tsph", "gsph"),
                       "v_phi: mean | |v| - v_phi(r) | over the particles"),
    # Sedov 2D quick: 48 and 64 too, where the kernel's smoothing of the shell (thinner than
    # h at n <= 32) no longer sets both norms (docs/scenes.md); they add ~25-50 s
    "sedov_2d": Compared(("rho", "R_shock"), {"tiny": [], "quick": [16, 24, 32, 48, 64],
                                              "full": [24, 32, 48, 64]},
                         {"tiny": 0.05, "quick": 0.05, "full": 0.1},
                         ("mpm", "psph", "tsph", "magma2"),
                         "rho: mean |rho - exact| over the particles; R_shock: |R - R_exact|/R_exact,"
                         " R the peak radius of the radially binned density (a parabola's vertex)"),
    # sound waves: the schemes of PySPH's sod_shocktube (1D) and kelvin_helmholtz_instability
    # (2D) examples, and the fixed_h control
    "sound_wave_1d": Compared(("rho",), {"tiny": [32, 64], "quick": [32, 64, 128],
                                         "full": [32, 64, 128, 256, 512]},
                              {"tiny": None, "quick": None, "full": None},
                              ("adke", "gsph", "mpm", "tsph", "magma2", "fixed_h"),
                              "rho: mean |rho - exact| over the particles after one period",
                              controls=("fixed_h",)),
    "sound_wave_2d": Compared(("rho",), {"tiny": [], "quick": [12, 16, 24],
                                         "full": [16, 24, 32, 48]},
                              {"tiny": None, "quick": None, "full": None},
                              ("mpm", "tsph", "gsph", "magma2", "fixed_h"),
                              "rho: mean |rho - exact| over the particles after one period",
                              controls=("fixed_h",)),
}


def t_end_of(scene, mode):
    t = COMPARE[scene].t_end[mode]
    return get(scene).t_end if t is None else t


def snapshot_norms(scene, snap):
    """The norms of a final snapshot {x, v, rho, m, h, t} (either code's)."""
    x = np.asarray(snap["x"])
    if scene.startswith("sound_wave_"):
        ex = get(scene).exact(snap)
        return {"rho": float(np.mean(np.abs(np.asarray(snap["rho"]) - ex["rho"])))}
    if scene == "gresho":
        ex = get(scene).exact(snap)
        speed = np.linalg.norm(np.asarray(snap["v"]), axis=1)
        return {"v_phi": float(np.mean(np.abs(speed - ex["speed"])))}
    if scene == "sedov_2d":
        ex = get(scene).exact(snap)
        t, d = float(snap["t"]), x.shape[1]
        r_ex = S.shock_radius(sedov_scene.E, sedov_scene.RHO0, t, sedov_scene.GAMMA, d)
        return {"rho": float(np.mean(np.abs(np.asarray(snap["rho"]) - ex["rho"]))),
                "R_shock": abs(sedov_scene.shock_radius(snap) - r_ex) / r_ex}
    raise ValueError(f"no snapshot norms for scene {scene!r}")


def sod_norms(diagnostics):
    return {"rho": diagnostics["rho_l1_window"], "v": diagnostics["vx_l1_window"],
            "P": diagnostics["pressure_l1_window"]}


def our_norms(scene, summary):
    if scene == "sod":
        return sod_norms(summary["diagnostics"])
    return snapshot_norms(scene, summary["_snapshots"][-1])


def initial_for_peer(scene, n, sc=None):
    """lagrange2c's initial state of the scene as arrays for PySPH: x, v, m, h, the kernel
    name and the specific internal energy e (gas scenes: of the entropy A at rho = 1; sound
    waves: of the polytrope at the exact initial density).
    ``sc``: a variant of the scene (Sedov's `with_deposit`) to take it from instead."""
    sc = sc or get(scene)
    st = sc.initial(n)
    out = {k: np.asarray(st[k], float) for k in ("x", "v", "m", "h")}
    par = dict(sc.model.parameters)
    if "A" in st:
        gamma = float(par["gamma"])
        out["e"] = np.asarray(st["A"], float) / (gamma - 1.0)  # u = A rho^(gamma-1)/(gamma-1)
    elif sc.name.startswith("sound_wave_"):
        # our polytrope u = K rho^(gamma-1)/(gamma-1) has no energy variable; PySPH's gas
        # schemes evolve e: the isentropic e of the exact initial density (the wave itself)
        gamma, K = float(par["gamma"]), float(par["K"])
        rho = sc.exact({"x": out["x"], "t": 0.0})["rho"]
        out["e"] = K * rho ** (gamma - 1.0) / (gamma - 1.0)
        # our masses are divided by OUR kernel's lattice sum (2D: Wendland C4 at 1.3 dx, 1 -
        # 0.84 %), which would put another kernel's density 0.84 % low (PySPH mpm, tsph: rho
        # L1 8.6e-3 at every n, 86x the amplitude): PySPH's schemes get the equal masses
        # rho0 V / N of its examples (1D: the same as ours, the cubic at h = dx sums to 1)
        out["m_standard"] = np.full(len(rho), sw_scene.RHO0 / len(rho))  # V = 1
    out["kernel"] = np.array(sc.model.kernel)
    return out
