"""Calibration by the adjoint (issue 18, item 5, the non-dissipative part): fit one
run-time parameter of the model and the amplitudes of an initial velocity perturbation
so that a fixed-step leapfrog run ends at a target state.

The unknowns are p = (theta, c_1..c_k); the run starts at (x0, v_base + sum c_j mode_j)
with the parameter ``name`` = theta, and the misfit is
J(p) = 1/2 |x_end - x_target|^2 + 1/2 |v_end - v_target|^2.  Its gradient comes from
``Leapfrog.adjoint_run``: dJ/dc_j = <dJ/dv0, mode_j>, dJ/dtheta from the sensitivity
model.  The parameter must be both a run-time parameter ([codegen] runtime_parameters,
so that changing it recompiles nothing) and a sensitivity ([outputs] sensitivities) of
every model the ``Leapfrog`` holds.  Dissipation is not differentiated
(docs/sensitivities.md), so a viscosity coefficient cannot be calibrated this way.

``Calibration`` counts whole forward runs and adjoint runs, so that the adjoint-driven
fit can be compared with a gradient-free one and with central finite differences.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from lagrange2c.differentiate.sensitivities import SensitivityError
from lagrange2c.differentiate.trajectory import Leapfrog


@dataclass
class Calibration:
    run: Leapfrog
    name: str
    x0: np.ndarray
    v_base: np.ndarray
    modes: np.ndarray  # (k, N, d): the velocity perturbation's shapes
    steps: int
    target_x: np.ndarray
    target_v: np.ndarray
    forward_runs: int = 0
    adjoint_runs: int = 0
    history: list = field(default_factory=list)  # (forward runs so far, misfit) per evaluation

    def __post_init__(self):
        if self.name not in self.run.parameters:
            raise SensitivityError(f"{self.name!r} is not a sensitivity of the model "
                             f"(sensitivities: {', '.join(self.run.parameters) or 'none'})")

    def _start(self, p):
        p = np.asarray(p, dtype=float)
        for model in (self.run.plain, self.run.tangent, self.run.adjoint, self.run.sensitive):
            if model is not None:  # (the tangent-linear model is optional here)
                model.set_parameters(**{self.name: float(p[0])})
        return self.v_base + np.tensordot(p[1:], self.modes, axes=1)

    def _forward(self, p):
        v0 = self._start(p)
        xe, ve, points = self.run.run(self.x0, v0, self.steps)
        self.forward_runs += 1
        dx, dv = xe - self.target_x, ve - self.target_v
        value = 0.5 * float(np.sum(dx * dx) + np.sum(dv * dv))
        self.history.append((self.forward_runs, value))
        return value, dx, dv, points

    def misfit(self, p):
        return self._forward(p)[0]

    def value_and_gradient(self, p):
        """J(p) and its adjoint gradient: one forward run and one adjoint run."""
        value, dx, dv, points = self._forward(p)
        _, gv, theta = self.run.adjoint_run(points, dx, dv)
        self.adjoint_runs += 1
        grad = np.concatenate([[theta[self.name]], np.tensordot(self.modes, gv, axes=([1, 2], [0, 1]))])
        return value, grad

    def value_and_fd_gradient(self, p, eps=1e-6):
        """J(p) and its gradient by central differences: 1 + 2 len(p) forward runs."""
        p = np.asarray(p, dtype=float)
        value = self.misfit(p)
        grad = np.empty_like(p)
        for j in range(len(p)):
            step = eps * max(1.0, abs(p[j]))
            up, down = p.copy(), p.copy()
            up[j] += step
            down[j] -= step
            grad[j] = (self.misfit(up) - self.misfit(down)) / (2 * step)
        return value, grad

    def reset(self):
        self.forward_runs = self.adjoint_runs = 0
        self.history = []


METHODS = ("adjoint L-BFGS-B", "finite-difference L-BFGS-B", "Nelder-Mead")


def fit(problem: Calibration, p0, method, bounds=None, maxiter=200, tol=1e-14):
    """Minimise ``problem``'s misfit from ``p0`` by one of METHODS; returns a dict with
    the solution, the misfit, the forward and adjoint runs, the wall time and the
    history (forward runs, misfit).  Needs SciPy (the optional [mpi] extra brings it)."""
    from scipy.optimize import minimize

    problem.reset()
    start = time.perf_counter()
    if method == "Nelder-Mead":
        res = minimize(problem.misfit, p0, method="Nelder-Mead",
                       options={"maxfev": maxiter * 5, "xatol": 1e-8, "fatol": tol})
    elif method in METHODS:
        fun = problem.value_and_gradient if method.startswith("adjoint") else problem.value_and_fd_gradient
        res = minimize(fun, p0, jac=True, method="L-BFGS-B", bounds=bounds,
                       options={"maxiter": maxiter, "ftol": tol, "gtol": 1e-12})
    else:
        raise ValueError(f"unknown method {method!r}: one of {', '.join(METHODS)}")
    return {"method": method, "p": np.asarray(res.x), "misfit": float(res.fun),
            "forward_runs": problem.forward_runs, "adjoint_runs": problem.adjoint_runs,
            "wall_s": time.perf_counter() - start, "history": list(problem.history)}
