#!/usr/bin/env python
"""PySPH runs for `lagrange2c report` (run inside benchmarks/.venv-pysph).

    benchmarks/.venv-pysph/bin/python benchmarks/pysph/report_peer.py --sound 32 64 128 \
        --sound-kernels cubic_spline quintic_spline --sod 50 100 200

        --gresho 12 16 24 --gresho-t-end 0.25 --sedov 16 24 32 --sedov-t-end 0.05

Prints one JSON object on stdout: {"pysph_version", "sound_wave_1d": [rows],
"sod": [rows], "gresho": [rows], "sedov_2d": [rows]}, a row per resolution with the
L1 errors and the wall time.

sound_wave_1d -- the same problem as lagrange2c's scene: periodic [0, 1), P = rho^gamma/gamma
  (gamma 5/3, c_s = 1), A = 1e-4, one period (t = 1); lattice of n particles displaced by the
  eigenmode, v from the exact wave; m = rho0 dx, h = dx (for the M4/M6 B-splines at h = dx the
  lattice sum is exactly 1, so these are the masses lagrange2c uses too). Equations: the ones
  of bench_pysph.py (SummationDensity, PolytropeEOS, PressureGradient -- the same fixed-h
  SPH equations lagrange2c derives), PySPH CubicSpline / QuinticSpline, periodic
  DomainManager, LeapFrogIntegrator + LeapFrogStep (drift-kick-drift, symplectic), fixed
  dt = 0.3 h / c_s (lagrange2c's Courant bound for this case).  Wall time: solver.solve()
  only (code generation and compilation excluded; they are cached after the first run).

sod -- PySPH's own example pysph.examples.gas_dynamics.sod_shocktube (SodShockTube) run
  unchanged except t_final = 0.2: its default scheme ADKE (adaptive kernel density
  estimation, Sigalotti et al. 2006; alpha 1, beta 1, k 0.3, eps 0.5, g1 0.2, g2 0.4),
  Gaussian kernel, hdx 1.2, constant-mass particles (dx_r = 8 dx_l), mirrored boundaries
  at x = +-0.5, PECIntegrator with fixed dt = 1e-4; --nl = particles in [-0.5, 0) (the
  meaning of lagrange2c's sod n).  L1 errors against the exact Riemann solution
  (lagrange2c/simulate/exact/riemann.py, numpy-only, loaded by path) over |x| <= 0.4, as
  lagrange2c's sod diagnostics.  Wall time: the whole app.run() minus nothing (it includes
  PySPH's setup; the compile is cached after the first run and excluded by a warm-up).

sedov_2d -- PySPH's own example pysph.examples.gas_dynamics.sedov (SedovPointExplosion),
  default scheme 'mpm' (GasDScheme: kernel_factor 1.2, alpha1 10, alpha2 1, beta 2,
  update_alpha1/2; Gaussian kernel, PECIntegrator, fixed dt 1e-4), with lagrange2c's
  sedov_2d setup instead of the example's ndspmhd particle file and free edges: lattice
  x = -0.5 + i dx (n even) in the periodic box [-0.5, 0.5)^2, m = rho0 dx^2, E = 1 spread
  with lagrange2c's Wendland C4 weights W(r, h0) (h0 = its eta 1.2 lattice h), ambient
  P = 1e-6, gamma 5/3.  rho_l1 = mean |rho - exact| over all particles
  (lagrange2c/simulate/exact/sedov.py profile, E 1, rho0 1).

gresho -- PySPH 1.0b2 has no Gresho-Chan example: GasDScheme configured as the 'mpm'
  choice of its kelvin_helmholtz_instability example (kernel_factor 1.2, alpha1 1,
  alpha2 0.1, beta 2, update_alpha1/2, Gaussian kernel, PECIntegrator, adaptive dt from
  1e-3), on lagrange2c's gresho setup (periodic [0,1)^2, cell-centred n x n lattice,
  rho 1, gamma 5/3, v_phi and P of lagrange2c/simulate/exact/gresho.py, m = dx^2).
  speed_l1 = mean |speed - v_phi(r)| over all particles.  Wall time (both): solver.solve()
  only, after a warm-up compile.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import io
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
GAMMA_SW, A_SW, T_SW = 5.0 / 3.0, 1e-4, 1.0


def _load(name):
    spec = importlib.util.spec_from_file_location(f"_l2c_exact_{name}",
                                                  REPO / "lagrange2c" / "simulate" / "exact" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _equations_sound():
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    sys.path.insert(0, str(REPO / "benchmarks"))
    import bench_pysph

    return bench_pysph.build_equations(1.0 / GAMMA_SW, GAMMA_SW)


def sound_wave(n, kernel_name, t_end=T_SW):
    from pysph.base.kernels import CubicSpline, QuinticSpline
    from pysph.base.nnps import DomainManager
    from pysph.base.utils import get_particle_array
    from pysph.solver.application import Application
    from pysph.solver.solver import Solver
    from pysph.sph.integrator import LeapFrogIntegrator
    from pysph.sph.integrator_step import LeapFrogStep

    sw = _load("sound_wave")
    dx = 1.0 / n
    x0 = (np.arange(n) + 0.5) * dx
    k = 2 * math.pi
    x = np.mod(x0 + A_SW * np.cos(k * x0) / k, 1.0)
    v = sw.solution(x, 0.0, 1.0, 1.0 / GAMMA_SW, GAMMA_SW, A_SW, 1.0)["v"]
    kern = {"cubic_spline": CubicSpline, "quintic_spline": QuinticSpline}[kernel_name](dim=1)
    dt = 0.3 * dx  # h = dx, c_s = 1
    steps = int(math.ceil(t_end / dt - 1e-9))
    dt = t_end / steps

    class SoundWave(Application):
        def create_domain(self):
            return DomainManager(xmin=0.0, xmax=1.0, periodic_in_x=True)

        def create_particles(self):
            pa = get_particle_array(name="fluid", x=x, u=v, m=np.full(n, dx), h=np.full(n, dx),
                                    rho=np.ones(n))
            for p in ("p", "e", "ae", "arho", "au", "av", "aw", "ax", "ay", "az"):
                if p not in pa.properties:
                    pa.add_property(p)
            return [pa]

        def create_equations(self):
            return _equations_sound()

        def create_solver(self):
            integ = LeapFrogIntegrator(fluid=LeapFrogStep())
            return Solver(kernel=kern, dim=1, integrator=integ, dt=dt, tf=t_end,
                          adaptive_timestep=False, pfreq=10**9)

    tmp = tempfile.mkdtemp(prefix="pysph_sw_")
    app = SoundWave(output_dir=tmp)
    with contextlib.redirect_stdout(io.StringIO()):
        app.setup(["--disable-output", "-q", "-d", tmp])
        t0 = time.perf_counter()
        app.solver.solve(show_progress=False)
        wall = time.perf_counter() - t0
        # DKD leapfrog: the last density sum was at the half-step positions; sum again
        # at the final positions (lagrange2c's snapshot holds rho(x(t_end)) too)
        app.solver.integrator.compute_accelerations()
    pa = app.particles[0]
    t = float(app.solver.t)
    ex = sw.solution(pa.x, t, 1.0, 1.0 / GAMMA_SW, GAMMA_SW, A_SW, 1.0)
    return {"n": n, "kernel": kernel_name, "h_over_dx": 1.0, "steps": steps, "dt": dt,
            "t_end": t, "wall_seconds": wall,
            "errors": {"rho_l1": float(np.mean(np.abs(pa.rho - ex["rho"]))),
                       "vx_l1": float(np.mean(np.abs(pa.u - ex["v"]))),
                       "pressure_l1": float(np.mean(np.abs(pa.p - ex["p"])))}}


def sod(nl, t_end=0.2, scheme="adke"):
    from pysph.examples.gas_dynamics import sod_shocktube as st

    riemann = _load("riemann")

    class Sod(st.SodShockTube):
        def consume_user_options(self):
            super().consume_user_options()
            self.tf = t_end

    tmp = tempfile.mkdtemp(prefix="pysph_sod_")
    app = Sod(output_dir=tmp)
    with contextlib.redirect_stdout(io.StringIO()):
        t0 = time.perf_counter()
        app.run(["--scheme", scheme, "--nl", str(nl), "--disable-output", "-q", "-d", tmp])
        wall = time.perf_counter() - t0
    pa = app.particles[0]
    t = float(app.solver.t)
    x = np.asarray(pa.x)
    ex = riemann.solve((1.0, 0.0, 1.0), (0.125, 0.0, 0.1), 1.4, x, t, x0=0.0)
    w = np.abs(x) <= 0.4
    errs = {f"{k}_l1_window": float(np.mean(np.abs(np.asarray(got)[w] - ex[e][w])))
            for k, got, e in (("rho", pa.rho, "rho"), ("vx", pa.u, "u"), ("pressure", pa.p, "p"))}
    return {"n": nl, "particles": int(len(x)), "scheme": scheme, "kernel": "Gaussian",
            "t_end": t, "steps": int(app.solver.count), "wall_seconds": wall, "errors": errs}


# ------------------------------------------------------------------- 2D: Gresho, Sedov
GAMMA_2D = 5.0 / 3.0
SEDOV_E, SEDOV_RHO0, SEDOV_P_AMBIENT, SEDOV_ETA = 1.0, 1.0, 1e-6, 1.2
# lagrange2c's Gresho / Sedov scenes: GasDScheme (MPM) constants used here
GRESHO_MPM = dict(kernel_factor=1.2, alpha1=1.0, alpha2=0.1, beta=2.0,
                  update_alpha1=True, update_alpha2=True)  # = kelvin_helmholtz_instability's mpm
GRESHO_DT0 = 1e-3  # initial dt; adaptive (CFL) afterwards, as that example's mpm


def _wc4(q):
    """lagrange2c's wendland_c4 shape f(q), support 2 (W = sigma f(r/h)/h^d)."""
    q = np.asarray(q, float)
    return np.where(q < 2.0, (1.0 - q / 2.0) ** 6 * (1.0 + 3.0 * q + 35.0 / 12.0 * q * q), 0.0)


