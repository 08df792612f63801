"""Recover K and an initial velocity perturbation of a periodic 1D sound wave from the
state it reaches later (issue 18, item 5): L-BFGS-B with the adjoint gradient against
L-BFGS-B with central finite differences and against Nelder-Mead.

    python -m examples.calibrate_sound_wave [--plot benchmarks/results/calibrate_sound_wave.png]

prints forward runs, adjoint runs, wall time and the recovered values of each method.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np

from lagrange2c import api
from lagrange2c.differentiate.calibrate import METHODS, Calibration, fit
from lagrange2c.differentiate.trajectory import Leapfrog

# the model spec the fit file examples/fit_sound_wave/fit_sound_wave.toml names too (loaded from the
# same path, so that `lagrange2c fit` of that file finds these models compiled)
SPEC_PATH = Path(__file__).resolve().parent / "fit_sound_wave" / "fit_sound_wave_model.toml"
TRUE = np.array([1.0, 0.05, 0.02])  # K, amplitudes of sin(2 pi x) and cos(2 pi x) in v0
START = np.array([1.3, 0.03, 0.0])


def sound_wave_problem(n=64, steps=40, true=TRUE):
    """The Calibration of a sound wave in [0, 1): n equal-mass particles, fixed h, the
    target the state after ``steps`` steps from the true values."""
    plain = api.load(SPEC_PATH)
    sensitive = api.Model(replace(plain.spec, sensitivities=("K",)))
    x0 = ((np.arange(n) + 0.5) / n)[:, None]
    h = np.full(n, 1.3 / n)
    dt = 0.2 * float(h[0]) / np.sqrt(1.4 * float(true[0]))
    # the tangent-linear model is not needed for a gradient: None saves its compilation
    run = Leapfrog(plain, None, api.adjoint(sensitive), np.full(n, 1.0 / n), h, dt, sensitive=sensitive)
    modes = np.stack([np.sin(2 * np.pi * x0), np.cos(2 * np.pi * x0)])
    problem = Calibration(run, "K", x0, np.zeros_like(x0), modes, steps,
                          np.zeros_like(x0), np.zeros_like(x0))
    problem.target_x, problem.target_v, _ = run.run(x0, problem._start(true), steps)
    return problem


def write_fit_files(directory, n=64):
    """The initial state and the target of examples/fit_sound_wave/fit_sound_wave.toml, as .npz."""
    from lagrange2c.fileio import save_npz

    problem = sound_wave_problem(n)
    run = problem.run
    save_npz(Path(directory) / "fit_sound_wave_initial.npz",
             {"x": problem.x0, "v": problem.v_base, "m": run.m, "h": run.h})
    save_npz(Path(directory) / "fit_sound_wave_target.npz",
             {"x": problem.target_x, "v": problem.target_v})


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plot", help="write misfit vs forward runs (PNG) here")
    parser.add_argument("--write-fit-files", metavar="DIR",
                        help="write the fit file's initial state and target (.npz) here and stop")
    args = parser.parse_args(argv)
    if args.write_fit_files:
        write_fit_files(args.write_fit_files)
        return
    problem = sound_wave_problem()
    problem.misfit(TRUE)  # compile and warm every model before timing
    problem.value_and_gradient(TRUE)
    results = [fit(problem, START, method, bounds=[(0.2, 5.0), (-1, 1), (-1, 1)]) for method in METHODS]
    print(f"true K, sin, cos = {TRUE}; start {START}; misfit at start {problem.misfit(START):.3e}")
    for r in results:
        err = np.abs(r["p"] - TRUE).max()
        print(f"{r['method']:28s} forward runs {r['forward_runs']:4d}  adjoint runs {r['adjoint_runs']:3d}  "
              f"wall {r['wall_s']:6.2f} s  misfit {r['misfit']:.2e}  p {np.round(r['p'], 6)}  "
              f"max |p - true| {err:.1e}")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 4))
        for r in results:
            runs, values = zip(*r["history"])
            best = np.minimum.accumulate(values)
            ax.semilogy(runs, best, label=f"{r['method']} ({r['wall_s']:.1f} s)")
        ax.set_xlabel("forward runs (an adjoint run counted apart)")
        ax.set_ylabel("best misfit so far")
        ax.set_title("K and v0 of a 1D periodic sound wave, 64 particles, 40 steps")
        ax.legend()
        fig.tight_layout()
        fig.savefig(args.plot, dpi=120)
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
