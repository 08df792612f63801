"""PySPH's Sedov example (scheme mpm, as report_peer.py runs it) from lagrange2c's own
sedov_2d initial state: the relaxed glass, masses and the deposited energy, so both codes
start from the same particles (report_peer.py gives PySPH the square lattice, where
rho_l1 at n = 16 is 0.119 against 0.175 from the glass).

Two steps, as PySPH lives in its own venv:

    python benchmarks/pysph/sedov_glass.py export 16 24 32     # writes the states (.npz)
    benchmarks/.venv-pysph/bin/python benchmarks/pysph/sedov_glass.py run 16 24 32 [--t-end 0.05]

`run` prints rho_l1 (mean |rho - exact| over the particles, as the scene's) and the shock
radius error (the scene's binned estimate) per n, and writes sedov_glass_pysph.json
beside the states.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
import tempfile

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parents[1]
STATES = ROOT / "benchmarks" / "build" / "sedov_glass"  # (ignored by git)


def export(ns):
    sys.path.insert(0, str(ROOT))
    from lagrange2c.simulate.scenes import sedov as SD

    STATES.mkdir(parents=True, exist_ok=True)
    for n in ns:
        st = SD.initial(n, 2)
        u = st["A"] * SD.RHO0 ** (SD.GAMMA - 1) / (SD.GAMMA - 1)
        np.savez(STATES / f"state_{n}.npz", x=st["x"], m=st["m"], e=u)
        print(f"n = {n}: {len(u)} particles -> {STATES / f'state_{n}.npz'}")


def _shock_radius_rel(r, rho, t, exact):
    """The scene's estimate (lagrange2c.simulate.scenes.sedov.shock_radius): centre of the
    densest of max(20, sqrt(N)/2) radial bins on [0, 0.5], over the exact radius, minus 1."""
    nb = max(20, int(round(len(r) ** 0.5)) // 2)
    edges = np.linspace(0.0, 0.5, nb + 1)
    idx = np.digitize(r, edges) - 1
    ok = (idx >= 0) & (idx < nb)
    cnt = np.bincount(idx[ok], minlength=nb)
    tot = np.bincount(idx[ok], weights=rho[ok], minlength=nb)
    mean = np.where(cnt > 0, tot / np.maximum(cnt, 1), -np.inf)
    centre = 0.5 * (edges[1:] + edges[:-1])[int(np.argmax(mean))]
    return centre / exact.shock_radius(1.0, 1.0, t, 5 / 3, 2) - 1


def run(ns, t_end):
    sys.path.insert(0, str(HERE))
    import report_peer as R
    from pysph.base.utils import get_particle_array as gpa
    from pysph.examples.gas_dynamics import sedov as ex

    S = R._load("sedov")
    rows = []
    for n in ns:
        g = np.load(STATES / f"state_{n}.npz")
        X, Y, m, e = g["x"][:, 0], g["x"][:, 1], g["m"], g["e"]
        rho = np.full(len(X), 1.0)

        class Sedov(ex.SedovPointExplosion):
            def create_domain(self):
                return R._periodic_domain(-0.5, 0.5)

            def create_particles(self):
                fl = gpa(name="fluid", x=X, y=Y, rho=rho, p=(R.GAMMA_2D - 1) * rho * e, e=e, m=m,
                         h=ex.kernel_factor * np.sqrt(m / rho))
                self.scheme.setup_properties([fl])
                return [fl]

            def configure_scheme(self):
                self.scheme.scheme.has_ghosts = True  # periodic ghosts: copy p, cs
                self.scheme.configure_solver(dt=ex.dt, tf=t_end, adaptive_timestep=False,
                                             pfreq=10**9)

        tmp = tempfile.mkdtemp(prefix="pysph_sedov_glass_")
        app = Sedov(output_dir=tmp)
        wall = R._run_app(app, tmp)
        pa = app.particles[0]
        t = float(app.solver.t)
        r = np.hypot(np.asarray(pa.x), np.asarray(pa.y))
        rho_pa = np.asarray(pa.rho)
        err = float(np.mean(np.abs(rho_pa - S.profile(r, t, 1.0, 1.0, R.GAMMA_2D, 2)["rho"])))
        row = {"n": n, "t_end": t, "steps": int(app.solver.count), "wall_seconds": wall,
               "rho_l1": err, "shock_radius_rel_error": float(_shock_radius_rel(r, rho_pa, t, S))}
        rows.append(row)
        print(json.dumps(row), flush=True)
    (STATES / "sedov_glass_pysph.json").write_text(json.dumps(rows, indent=1))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("step", choices=("export", "run"))
    ap.add_argument("n", type=int, nargs="+")
    ap.add_argument("--t-end", type=float, default=0.05)
    args = ap.parse_args(argv)
    export(args.n) if args.step == "export" else run(args.n, args.t_end)
    return 0


if __name__ == "__main__":
    sys.exit(main())