def _wc4_lattice_q(eta, d=2):
    """h/dx that lagrange2c's adaptive smoothing converges to on the lattice
    (q = eta S(q)^(-1/d), S the lattice sum; as lagrange2c.simulate.scenes._util.lattice_q)."""
    sigma = 9.0 / (4.0 * math.pi)  # 2D Wendland C4 with support 2h
    q = eta
    for _ in range(50):
        k = np.arange(-int(math.ceil(2 * q)) - 1, int(math.ceil(2 * q)) + 2, dtype=float)
        r = np.hypot(*np.meshgrid(k, k, indexing="ij"))
        q = eta * (sigma * _wc4(r / q).sum() / q**2) ** (-0.5)
    return q


def _periodic_domain(lo, hi):
    from pysph.base.nnps import DomainManager

    return DomainManager(xmin=lo, xmax=hi, ymin=lo, ymax=hi, periodic_in_x=True,
                         periodic_in_y=True)


def _run_app(app, tmp):
    with contextlib.redirect_stdout(io.StringIO()):
        app.setup(["--disable-output", "-q", "-d", tmp])
        t0 = time.perf_counter()
        app.solver.solve(show_progress=False)
        wall = time.perf_counter() - t0
    return wall


def gresho(n, t_end):
    """Gresho-Chan vortex as lagrange2c's scene: periodic [0,1)^2, cell-centred n x n
    lattice, rho 1, gamma 5/3, v = v_phi(r) e_phi and P(r) of lagrange2c/simulate/exact/gresho.py
    about (0.5, 0.5); m = rho dx^2.  PySPH 1.0b2 has no Gresho example, so the scheme is
    PySPH's GasDScheme (MPM) configured as its kelvin_helmholtz_instability example's
    'mpm' choice (the periodic 2D gas example): kernel_factor 1.2, alpha1 1, alpha2 0.1,
    beta 2, update_alpha1/2, Gaussian kernel, PECIntegrator, adaptive dt (from 1e-3)."""
    from pysph.base.utils import get_particle_array as gpa
    from pysph.solver.application import Application
    from pysph.sph.scheme import GasDScheme

    G = _load("gresho")
    dx = 1.0 / n
    ax = (np.arange(n) + 0.5) * dx
    X, Y = (a.ravel() for a in np.meshgrid(ax, ax, indexing="ij"))
    vx, vy = G.velocity(X, Y, (0.5, 0.5))
    p = G.pressure(np.hypot(X - 0.5, Y - 0.5))
    rho = np.full(len(X), G.RHO)

    class Gresho(Application):
        def create_domain(self):
            return _periodic_domain(0.0, 1.0)

        def create_particles(self):
            fl = gpa(name="fluid", x=X, y=Y, u=vx, v=vy, rho=rho, p=p,
                     e=p / ((GAMMA_2D - 1) * rho), m=np.full(len(X), G.RHO * dx * dx),
                     h=np.full(len(X), GRESHO_MPM["kernel_factor"] * dx))
            self.scheme.setup_properties([fl])
            return [fl]

        def create_scheme(self):
            return GasDScheme(fluids=["fluid"], solids=[], dim=2, gamma=GAMMA_2D,
                              has_ghosts=True, **GRESHO_MPM)

        def configure_scheme(self):
            self.scheme.configure_solver(dt=GRESHO_DT0, tf=t_end, adaptive_timestep=True,
                                         pfreq=10**9)

    tmp = tempfile.mkdtemp(prefix="pysph_gresho_")
    app = Gresho(output_dir=tmp)
    wall = _run_app(app, tmp)
    pa = app.particles[0]
    x, y = np.asarray(pa.x), np.asarray(pa.y)
    speed = np.hypot(np.asarray(pa.u), np.asarray(pa.v))
    vphi = np.abs(G.v_phi(np.hypot(x - 0.5, y - 0.5)))
    return {"n": n, "particles": int(len(x)), "scheme": "GasDScheme mpm (KHI example settings)",
            "kernel": "Gaussian", "t_end": float(app.solver.t), "steps": int(app.solver.count),
            "wall_seconds": wall, "errors": {"speed_l1": float(np.mean(np.abs(speed - vphi)))}}


