"""Recover gamma and the viscosity's alpha from a Sod shock tube's density and velocity
profile (issue 18, item 5): L-BFGS-B with the adjoint gradient of the whole run (adaptive
h, viscosity, conductivity) against L-BFGS-B with central finite differences and against
Nelder-Mead.

    python -m examples.calibrate_sod [--plot benchmarks/results/calibrate_sod.png]

prints forward runs, adjoint runs, wall time and the recovered values of each method.
The tube is the Sod scene's (periodic [-1, 1), Wendland C4, eta 1.1, equal masses) with
a constant alpha (the scheme of sod_classic: viscosity alpha 1, beta 2, conductivity 1),
n particles on the dense side; the target is the profile after ``steps`` steps from the
true (gamma, alpha) = (1.4, 1).  The initial entropy A0 = P0 / rho0^gamma depends on
gamma, and the gradient includes that.
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

from lagrange2c import api
from lagrange2c.differentiate.calibrate import METHODS, ProfileCalibration, fit
from lagrange2c.differentiate.trajectory import StateLeapfrog
from lagrange2c.ir.model import Simulation
from lagrange2c.simulate.scene_inputs import dissipation_from
from lagrange2c.simulate.scenes import sod

NAMES = ("gamma", "viscosity_alpha")
TRUE = np.array([1.4, 1.0])
START = np.array([1.65, 0.4])
BOUNDS = [(1.1, 2.0), (0.05, 4.0)]
SCHEME = {"viscosity": {"alpha": 1.0, "beta": 2.0}, "conductivity": {"alpha": 1.0},
          "runtime_parameters": ["viscosity_alpha"]}


def sod_problem(n=24, steps=80, dt=0.0015, true=TRUE, name="sod_fit"):
    """The ProfileCalibration of (gamma, viscosity_alpha) on a Sod tube of 2.25 n particles."""
    spec = sod.MODEL.spec()
    spec = replace(spec, name=name, runtime_parameters=("gamma",),
                   simulation=Simulation(dissipation_from(SCHEME), heat_field="A"),
                   smoothing=replace(spec.smoothing, tolerance=1e-13))
    plain = api.Model(spec)
    sensitive = api.Model(replace(spec, sensitivities=NAMES))
    st, given = sod.initial(n), sod.intended(n)
    # the tangent-linear model is not needed for a gradient: None saves its compilation
    run = StateLeapfrog(plain, None, api.adjoint(plain), st["m"], st["h"], dt,
                        sensitive=sensitive, evolved=("A",))
    rho0, p0 = given["rho"], given["pressure"]

    def start(p):
        a0 = p0 / rho0 ** p[0]
        y0 = run.initial(st["v"], {"A": a0})
        da0 = np.zeros_like(y0)
        da0[:, 1] = -a0 * np.log(rho0)
        return y0, [da0, np.zeros_like(y0)]

    problem = ProfileCalibration(run, NAMES, st["x"], start, steps, np.zeros(len(rho0)),
                                 np.zeros_like(st["v"]))
    problem.target_rho, problem.target_v, _, _ = problem.profile(true)
    problem.reset()
    return problem


def plot(results, path, title):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for r in results:
        runs, values = zip(*r["history"])
        ax.semilogy(runs, np.minimum.accumulate(values), label=f"{r['method']} ({r['wall_s']:.1f} s)")
    ax.set_xlabel("forward runs (an adjoint run counted apart)")
    ax.set_ylabel("best misfit so far")
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plot", help="write misfit vs forward runs (PNG) here")
    parser.add_argument("--n", type=int, default=24)
    parser.add_argument("--steps", type=int, default=80)
    args = parser.parse_args(argv)
    problem = sod_problem(args.n, args.steps)
    problem.value_and_gradient(TRUE)  # compile and warm every model before timing
    start_misfit = problem.misfit(START)
    results = [fit(problem, START, method, bounds=BOUNDS) for method in METHODS]
    print(f"true gamma, alpha = {TRUE}; start {START}; misfit at start {start_misfit:.3e}; "
          f"{len(problem.x0)} particles, {args.steps} steps")
    for r in results:
        err = np.abs(r["p"] - TRUE).max()
        print(f"{r['method']:28s} forward runs {r['forward_runs']:4d}  adjoint runs {r['adjoint_runs']:3d}  "
              f"wall {r['wall_s']:6.2f} s  misfit {r['misfit']:.2e}  p {np.round(r['p'], 6)}  "
              f"max |p - true| {err:.1e}")
    if args.plot:
        plot(results, args.plot, f"gamma and alpha of a Sod tube, {len(problem.x0)} particles, "
                                 f"{args.steps} steps")
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
