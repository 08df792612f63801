"""The tangent-linear and adjoint models of a leapfrog run, in Python around the emitted
tangent and adjoint models: ``Leapfrog`` (fixed h, fixed dt, no dissipation) and
``StateLeapfrog`` (adaptive h and a scene's dissipation, whose heat field and switch
alpha are part of the state).

One step is the integrator's kick-drift-kick (templates/integrator.c.j2):

    v' = v + dt/2 a,   x1 = x + dt v',   a1 = a(x1, v'),   v1 = v' + dt/2 a1

with a carried from the step before (a0 = a(x0, v0)).  The tangent-linear model pushes
(dx, dv, da) through the same lines, da1 = J(x1, v') (dx1, dv') + sum_k da/dtheta_k
dtheta_k; the adjoint runs them backwards, each a(x1, v') by the adjoint model
(w^T J) at the point the forward run stored (every step is a checkpoint: the memory
is steps x N x 2d numbers).  Nothing here imports the compiled models: it takes any
objects with their ``evaluate(x, v, m, h, fields=...)``, so that this stage stays
before the code generator.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lagrange2c.differentiate.forward import Direction
from lagrange2c.differentiate.sensitivities import cotangent_outputs, derivatives, tangent_inputs
from lagrange2c.ir import symbols as S


@dataclass
class Leapfrog:
    """A fixed-step KDK run of one model and its derivatives.

    ``plain``: the model; ``tangent``/``adjoint``: ``api.tangent(model)`` and
    ``api.adjoint(model)``; ``sensitive``: the model with ``[outputs] sensitivities``
    (None: no parameter derivatives).  ``m``, ``h`` and ``fields`` stay fixed."""

    plain: Any
    tangent: Any
    adjoint: Any
    m: np.ndarray
    h: np.ndarray
    dt: float
    sensitive: Any = None
    fields: dict = field(default_factory=dict)

    @property
    def parameters(self) -> tuple[str, ...]:
        return () if self.sensitive is None else self.sensitive.spec.sensitivities

    def _eval(self, model, x, v, extra=None):
        return model.evaluate(x, v, self.m, self.h, fields={**self.fields, **(extra or {})}, threads=1)

    def accel(self, x, v):
        return self._eval(self.plain, x, v)["a"]

    @staticmethod
    def _columns(prefix, values, suffix):
        return {f"{prefix}{a}{suffix}": values[:, k] for k, a in enumerate("xyz"[:values.shape[1]])}

    def jvp(self, x, v, dx, dv):
        fixed = {f"{f}_dot": np.zeros(len(x)) for f in self.fields}  # the fields do not move
        out = self._eval(self.tangent, x, v, {**self._columns("", dx, "_dot"),
                                              **self._columns("v", dv, "_dot"), **fixed})
        return derivatives(out, "dot", x.shape[1], parameter=False)["a"]

    def vjp(self, x, v, abar):
        zero = np.zeros(len(x))
        out = self._eval(self.adjoint, x, v, {"rho_bar": zero, "drho_dt_bar": zero,
                                              **self._columns("a", abar, "_bar")})
        axes = "xyz"[:x.shape[1]]
        return (np.stack([out[f"{a}_bar"] for a in axes], 1),
                np.stack([out[f"v{a}_bar"] for a in axes], 1))

    def da_dparameters(self, x, v):
        if self.sensitive is None:
            return {}
        out = self._eval(self.sensitive, x, v)
        return {p: derivatives(out, p, x.shape[1])["a"] for p in self.parameters}

    def step(self, x, v, a):
        """One KDK step from (x, v) with a carried: (x1, v1, a1, the point (x1, v'))
        (one evaluation; checkpoint.py recomputes steps through it)."""
        half = v + 0.5 * self.dt * a
        x = x + self.dt * half
        a = self.accel(x, half)
        return x, half + 0.5 * self.dt * a, a, (x, half)

    def run(self, x, v, steps):
        """(x, v) after ``steps`` steps and the points (x1, v') where a was evaluated."""
        x, v = np.array(x, dtype=float), np.array(v, dtype=float)
        points = [(x, v)]
        a = self.accel(x, v)
        for _ in range(steps):
            x, v, a, point = self.step(x, v, a)
            points.append(point)
        return x, v, points

    def tangent_linear(self, points, dx, dv, dtheta=None):
        """(dx, dv) at the end of the run through ``points`` for initial (dx, dv) and
        parameter changes ``dtheta`` ({name: value})."""
        def da(point, dx, dv):
            x, v = point
            total = self.jvp(x, v, dx, dv)
            for p, d in self.da_dparameters(x, v).items():
                total = total + (dtheta or {}).get(p, 0.0) * d
            return total

        a = da(points[0], dx, dv)
        for point in points[1:]:
            half = dv + 0.5 * self.dt * a
            dx = dx + self.dt * half
            a = da(point, dx, half)
            dv = half + 0.5 * self.dt * a
        return dx, dv

    def adjoint_run(self, points, xbar, vbar):
        """The gradient (d/dx0, d/dv0, {parameter: d/dtheta}) of <xbar, x_end> + <vbar, v_end>,
        the steps backwards: at the start of step k, ``abar`` holds what the next step's
        half = v_k + dt/2 a_k gave a_k, and ``vbar`` the adjoint of v_k."""
        xbar, vbar = np.array(xbar, dtype=float), np.array(vbar, dtype=float)
        theta = dict.fromkeys(self.parameters, 0.0)
        abar = np.zeros_like(xbar)

        def through_a(k, abar):  # a_k = a(points[k]): its adjoint onto x_k, v' and theta
            x, v = points[k]
            gx, gv = self.vjp(x, v, abar)
            for p, d in self.da_dparameters(x, v).items():
                theta[p] += float(np.sum(abar * d))
            return gx, gv

        for k in range(len(points) - 1, 0, -1):
            abar = abar + 0.5 * self.dt * vbar  # v_k = half + dt/2 a_k
            gx, gv = through_a(k, abar)
            xbar = xbar + gx
            half = vbar + gv + self.dt * xbar  # x_k = x_(k-1) + dt half
            vbar, abar = half, 0.5 * self.dt * half  # half = v_(k-1) + dt/2 a_(k-1)
        gx, gv = through_a(0, abar)
        return xbar + gx, vbar + gv, theta


@dataclass
class StateLeapfrog:
    """A fixed-step KDK run with adaptive h and a dissipative scene's per-particle state.

    Besides (x, v) the run integrates the ``evolved`` fields q (the heat field A that the
    dissipation heats, the switch's alpha) with their rates d<q>/dt from the model, kicked
    like v: with y = (v, q) and b = (a, dq/dt)

        y' = y + dt/2 b,   x1 = x + dt v',   b1 = b(x1, y'),   y1 = y' + dt/2 b1.

    With adaptive h, each evaluation starts its Newton solve from the h of the one before
    and converges to ``h_tolerance``; the converged h is a function of (x, q) (the tangent
    and adjoint models differentiate through the solve), so it is not part of the state.
    ``fields`` are the fields held fixed.  The tangent-linear model and the adjoint take
    and give (x, v, q) together; ``points`` (every evaluation: x, y, h) are the checkpoints.
    """

    plain: Any
    tangent: Any
    adjoint: Any
    m: np.ndarray
    h: np.ndarray  # the first evaluation's h (adaptive: its initial guess)
    dt: float
    sensitive: Any = None
    fields: dict = field(default_factory=dict)
    evolved: tuple[str, ...] = ()
    h_tolerance: float | None = 1e-14

    @property
    def parameters(self) -> tuple[str, ...]:
        return () if self.sensitive is None else self.sensitive.spec.sensitivities

    @property
    def d(self) -> int:
        return self.plain.spec.dimension

    def _rates(self) -> tuple[str, ...]:
        return tuple("a" + a for a in "xyz"[:self.d]) + tuple(f"d{q}_dt" for q in self.evolved)

    def _fields_at(self, y):
        return {**self.fields, **{name: y[:, self.d + k] for k, name in enumerate(self.evolved)}}

    def _eval(self, model, x, y, h, extra=None):
        return model.evaluate(x, y[:, :self.d], self.m, h, fields={**self._fields_at(y), **(extra or {})},
                              threads=1, h_tolerance=self.h_tolerance)

    @staticmethod
    def _stack(out, names):
        """Columns of an evaluation's outputs (its "a" is one (N, d) array)."""
        def column(n):
            if n not in out and n[:1] == "a" and "a" in out:
                return out["a"][:, "xyz".index(n[1])]
            return out[n]

        return np.stack([column(n) for n in names], axis=1)

    def rates(self, x, y, h):
        """b = (a, dq/dt) at (x, y) and the converged h."""
        out = self._eval(self.plain, x, y, h)
        return self._stack(out, self._rates()), out.get("h", h)

    def initial(self, v, q=None):
        """y = (v, q) from v (N, d) and {name: (N,)} of the evolved fields."""
        return np.concatenate([np.asarray(v, dtype=float).reshape(len(self.m), self.d)]
                              + [np.asarray(q[n], dtype=float)[:, None] for n in self.evolved], axis=1)

    def run(self, x, y, steps):
        """(x, y) after ``steps`` steps and the points (x, y', h) of every evaluation."""
        x, y = np.array(x, dtype=float), np.array(y, dtype=float)
        b, h = self.rates(x, y, self.h)
        points = [(x, y, h)]
        for _ in range(steps):
            half = y + 0.5 * self.dt * b
            x = x + self.dt * half[:, :self.d]
            b, h = self.rates(x, half, h)
            points.append((x, half, h))
            y = half + 0.5 * self.dt * b
        return x, y, points

    def _inputs(self):
        spec = self.plain.spec
        return tangent_inputs(spec), cotangent_outputs(spec)

    def jvp(self, point, dx, dy):
        x, y, h = point
        inputs, _ = self._inputs()
        axes = "xyz"[:self.d]
        seeds = {name: np.zeros(len(x)) for name in inputs}  # fixed fields: no tangent
        seeds |= {a: dx[:, k] for k, a in enumerate(axes)} | {"v" + a: dy[:, k] for k, a in enumerate(axes)}
        seeds |= {q: dy[:, self.d + k] for k, q in enumerate(self.evolved)}
        out = self._eval(self.tangent, x, y, h, {f"{k}_dot": s for k, s in seeds.items()})
        return self._stack(out, [f"{r}_dot" for r in self._rates()])

    def vjp(self, point, bbar, outputs=None):
        """(xbar, ybar) of <bbar, b(x, y)> + sum_k <outputs[k], k(x, y)> for more outputs
        ({"rho": cotangent...}, of ``cotangent_outputs``)."""
        x, y, h = point
        bars = {name: np.zeros(len(x)) for name in self._inputs()[1]}
        bars |= {r: bbar[:, k] for k, r in enumerate(self._rates())} | (outputs or {})
        out = self._eval(self.adjoint, x, y, h, {f"{k}_bar": s for k, s in bars.items()})
        axes = "xyz"[:self.d]
        ybar = [f"v{a}_bar" for a in axes] + [f"{q}_bar" for q in self.evolved]
        return self._stack(out, [f"{a}_bar" for a in axes]), self._stack(out, ybar)

    def db_dparameters(self, point):
        if self.sensitive is None:
            return {}
        out = self._eval(self.sensitive, *point)
        return {p: self._stack(out, [Direction(p, parameter=S.parameter(p)).tangent_name(r)
                                     for r in self._rates()]) for p in self.parameters}

    def tangent_linear(self, points, dx, dy, dtheta=None):
        """(dx, dy) at the end of the run through ``points`` for initial (dx, dy) and
        parameter changes ``dtheta`` ({name: value})."""
        def db(point, dx, dy):
            total = self.jvp(point, dx, dy)
            for p, d in self.db_dparameters(point).items():
                total = total + (dtheta or {}).get(p, 0.0) * d
            return total

        dx, dy = np.array(dx, dtype=float), np.array(dy, dtype=float)
        b = db(points[0], dx, dy)
        for point in points[1:]:
            half = dy + 0.5 * self.dt * b
            dx = dx + self.dt * half[:, :self.d]
            b = db(point, dx, half)
            dy = half + 0.5 * self.dt * b
        return dx, dy

    def adjoint_run(self, points, xbar, ybar):
        """The gradient (d/dx0, d/dy0, {parameter: d/dtheta}) of <xbar, x_end> + <ybar, y_end>,
        the steps backwards (as ``Leapfrog.adjoint_run``, with y for v)."""
        xbar, ybar = np.array(xbar, dtype=float), np.array(ybar, dtype=float)
        theta = dict.fromkeys(self.parameters, 0.0)
        bbar = np.zeros_like(ybar)

        def through_b(k, bbar):  # b_k = b(points[k]): its adjoint onto x_k, y' and theta
            gx, gy = self.vjp(points[k], bbar)
            for p, d in self.db_dparameters(points[k]).items():
                theta[p] += float(np.sum(bbar * d))
            return gx, gy

        drift = np.zeros_like(ybar)
        for k in range(len(points) - 1, 0, -1):
            bbar = bbar + 0.5 * self.dt * ybar  # y_k = half + dt/2 b_k
            gx, gy = through_b(k, bbar)
            xbar = xbar + gx
            drift[:, :self.d] = self.dt * xbar  # x_k = x_(k-1) + dt half_v
            half = ybar + gy + drift
            ybar, bbar = half, 0.5 * self.dt * half  # half = y_(k-1) + dt/2 b_(k-1)
        gx, gy = through_b(0, bbar)
        return xbar + gx, ybar + gy, theta
