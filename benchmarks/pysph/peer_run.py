#!/usr/bin/env python
"""One PySPH run for benchmarks/pysph/peer_report.py (run inside benchmarks/.venv-pysph).

    benchmarks/.venv-pysph/bin/python benchmarks/pysph/peer_run.py SCENE SCHEME T_END IC.npz OUT.npz

SCENE is sound_wave_1d, sound_wave_2d, gresho or sedov_2d (Sod has its own runner,
sod_peer.py: PySPH's example geometry).  IC.npz holds lagrange2c's initial state for the
scene (x, v, m, h and, for the gas scenes, the specific internal energy e), written by
peer_report.py, so both codes start from the same particles (the same lattice or glass).
The final state goes to OUT.npz (x, v, rho, m, h, p, t); peer_report.py computes every
error from it with lagrange2c's own exact solutions and diagnostics, the same code that
measures lagrange2c's runs.

Schemes, each configured as the PySPH 1.0b2 example that runs such a gas configures it:

* sound waves, PySPH's shipped gas schemes, each as the example of its dimension configures
  it, on our lattice in the periodic box [0, 1)^d with periodic ghosts (has_ghosts), the
  scene's gamma = 5/3 and e = K rho^(gamma-1)/(gamma-1) of the exact initial density (the
  isentropic wave; IC.npz's e) and the equal masses rho0 V / N of PySPH's examples (IC.npz's
  m_standard; ours are divided by our kernel's lattice sum, 1 - 0.84 % in 2D): 1D the schemes of sod_shocktube (adke, gsph, mpm, tsph,
  magma2; hdx 1.2 as kernel_factor / hfact, fixed dt 1e-4, the example's kernels; ADKE's
  pilot h0 = 1.2 dx / k, so that its adapted h = k h0 (g/rho)^eps is 1.2 dx on the uniform
  state as the others'), 2D those of kelvin_helmholtz_instability as for Gresho below.
* sound waves, scheme ``fixed_h`` (the CONTROL, not a scheme PySPH ships): the fixed-h SPH
  equations lagrange2c derives for this scene (SummationDensity, polytrope P = K rho^gamma,
  symmetric pressure gradient; the Equations of bench_pysph.py), the scene's kernel and h,
  LeapFrogIntegrator (DKD, symplectic) at a fixed dt = 0.3 h / c_s, the periodic ghosts
  given their particle's rho and p before the pressure gradient (``fixed_h_stale_ghosts``:
  without that copy, the runner before issue 20, for sound_wave_ghosts.py).
* gresho (PySPH ships no Gresho example): the schemes of its periodic 2D gas example
  kelvin_helmholtz_instability with that example's constants and time steps (mpm:
  adaptive dt from 1e-3; tsph and gsph: fixed dt 1e-3), periodic ghosts.
* sedov_2d: the schemes of its sedov example (mpm, psph, tsph, magma2; fixed dt 1e-4),
  in the periodic box [-0.5, 0.5)^2 instead of the example's free edges.

Prints one JSON line: steps, the end time and seconds {compile: app.setup() (PySPH's code
generation and Cython compile, or the load of its ~/.pysph cache), integration:
solver.solve()}; the caller adds the start-up (process start to setup).
"""

from __future__ import annotations

import contextlib
import io
import json
import sys
import tempfile
import time
from pathlib import Path

T_IMPORT0 = time.perf_counter()
import numpy as np  # noqa: E402
from compyle.api import declare  # noqa: E402
from pysph.base.nnps import DomainManager  # noqa: E402
from pysph.base.utils import get_particle_array as gpa  # noqa: E402
from pysph.solver.application import Application  # noqa: E402
from pysph.sph.equation import Equation, Group  # noqa: E402

HERE = Path(__file__).resolve().parent
GAMMA = 5.0 / 3.0
CONTROL_SCHEMES = ("fixed_h",)  # our equations in PySPH, not a scheme PySPH ships
SOUND_1D_SCHEMES = ("adke", "gsph", "mpm", "tsph", "magma2")  # sod_shocktube's
GRESHO_SCHEMES = ("mpm", "tsph", "gsph")
KH_SCHEMES = GRESHO_SCHEMES + ("magma2",)  # the 2D sound wave's
SEDOV_SCHEMES = ("mpm", "psph", "tsph", "magma2")


