"""Calibration by the adjoint (issue 18, item 5, the non-dissipative part): fit one
run-time parameter of the model and the amplitudes of an initial velocity perturbation
so that a fixed-step leapfrog run ends at a target state.

The unknowns are p = (theta, c_1..c_k); the run starts at (x0, v_base + sum c_j mode_j)
with the parameter ``name`` = theta, and the misfit is
J(p) = 1/2 |x_end - x_target|^2 + 1/2 |v_end - v_target|^2.  Its gradient comes from
``Leapfrog.adjoint_run``: dJ/dc_j = <dJ/dv0, mode_j>, dJ/dtheta from the sensitivity
model.  The parameter must be both a run-time parameter ([codegen] runtime_parameters,
so that changing it recompiles nothing) and a sensitivity ([outputs] sensitivities) of
every model the ``Leapfrog`` holds (which has fixed h and no dissipation).

``ProfileCalibration`` does the same for a ``StateLeapfrog`` run (adaptive h and a
scene's dissipation), fitting run-time parameters such as gamma and the viscosity's alpha
to a density and velocity profile at the end of the run.

``Calibration`` counts whole forward runs and adjoint runs, so that the adjoint-driven
fit can be compared with a gradient-free one and with central finite differences.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from lagrange2c.differentiate.sensitivities import SensitivityError
from lagrange2c.differentiate.trajectory import Leapfrog, StateLeapfrog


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


@dataclass
class ProfileCalibration:
    """Fit run-time parameters of a ``StateLeapfrog`` run (adaptive h, dissipation: e.g.
    gamma and the viscosity's alpha of a shock tube) to a target density and velocity
    profile at its end: J(p) = 1/2 |rho_end - rho*|^2 + 1/2 |v_end - v*|^2.

    ``names``: the parameters p, each a run-time parameter and a sensitivity of every
    model the run holds.  ``start(p)`` gives the initial y0 = (v0, q0) and dy0/dp (one
    (N, k) array per name), for an initial state that depends on p (the entropy
    A0 = P0 / rho0^gamma of given pressures and densities depends on gamma).  The
    gradient: the adjoint of the final density (the adjoint model at the end), then the
    run's adjoint, then dJ/dp_j = theta_j + <ybar_0, dy0/dp_j> + <rho - rho*, drho/dp_j>.
    The counters and ``history`` are those of :class:`Calibration`, so :func:`fit` runs it.
    """

    run: StateLeapfrog
    names: tuple[str, ...]
    x0: np.ndarray
    start: Callable[[np.ndarray], tuple[np.ndarray, list]]
    steps: int
    target_rho: np.ndarray
    target_v: np.ndarray
    forward_runs: int = 0
    adjoint_runs: int = 0
    history: list = field(default_factory=list)

    def __post_init__(self):
        missing = [n for n in self.names if n not in self.run.parameters]
        if missing:
            raise SensitivityError(f"{missing[0]!r} is not a sensitivity of the model "
                                   f"(sensitivities: {', '.join(self.run.parameters) or 'none'})")

    def _set(self, p):
        values = {n: float(v) for n, v in zip(self.names, p)}
        for model in (self.run.plain, self.run.tangent, self.run.adjoint, self.run.sensitive):
            if model is not None:
                model.set_parameters(**values)

    def profile(self, p):
        """(rho, v) at the end of the run from p, the end point (x, y, h) and the points."""
        p = np.asarray(p, dtype=float)
        self._set(p)
        y0, _ = self.start(p)
        xe, ye, points = self.run.run(self.x0, y0, self.steps)
        out = self.run._eval(self.run.plain, xe, ye, points[-1][2])
        self.forward_runs += 1
        return out["rho"], ye[:, :self.run.d], (xe, ye, out.get("h", points[-1][2])), points

    def _forward(self, p):
        rho, v, end, points = self.profile(p)
        drho, dv = rho - self.target_rho, v - self.target_v
        value = 0.5 * float(np.sum(drho * drho) + np.sum(dv * dv))
        self.history.append((self.forward_runs, value))
        return value, drho, dv, end, points

    def misfit(self, p):
        return self._forward(p)[0]

    def value_and_gradient(self, p):
        """J(p) and its adjoint gradient: one forward run and one adjoint run."""
        p = np.asarray(p, dtype=float)
        value, drho, dv, end, points = self._forward(p)
        xbar, ybar = self.run.vjp(end, np.zeros((len(drho), len(self.run._rates()))), {"rho": drho})
        ybar[:, :self.run.d] += dv
        _, gy0, theta = self.run.adjoint_run(points, xbar, ybar)
        self.adjoint_runs += 1
        _, dy0 = self.start(p)
        direct = self.run._eval(self.run.sensitive, *end)  # rho's own dependence on p
        grad = np.array([theta[n] + float(np.sum(gy0 * dy0[j]))
                         + float(np.sum(drho * direct.get(f"drho_d{n}", 0.0)))
                         for j, n in enumerate(self.names)])
        return value, grad

    def value_and_fd_gradient(self, p, eps=1e-6):
        """J(p) and its gradient by central differences: 1 + 2 len(p) forward runs."""
        return Calibration.value_and_fd_gradient(self, p, eps)  # type: ignore[arg-type]

    def reset(self):
        self.forward_runs = self.adjoint_runs = 0
        self.history = []
