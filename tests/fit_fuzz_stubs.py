"""What a fuzzed `lagrange2c fit` case runs in its child before main()
(tests/test_fit_fuzz.py): a module of its own, light to import (the child imports it
to find the function; the test module would bring Hypothesis and SciPy)."""

import numpy as np


def capped_fit(long=False):
    """In the child: the real checks and compilation, the fit itself kept short."""
    from lagrange2c.studies import fit as runner

    prepare, fit = runner.prepare, runner.fit

    def short_prepare(fs, build_options=None):
        ready = prepare(fs, build_options)
        ready.problem.steps = min(ready.problem.steps, 3)
        return ready

    def short_fit(problem, p0, method, bounds=None, maxiter=200, **kw):
        if long:
            return fit(problem, p0, method, bounds=bounds, maxiter=min(maxiter, 5))
        value, _ = problem.value_and_gradient(p0)
        return {"method": method, "p": np.asarray(p0), "misfit": value, "forward_runs": 1,
                "adjoint_runs": 1, "wall_s": 0.0, "success": True, "message": "stub",
                "history": list(problem.history)}

    runner.prepare, runner.fit = short_prepare, short_fit


def capped_fit_long():
    capped_fit(long=True)