def _domain(d, lo, hi):
    kw = dict(xmin=lo, xmax=hi, periodic_in_x=True)
    if d == 2:
        kw.update(ymin=lo, ymax=hi, periodic_in_y=True)
    return DomainManager(**kw)


def _columns(ic):
    x, v = ic["x"], ic["v"]
    cols = {ax: x[:, k].copy() for k, ax in enumerate("xyz"[:x.shape[1]])}
    cols.update({"uvw"[k]: v[:, k].copy() for k in range(x.shape[1])})
    return cols


def _kernel(name, d):
    from pysph.base import kernels as K

    return {"quintic_spline": K.QuinticSpline, "cubic_spline": K.CubicSpline,
            "wendland_c4": K.WendlandQuinticC4}[name](dim=d)


class GhostRhoP(Equation):
    """A periodic ghost (tag 2) takes the rho and p of the particle it copies, as the gas
    schemes' UpdateGhostProps do."""

    def initialize(self, d_idx, d_tag, d_orig_idx, d_rho, d_p):
        idx = declare("int")
        if d_tag[d_idx] == 2:
            idx = d_orig_idx[d_idx]
            d_rho[d_idx] = d_rho[idx]
            d_p[d_idx] = d_p[idx]


def sound_app(ic, d, t_end, kernel, ghost_copy=True):
    from pysph.solver.solver import Solver
    from pysph.sph.integrator import LeapFrogIntegrator
    from pysph.sph.integrator_step import LeapFrogStep

    sys.path.insert(0, str(HERE))
    import bench_pysph

    h = float(ic["h"][0])
    steps = int(np.ceil(t_end / (0.3 * h) - 1e-9))  # c_s = 1
    dt = t_end / steps

    class Sound(Application):
        def create_domain(self):
            return _domain(d, 0.0, 1.0)

        def create_particles(self):
            n = len(ic["m"])
            pa = gpa(name="fluid", m=ic["m"], h=ic["h"], rho=np.ones(n), **_columns(ic))
            for p in ("p", "e", "ae", "arho", "au", "av", "aw", "ax", "ay", "az"):
                if p not in pa.properties:
                    pa.add_property(p)
            pa.add_property("orig_idx", type="int")  # (what a ghost copies: GhostRhoP)
            pa.orig_idx[:] = np.arange(n)
            return [pa]

        def create_equations(self):
            eqs = bench_pysph.build_equations(1.0 / GAMMA, GAMMA)
            # the periodic ghosts' rho and p are copied when the domain is updated, before
            # the density sum: without this copy the pressure gradient reads last step's
            # values at the ghosts, and the wave grows ~1.7 % per period (2D n = 24;
            # sound_wave_ghosts.py measures it with and without)
            if ghost_copy:
                eqs.insert(2, Group(equations=[GhostRhoP("fluid", None)], real=False))
            return eqs

        def create_solver(self):
            return Solver(kernel=_kernel(kernel, d), dim=d,
                          integrator=LeapFrogIntegrator(fluid=LeapFrogStep()), dt=dt, tf=t_end,
                          adaptive_timestep=False, pfreq=10**9)

    return Sound


def gas_app(ex, example, ic, lo, t_end, d=2, h0=None):
    """The example's Application with lagrange2c's particles in a periodic box; the
    example's configure_scheme (dt, adaptive or not) kept, its module-level tf replaced.
    h0: the particles' h0 (ADKE's pilot h; the others' reference h), else left as the
    scheme's setup_properties leaves it (the Gresho and Sedov rows)."""
    ex.tf = t_end

    class Gas(example):
        def create_domain(self):
            return _domain(d, lo, lo + 1.0)

        def create_particles(self):
            rho = np.ones(len(ic["m"]))
            e = ic["e"]
            # with h0, h starts as h0, as in the examples (the ghost layers are sized from it)
            fl = gpa(name="fluid", rho=rho, p=(GAMMA - 1) * rho * e, e=e, m=ic["m"],
                     h=ic["h"] if h0 is None else h0 + 0 * ic["h"], **_columns(ic))
            self.scheme.setup_properties([fl])
            # TSPH/PSPH's setup_properties omit psumdh, which their ghost update copies
            # (PySPH 1.0b2: "missing properties {'psumdh'}" with has_ghosts)
            if "psumdh" not in fl.properties:
                fl.add_property("psumdh")
            if h0 is not None:
                fl.h0[:] = h0
            return [fl]

        def configure_scheme(self):
            s = self.scheme.scheme
            if hasattr(s, "has_ghosts"):
                s.has_ghosts = True  # periodic ghosts: their p, cs are copied
            super().configure_scheme()

    return Gas


