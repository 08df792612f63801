#!/usr/bin/env python
"""[codegen] precision = "mixed" / "single" against "double" (docs/precision.md).

    python benchmarks/bench_precision.py            # N = 1e5 in 3D, errors at N ~ 4000
    python benchmarks/bench_precision.py --quick    # N = 2e4 in 3D

1. Time: examples/polytrope_3d.toml (3D, fixed h, vector = true), N ~ 1e5
   (common.make_state: a perturbed lattice, shuffled), one thread, the three builds
   with -march=native, timed in alternating rounds (bench_eval.timeit_rounds: medians
   and the median ratio per round): the whole evaluation and the force stage alone.
2. Error against the double build, per model and state ("lattice": common.make_state
   for the polytropes; "random": verify.check.random_state, every supported golden
   model): max |got - double| / max |double| of rho and of a (the worst axis), and the
   worst output.
3. Energy conservation: polytrope_{1,2,3}d with the leapfrog integrator (emit
   --integrator), the lattice state (v ~ 0.1), --steps fixed steps; the relative drift
   |E_end - E_0| / |E_0| of each build (the leapfrog's own error, the same in all three
   when float32 adds nothing visible), how far each float32 build's E_end is from the
   double build's (|E_end - E_end,double| / |E_0|: float32's own share of the drift), and
   how far its positions end from the double one's (max |x - x_double| / h).

4. (--c-driver) The steadier measure: a C driver calling polytrope_3d_evaluate on the
   state of 1. (its own workspace, one thread), linked against each build, timed by the
   process's CPU time (so that time-slicing on a shared machine does not count), best
   of 3 calls, the builds in alternating rounds (--rounds), the median of the per-round
   ratios: double, mixed, mixed with the cell tiles off (-DPOLYTROPE_3D_TILE_TOL=0: the
   per-particle float32 scan of before, docs/precision.md "Tiles"), single, and double
   built with -ffp-contract=fast (the FMA the float32 builds' C turns on for itself).

Writes benchmarks/results/precision.json.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import dataclasses
import json
import statistics
import subprocess
import tempfile
from functools import cached_property

import common
import numpy as np
from bench_eval import timeit_rounds
from common import make_state, rel_err

from lagrange2c.api import Model
from lagrange2c.front.spec import loads_spec
from lagrange2c.run.jit import BuildOptions
from lagrange2c.run.runtime import Integrator, particle_state, totals
from lagrange2c.simulate.driver import with_integrator
from lagrange2c.verify.check import random_state
from lagrange2c.verify.golden import ROOT

PRECISIONS = ("double", "mixed", "single")
SUPPORTED = ["polytrope_1d", "polytrope_2d", "polytrope_3d", "pair_once_polytrope_3d",
             "gravity_column_2d", "pressure_entropy_2d", "rotating_frame_2d"]
OPTS = BuildOptions(march_native=True)  # (--portable: the JIT's default, SSE2)


class AtPrecision(Model):
    """``base`` emitted at another precision (its derivation reused: the equations do
    not depend on the precision)."""

    def __init__(self, base: Model, precision: str) -> None:
        self.base = base
        vector = base.spec.vector or precision == "single"  # ("single" needs the vector loops)
        super().__init__(dataclasses.replace(base.spec, precision=precision, vector=vector), OPTS)

    @cached_property
    def equations(self):
        return dataclasses.replace(self.base.equations, precision=self.spec.precision,
                                   vector=self.spec.vector)


def builds(base: Model) -> dict[str, Model]:
    return {p: base if p == "double" else AtPrecision(base, p) for p in PRECISIONS}


def golden(stem: str) -> Model:
    return Model(loads_spec((ROOT / "examples" / f"{stem}.toml").read_text(), source=f"{stem}.toml"), OPTS)


def timing(n_target: int, repeat: int) -> dict:
    models = builds(golden("polytrope_3d"))
    x, v, m, h = make_state(3, n_target, seed=3)
    cols = particle_state(models["double"].equations, x, v, m, h)
    outs = {p: mod.compiled.evaluate_columns(cols, threads=1) for p, mod in models.items()}
    errs = {p: {k: rel_err(outs["double"][k], outs[p][k]) for k in ("rho", "ax")} for p in PRECISIONS}

    def whole(p):
        return lambda: models[p].compiled.evaluate_columns(cols, threads=1, outputs=outs[p])

    def forces(p):
        return lambda: models[p].compiled.evaluate_columns(cols, threads=1, stage="forces", outputs=outs[p])

    res = timeit_rounds({p: whole(p) for p in PRECISIONS}, repeat)
    res_f = timeit_rounds({p: forces(p) for p in PRECISIONS}, repeat)
    print(f"\n1. time, polytrope_3d, N = {len(m)}, one thread, "
          f"{'-march=native' if OPTS.march_native else 'portable (SSE2)'} "
          f"(load average before: {os.getloadavg()[0]:.1f})")
    print(f"{'build':>7} {'whole ms':>9} {'/double':>8} {'speedup':>8} {'forces ms':>10} {'/double':>8} "
          f"{'speedup':>8}   err rho, ax")
    for p in PRECISIONS:
        r, f = res[p], res_f[p]
        print(f"{p:>7} {r['median'] * 1e3:>9.1f} {r['ratio']:>8.3f} {1 / r['ratio']:>8.2f} "
              f"{f['median'] * 1e3:>10.1f} {f['ratio']:>8.3f} {1 / f['ratio']:>8.2f}   "
              f"{errs[p]['rho']:.1e}, {errs[p]['ax']:.1e}", flush=True)
    print(f"(load average after: {os.getloadavg()[0]:.1f})")
    return {"n": len(m), "whole": res, "forces": res_f, "errors": errs}


def _errors(outs: dict) -> dict:
    ref = outs["double"]
    axes = [k for k in ref if k in ("ax", "ay", "az")]
    return {p: {"rho": rel_err(ref["rho"], outs[p]["rho"]),
                "a": max(rel_err(ref[a], outs[p][a]) for a in axes),
                "worst": max((rel_err(ref[k], outs[p][k]), k) for k in ref)} for p in PRECISIONS if p != "double"}


def errors(n_target: int) -> list[dict]:
    print(f"\n2. error against double, N ~ {n_target}: norm-wise, max|got - double| / max|double|")
    print(f"{'model':>24} {'state':>8} {'mixed rho':>10} {'mixed a':>9} {'single rho':>11} {'single a':>9}"
          "   worst output (mixed; single)")
    rows = []
    for stem in SUPPORTED:
        models = builds(golden(stem))
        eqs, spec = models["double"].equations, models["double"].spec
        states = {}
        if stem.startswith("polytrope"):
            d = spec.dimension
            x, v, m, h = make_state(d, n_target, seed=d)
            states["lattice"] = particle_state(eqs, x, v, m, h)
        st = random_state(spec, min(n_target, 1500), seed=1)
        states["random"] = particle_state(eqs, st["x"], st["v"], st["m"], st["h"], st["fields"] or None)
        for name, cols in states.items():
            e = _errors({p: mod.compiled.evaluate_columns(cols, threads=1) for p, mod in models.items()})
            mx, sg = e["mixed"], e["single"]
            print(f"{stem:>24} {name:>8} {mx['rho']:>10.1e} {mx['a']:>9.1e} {sg['rho']:>11.1e} {sg['a']:>9.1e}"
                  f"   {mx['worst'][1]} {mx['worst'][0]:.1e}; {sg['worst'][1]} {sg['worst'][0]:.1e}", flush=True)
            rows.append({"model": stem, "state": name, "n": len(cols["m"]), **e})
    return rows


def energy(steps: int) -> list[dict]:
    print(f"\n3. energy conservation, leapfrog, {steps} fixed steps of dt = 0.05 h")
    print(f"{'model':>14} {'N':>6} {'dt':>8} {'double dE/E':>12} {'mixed dE/E':>11} {'single dE/E':>12} "
          f"{'mixed-dbl':>10} {'single-dbl':>10} {'mixed dx/h':>11} {'single dx/h':>12}")
    rows = []
    for stem, n_target in (("polytrope_1d", 400), ("polytrope_2d", 1600), ("polytrope_3d", 4096)):
        base = with_integrator(golden(stem))
        base = Model(base.spec, OPTS)
        models = builds(base)
        d = base.spec.dimension
        x, v, m, h = make_state(d, n_target, seed=d, shuffle=False)
        cols = particle_state(base.equations, x, v, m, h)
        dt = 0.05 * float(h[0])  # (|v| ~ 0.1-0.4, sound speed ~ 1: a tenth of the Courant step)
        drift, final, e_end = {}, {}, {}
        for p, mod in models.items():
            integ = Integrator(mod.compiled, cols, threads=1, dt_fixed=dt)
            e0 = float(totals(mod.compiled.equations, cols, mod.compiled.evaluate_columns(cols))["total_energy"])
            integ.advance(steps * dt * (1 + 1e-9), max_steps=steps)
            state = integ.state()
            e1 = float(totals(mod.compiled.equations, {k: integ.arrays[k] for k in integ.arrays},
                              integ.arrays)["total_energy"])
            drift[p], final[p], e_end[p] = abs(e1 - e0) / abs(e0), np.asarray(state["x"]), (e1, e0)
        own = {p: abs(e_end[p][0] - e_end["double"][0]) / abs(e_end["double"][1]) for p in ("mixed", "single")}
        moved = {p: float(np.max(np.abs(final[p] - final["double"]))) / float(h[0]) for p in ("mixed", "single")}
        print(f"{stem:>14} {len(m):>6} {dt:>8.2e} {drift['double']:>12.2e} {drift['mixed']:>11.2e} "
              f"{drift['single']:>12.2e} {own['mixed']:>10.1e} {own['single']:>10.1e} "
              f"{moved['mixed']:>11.1e} {moved['single']:>12.1e}", flush=True)
        rows.append({"model": stem, "n": len(m), "dt": dt, "steps": steps, "drift": drift,
                     "float32_share": own, "dx_over_h": moved})
    return rows


_DRIVER_C = r"""
#include "polytrope_3d.h"
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
int main(int argc, char **argv)  /* state.bin calls: the best CPU time of `calls` evaluations */
{
    FILE *f = fopen(argv[1], "rb");
    size_t n = 0;
    if (!f || fread(&n, sizeof n, 1, f) != 1) return 2;
    double *a[16];
    for (int k = 0; k < 16; ++k) {
        a[k] = (double *)calloc(n, sizeof(double));
        if (!a[k] || (k < 8 && fread(a[k], sizeof(double), n, f) != n)) return 2;
    }
    fclose(f);
    polytrope_3d_particles p = { n, a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7],
                                 a[8], a[9], a[10], a[11], a[12], a[13], a[14], a[15] };
    polytrope_3d_options opt = { 1, polytrope_3d_workspace_new() };
    double best = 1e300;
    for (int r = 0; r < atoi(argv[2]); ++r) {
        const clock_t t0 = clock();
        if (polytrope_3d_evaluate(&p, &opt, NULL) != 0) return 3;
        const double t = (double)(clock() - t0) / CLOCKS_PER_SEC;
        best = t < best ? t : best;
    }
    printf("%.6f\n", best);
    return 0;
}
"""


def c_driver(n_target: int, rounds: int) -> dict:
    """Section 4: the builds' polytrope_3d_evaluate from C, CPU time (see the docstring)."""
    from lagrange2c.run.jit import VECTOR_FLAGS

    models = builds(golden("polytrope_3d"))
    x, v, m, h = make_state(3, n_target, seed=3)
    # ("double, FMA": the double build with the contraction the float32 builds turn on in
    # their C, emit/precision.py contract_pragma: how much of their gain it is not)
    variants = {"double": ("double", ()), "mixed": ("mixed", ()),
                "mixed, no tiles": ("mixed", ("-DPOLYTROPE_3D_TILE_TOL=0.0",)), "single": ("single", ()),
                "double, FMA": ("double", ("-ffp-contract=fast",))}
    flags = ["-std=c99", "-O3", *(["-march=native"] if OPTS.march_native else []), *VECTOR_FLAGS, "-fopenmp"]
    with tempfile.TemporaryDirectory(prefix="l2c-precision-") as tmp:
        state = os.path.join(tmp, "state.bin")
        with open(state, "wb") as f:
            np.array([len(m)], dtype=np.uint64).tofile(f)
            for col in (x[:, 0], x[:, 1], x[:, 2], v[:, 0], v[:, 1], v[:, 2], m, h):
                np.ascontiguousarray(col, dtype=np.float64).tofile(f)
        with open(os.path.join(tmp, "driver.c"), "w") as f:
            f.write(_DRIVER_C)
        exes = {}
        for name, (precision, defines) in variants.items():
            src = os.path.join(tmp, precision)
            if not os.path.isdir(src):
                models[precision].write_c(src)
            exe = os.path.join(tmp, "run_" + name.replace(", ", "_").replace(" ", "_"))
            subprocess.run([*common._cc(), *flags, *defines, f"-I{src}", os.path.join(tmp, "driver.c"),
                            os.path.join(src, "polytrope_3d.c"), "-o", exe, "-lm"], check=True)
            exes[name] = exe
        times = {name: [] for name in exes}
        for r in range(rounds):
            names = list(exes)[r % len(exes):] + list(exes)[:r % len(exes)]
            for name in names:
                out = subprocess.run([exes[name], state, "3"], capture_output=True, text=True, check=True)
                times[name].append(float(out.stdout))
    ratio = {name: statistics.median(a / b for a, b in zip(t, times["double"])) for name, t in times.items()}
    print(f"\n4. C driver, polytrope_3d_evaluate, N = {len(m)}, one thread, CPU time, best of 3, "
          f"{rounds} alternating rounds (load average {os.getloadavg()[0]:.1f})")
    print(f"{'build':>16} {'best ms':>8} {'median ms':>10} {'/double':>8} {'speed-up':>9} {'/mixed, no tiles':>17}")
    for name, t in times.items():
        print(f"{name:>16} {min(t) * 1e3:>8.1f} {statistics.median(t) * 1e3:>10.1f} {ratio[name]:>8.3f} "
              f"{1 / ratio[name]:>9.2f} "
              f"{statistics.median(a / b for a, b in zip(t, times['mixed, no tiles'])):>17.3f}", flush=True)
    return {"n": len(m), "rounds": rounds, "times_s": times, "ratio_to_double": ratio}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="N = 2e4 in 3D")
    ap.add_argument("--n3", type=float, default=None, help="N of the timing (default 1e5)")
    ap.add_argument("--n-err", type=float, default=4000)
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--portable", action="store_true", help="the JIT's default flags (SSE2), not -march=native")
    ap.add_argument("--skip", nargs="*", default=[], choices=["time", "errors", "energy"])
    ap.add_argument("--c-driver", action="store_true", help="also section 4 (the C driver, CPU time)")
    ap.add_argument("--rounds", type=int, default=9, help="rounds of section 4")
    ap.add_argument("--out", default=str(common.RESULTS_DIR / "precision.json"))
    args = ap.parse_args(argv)
    global OPTS
    if args.portable:
        OPTS = BuildOptions()
    info = common.machine_info()
    print(f"machine: {info['cpu']}, {info['cores']} cores; {info['cc']}")
    out = {"machine": info}
    if "time" not in args.skip:
        out["time"] = timing(int(args.n3 or (2e4 if args.quick else 1e5)), args.repeat)
    if "errors" not in args.skip:
        out["errors"] = errors(int(args.n_err))
    if "energy" not in args.skip:
        out["energy"] = energy(args.steps)
    if args.c_driver:
        out["c_driver"] = c_driver(int(args.n3 or (2e4 if args.quick else 1e5)), args.rounds)
    with open(args.out, "w") as f:
        json.dump(out, f, indent=1, default=str)
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