def sedov(n, t_end):
    """2D Sedov as lagrange2c's sedov_2d scene, run with PySPH's own example
    pysph.examples.gas_dynamics.sedov (SedovPointExplosion; its default scheme 'mpm':
    GasDScheme kernel_factor 1.2, alpha1 10, alpha2 1, beta 2, update_alpha1/2,
    Gaussian kernel, PECIntegrator, fixed dt 1e-4).  Changed from the example:
    the particles (its ndspmhd 104^2 file -> lagrange2c's lattice x = -0.5 + i dx,
    n even, m = rho0 dx^2, E = 1 spread with lagrange2c's Wendland C4 weights
    W(r, h0), h0 = lattice h of eta 1.2, ambient P = 1e-6), a periodic box
    [-0.5, 0.5)^2 (the example has free edges; has_ghosts on), and t_final."""
    from pysph.base.utils import get_particle_array as gpa
    from pysph.examples.gas_dynamics import sedov as ex

    S = _load("sedov")
    n += n % 2
    dx = 1.0 / n
    ax = -0.5 + np.arange(n) * dx
    X, Y = (a.ravel() for a in np.meshgrid(ax, ax, indexing="ij"))
    r = np.hypot(X, Y)
    m = np.full(len(X), SEDOV_RHO0 * dx * dx)
    w = _wc4(r / (_wc4_lattice_q(SEDOV_ETA) * dx))
    e = SEDOV_P_AMBIENT / ((GAMMA_2D - 1) * SEDOV_RHO0) + SEDOV_E * w / (w * m).sum()
    rho = np.full(len(X), SEDOV_RHO0)

    class Sedov(ex.SedovPointExplosion):
        def create_domain(self):
            return _periodic_domain(-0.5, 0.5)

        def create_particles(self):
            fl = gpa(name="fluid", x=X, y=Y, rho=rho, p=(GAMMA_2D - 1) * rho * e, e=e, m=m,
                     h=ex.kernel_factor * np.sqrt(m / rho))
            self.scheme.setup_properties([fl])
            return [fl]

        def configure_scheme(self):
            self.scheme.scheme.has_ghosts = True  # periodic ghosts: copy p, cs
            self.scheme.configure_solver(dt=ex.dt, tf=t_end, adaptive_timestep=False,
                                         pfreq=10**9)

    tmp = tempfile.mkdtemp(prefix="pysph_sedov_")
    app = Sedov(output_dir=tmp)
    wall = _run_app(app, tmp)
    pa = app.particles[0]
    t = float(app.solver.t)
    rr = np.hypot(np.asarray(pa.x), np.asarray(pa.y))
    ex_rho = S.profile(rr, t, SEDOV_E, SEDOV_RHO0, GAMMA_2D, 2)["rho"]
    return {"n": n, "particles": int(len(rr)), "scheme": "sedov example, mpm (GasDScheme)",
            "kernel": "Gaussian", "t_end": t, "steps": int(app.solver.count),
            "wall_seconds": wall, "errors": {"rho_l1": float(np.mean(np.abs(pa.rho - ex_rho)))},
            "rho_max": float(np.max(pa.rho))}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sound", type=int, nargs="*", default=[32, 64, 128])
    ap.add_argument("--sound-kernels", nargs="*", default=["cubic_spline", "quintic_spline"])
    ap.add_argument("--sound-t-end", type=float, default=T_SW)
    ap.add_argument("--sod", type=int, nargs="*", default=[50, 100, 200])
    ap.add_argument("--sod-t-end", type=float, default=0.2)
    ap.add_argument("--gresho", type=int, nargs="*", default=[])
    ap.add_argument("--gresho-t-end", type=float, default=1.0)
    ap.add_argument("--sedov", type=int, nargs="*", default=[])
    ap.add_argument("--sedov-t-end", type=float, default=0.1)
    args = ap.parse_args(argv)
    import pysph

    out = {"pysph_version": pysph.__version__, "sound_wave_1d": [], "sod": []}
    for kname in args.sound_kernels:
        if args.sound:  # warm-up: generate + compile once, outside the timings
            sound_wave(args.sound[0], kname, t_end=0.01)
        for n in args.sound:
            row = sound_wave(n, kname, t_end=args.sound_t_end)
            print(f"# pysph sound_wave_1d {kname} n={n}: rho_l1 {row['errors']['rho_l1']:.3g} "
                  f"{row['wall_seconds']:.3g} s", file=sys.stderr, flush=True)
            out["sound_wave_1d"].append(row)
    if args.sod:
        sod(args.sod[0], t_end=0.002)  # warm-up compile
    for n in args.sod:
        row = sod(n, t_end=args.sod_t_end)
        print(f"# pysph sod nl={n}: rho_l1_window {row['errors']['rho_l1_window']:.3g} "
              f"{row['wall_seconds']:.3g} s", file=sys.stderr, flush=True)
        out["sod"].append(row)
    for name, fn, ns, t_end in (("gresho", gresho, args.gresho, args.gresho_t_end),
                                ("sedov_2d", sedov, args.sedov, args.sedov_t_end)):
        out[name] = []
        if ns:
            fn(ns[0], t_end=0.002)  # warm-up compile
        for n in ns:
            row = fn(n, t_end=t_end)
            (k, v), = row["errors"].items()
            print(f"# pysph {name} n={n}: {k} {v:.3g} steps {row['steps']} "
                  f"{row['wall_seconds']:.3g} s", file=sys.stderr, flush=True)
            out[name].append(row)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