def _checked(scheme, allowed):
    if scheme not in allowed:
        raise SystemExit(f"scheme {scheme!r} not in {allowed}")
    return ["--scheme", scheme]


def sound_gas_app(scheme, ic, d, t_end):
    """PySPH's shipped scheme on the sound wave: 1D as sod_shocktube configures it, 2D as
    kelvin_helmholtz_instability does (see the module docstring), with the equal masses
    rho0 V / N (IC's m_standard) its examples use instead of ours."""
    ic = dict(ic, m=ic["m_standard"])
    if d == 1:
        from pysph.examples.gas_dynamics import sod_shocktube as ex

        argv = _checked(scheme, SOUND_1D_SCHEMES)
        # the example's schemes are built from its module-level gamma (1.4 for Sod) when the
        # Application is made: the scene's gas instead
        ex.gamma = GAMMA
        dx = 1.0 / len(ic["m"])
        hdx, k = 1.2, 0.3  # the example's --hdx default and its ADKE k
        return gas_app(ex, ex.SodShockTube, ic, 0.0, t_end, 1,
                       h0=hdx * dx / k if scheme == "adke" else ic["h"]), argv
    from pysph.examples.gas_dynamics import kelvin_helmholtz_instability as ex

    argv = _checked(scheme, KH_SCHEMES)
    return gas_app(ex, ex.KHInstability, ic, 0.0, t_end, 2, h0=ic["h"]), argv


def build(scene, scheme, ic, t_end):
    if scene.startswith("sound_wave_"):
        d = int(scene[-2])
        if scheme in CONTROL_SCHEMES + ("fixed_h_stale_ghosts",):
            return sound_app(ic, d, t_end, str(ic["kernel"]), scheme == "fixed_h"), []
        return sound_gas_app(scheme, ic, d, t_end)
    if scene == "gresho":
        from pysph.examples.gas_dynamics import kelvin_helmholtz_instability as ex

        return gas_app(ex, ex.KHInstability, ic, 0.0, t_end), _checked(scheme, GRESHO_SCHEMES)
    if scene == "sedov_2d":
        from pysph.examples.gas_dynamics import sedov as ex

        return (gas_app(ex, ex.SedovPointExplosion, ic, -0.5, t_end),
                _checked(scheme, SEDOV_SCHEMES))
    raise SystemExit(f"unknown scene {scene!r}")


def run(scene, scheme, t_end, ic_path, out_path):
    ic = dict(np.load(ic_path, allow_pickle=False))
    cls, argv = build(scene, scheme, ic, t_end)
    tmp = tempfile.mkdtemp(prefix="pysph_peer_")
    with contextlib.redirect_stdout(io.StringIO()):
        app = cls(output_dir=tmp)
        t0 = time.perf_counter()
        app.setup(argv + ["--disable-output", "-q", "-d", tmp])
        t1 = time.perf_counter()
        app.solver.solve(show_progress=False)
        t2 = time.perf_counter()
        if scene.startswith("sound_wave_"):
            # the last density sum was at an earlier stage's positions (DKD leapfrog: the
            # half step; the gas schemes' predictor-corrector: the predicted ones), and a
            # step moves rho by ~A k c_s dt, near the error itself: sum again at the final
            # positions (lagrange2c's snapshot holds rho(x(t_end)) too)
            app.solver.integrator.compute_accelerations()
    pa = app.particles[0]
    d = ic["x"].shape[1]
    x = np.stack([np.asarray(getattr(pa, a)) for a in "xyz"[:d]], axis=1)
    v = np.stack([np.asarray(getattr(pa, a)) for a in "uvw"[:d]], axis=1)
    t = float(app.solver.t)
    np.savez(out_path, x=x, v=v, rho=np.asarray(pa.rho), m=np.asarray(pa.m), h=np.asarray(pa.h),
             p=np.asarray(pa.p), t=t)
    return {"code": "pysph", "scene": scene, "scheme": scheme, "particles": int(len(x)),
            "t_end": t, "steps": int(app.solver.count),
            "seconds": {"compile": t1 - t0, "integration": t2 - t1}}


if __name__ == "__main__":
    scene_, scheme_, t_end_, ic_, out_ = sys.argv[1:6]
    row = run(scene_, scheme_, float(t_end_), ic_, out_)
    print(json.dumps(row))
