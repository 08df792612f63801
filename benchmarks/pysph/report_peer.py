#!/usr/bin/env python
"""PySPH runs for `lagrange2c report` (run inside benchmarks/.venv-pysph).

    benchmarks/.venv-pysph/bin/python benchmarks/pysph/report_peer.py --sound 32 64 128 \
        --sound-kernels cubic_spline quintic_spline --sod 50 100 200

Prints one JSON object on stdout: {"pysph_version", "sound_wave_1d": [rows],
"sod": [rows]}, a row per resolution with the L1 errors and the wall time.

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
  (lagrange2c/exact/riemann.py, numpy-only, loaded by path) over |x| <= 0.4, as
  lagrange2c's sod diagnostics.  Wall time: the whole app.run() minus nothing (it includes
  PySPH's setup; the compile is cached after the first run and excluded by a warm-up).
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
                                                  REPO / "lagrange2c" / "exact" / f"{name}.py")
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


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sound", type=int, nargs="*", default=[32, 64, 128])
    ap.add_argument("--sound-kernels", nargs="*", default=["cubic_spline", "quintic_spline"])
    ap.add_argument("--sound-t-end", type=float, default=T_SW)
    ap.add_argument("--sod", type=int, nargs="*", default=[50, 100, 200])
    ap.add_argument("--sod-t-end", type=float, default=0.2)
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
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
