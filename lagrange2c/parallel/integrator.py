"""The leapfrog of ``NAME_advance`` on P ranks: every method is collective.

The step is the C's (emit/integrator.py in templates/integrator.c.j2), step for step: the same limited
time step (here the minimum over the ranks), kick, drift (with the adaptive-h start
and the periodic wrap), evaluation, kick, and one evaluation at the end of a call.
Between drift and evaluation the particles migrate to the ranks that own their
place on the curve; the evaluation builds the halo, runs the density stage, sends the
ghosts their owners' results, and runs the force stage.  The results equal the
serial run's to round-off (the sums run in another order).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from lagrange2c.errors import EvaluationError
from lagrange2c.ir import symbols as S
from lagrange2c.parallel import curve
from lagrange2c.parallel.checks import Agreed, Checks
from lagrange2c.parallel.exchange import Plan, Timers
from lagrange2c.parallel.fields import ghost_fields
from lagrange2c.parallel.halo import SLACK, Geometry, allreduce_array, arc_centres, ghost_plan, unwrapped
from lagrange2c.parallel.stages import Stages
from lagrange2c.run.runtime import landed_step, limited_step, totals

#: the halo is built for h up to this times the h a solve starts from; a solve that
#: ends beyond it is repeated with a halo for this times its result
H_MARGIN = 1.25
#: a halo built for g serves a solve that starts from up to g / H_REUSE (its end is checked)
H_REUSE = 1.1
#: the halo reaches this much further than the kernel, and serve the next steps
#: until some particle has moved half of that (Verlet's skin)
SKIN = 0.15
MAX_WIDENINGS = 8
#: one rank puts its particles in the C's cell order this often (as the serial Integrator)
SORT_INTERVAL = 16
#: re-cut when the slowest rank's evaluation takes this much longer than the mean ...
IMBALANCE_THRESHOLD = 0.2
#: ... and at least this many steps have passed since the last cut (timings are noisy)
RECUT_INTERVAL = 10


@dataclass
class Clock:
    """The fields of ``NAME_clock`` the step reads and writes."""

    courant: float = 0.3
    force_factor: float = 0.0
    dt_fixed: float = 0.0
    dt_min: float = 0.0
    dt_max: float = 0.0
    dt_growth: float = 0.0
    t: float = 0.0
    dt: float = 0.0
    steps: int = 0
    dt_estimate: float = 0.0
    initialised: bool = False


class DistributedIntegrator:
    def __init__(self, comm, compiled, cols=None, threads=0, h_tolerance=None, courant=0.3,
                 dt_fixed=0.0, dt_min=0.0):
        self.comm, self.compiled, self.eqs = comm, compiled, compiled.equations
        eqs = self.eqs
        self.fields = ghost_fields(eqs)  # (refuses what a halo cannot serve, before any work)
        self.geo = Geometry.of_compiled(compiled)
        self.stages = Stages(compiled, threads, h_tolerance)
        self.names = self.stages.arrays
        self.axes = S.axes(eqs.dimension)
        cols = cols or {}
        n = len(cols["m"]) if "m" in cols else 0
        self.local = {k: np.array(cols[k], dtype=float) if k in cols else np.zeros(n) for k in self.names}
        self.ids = np.arange(n, dtype=np.int64)
        self.clock = Clock(courant=courant, dt_fixed=dt_fixed, dt_min=dt_min)
        sim = eqs.simulation
        self.evolved = [(f, f"d{f}_dt") for f in ([sim.heat_field] if sim and sim.heat_field else [])
                        if f in self.local]
        if "alpha" in self.local and "dalpha_dt" in self.local:
            self.evolved.append(("alpha", "dalpha_dt"))
        self.timers = Timers()
        self.checks = Checks(comm, self.timers)
        self._agreed: Agreed | None = None  # the last evaluation's (times, cost, time step)
        self._next_dt: tuple | None = None  # (dt, courant, force_factor) it agreed
        self._buffers: dict[str, np.ndarray] | None = None  # (locals then ghosts: see _held)
        self._buffered = (0, 0)
        self._ghost_zeroed = [k for k in self.names if k not in self.fields.inputs]
        self.evaluations = 0
        self.recuts = 0
        self.widenings = 0  # evaluations repeated with a wider halo (an h solve ended outside it)
        self.ghosts = 0
        self.neighbours: list[int] = []  # ranks it exchanged with at the last halo build, by layer
        self.step_compute = 0.0  # C seconds of the last evaluation on this rank
        self.weights = None  # cost of each local particle, from the last evaluation
        self._cut_at = 0
        self._lost = 0.0  # seconds the slowest rank's evaluations exceeded the mean since the last cut
        self._cut_cost = 0.0  # seconds the last re-cut took (decomposition and migration)
        self._halo: tuple | None = None  # (positions, plan, guesses) of the last rebuild
        self._moved = True  # some particle changed rank since the last rebuild
        self._still = False  # no particle moved or changed rank since the last evaluation
        self.rebuilds = 0  # halos built (the other evaluations reuse the last)
        self._centre = np.full(eqs.dimension, np.nan)  # (each periodic axis's held arc's, at the rebuild)
        self.open_axes = 0  # the last evaluation's (NAME_options.open_axes: the axes its cells did not wrap)
        self.migrated = 0  # particles that drifted onto this rank from another (cuts aside)
        self._reuse_hint: bool | None = None  # the halo serves the next evaluation (all ranks agreed)
        self.cuts: np.ndarray  # (both set by the first cut, below)
        self.frame: curve.Frame
        self._sorted_at = 0
        self._decompose(np.ones(n))
        self._sort_into_cells()

    # -- decomposition and migration ------------------------------------------------

    @property
    def n_local(self) -> int:
        return len(self.ids)

    def _frame(self):
        from mpi4py import MPI

        d, geo = self.geo.dimension, self.geo
        x = self._positions()
        lo = allreduce_array(self.comm, x.min(axis=0) if len(x) else np.full(d, np.inf), MPI.MIN)
        hi = allreduce_array(self.comm, x.max(axis=0) if len(x) else np.full(d, -np.inf), MPI.MAX)
        span = np.maximum(hi - lo, 1e-300)
        lower = np.where(geo.periodic, geo.lower, lo - 0.25 * span)
        return curve.Frame(lower, np.where(geo.periodic, geo.size, 1.5 * span))

    def _positions(self) -> np.ndarray:
        return np.stack([self.local[a] for a in self.axes], axis=1) if self.axes else np.zeros((0, 0))

    def _decompose(self, weights):
        from mpi4py import MPI

        with self.timers.timed("decomposition"):
            self.frame = self._frame()
            keys = self.frame.keys(self._positions())
            self.cuts = curve.cut_points(keys, weights, self.comm.size, self.geo.dimension,
                                         lambda h: allreduce_array(self.comm, h, MPI.SUM))
        self._cut_at = self.clock.steps
        self._migrate(np.argsort(keys, kind="stable"))

    def _migrate(self, order=None):
        """Particles to the ranks that own their place on the curve.  ``order`` (at a
        cut): the local rows in curve order, so that each rank's particles arrive
        sorted along it and a particle's neighbours lie near it in memory."""
        self._still = False
        rows = np.arange(self.n_local) if order is None else order
        with self.timers.timed("decomposition"):
            dest = curve.owners(self.frame.keys(self._positions()[rows]), self.cuts)
        plan = Plan(self.comm, rows, dest, self.timers)
        arrived = plan.n_received - int(plan.received[self.comm.rank])
        self._moved |= order is not None or bool((plan.counts.sum() - plan.counts[self.comm.rank]) or arrived)
        if order is None:
            self.migrated += arrived
        got = plan.send([self.local[k] for k in self.names] + [self.ids.astype(float)])
        self.local = dict(zip(self.names, got[:-1]))
        self.ids = got[-1].astype(np.int64)

    def _rebalance(self):
        """Re-cut along the curve by the measured cost of each particle when the
        slowest rank's evaluation is too far above the mean, and the time so lost
        since the last cut exceeds what that cut took (timings of a fraction of a
        millisecond are noise, and a cut moves many particles)."""
        from mpi4py import MPI

        if self.comm.size == 1:  # (one rank owns every place: nothing to cut or migrate)
            if self.clock.steps - self._sorted_at >= SORT_INTERVAL:
                self._sort_into_cells()
            return
        stale = self._stale(self.local["h"] * (H_REUSE if self.eqs.adaptive else 1.0))
        # (the inputs of the evaluation that follows are final here: their check rides along)
        stale = self.checks.agree(self._input_message(), stale).flag
        self._reuse_hint = not stale  # (the evaluation that follows need not ask again)
        # the times of the last evaluation, agreed with its checks
        slowest = self._agreed.time_max if self._agreed else self.step_compute
        mean = self._agreed.time_sum / self.comm.size if self._agreed else self.step_compute
        self.timers.add("imbalance", float(slowest - self.step_compute))
        self._lost += float(slowest - mean)
        if (self.comm.size > 1 and mean > 0 and slowest > (1 + IMBALANCE_THRESHOLD) * mean
                and self._lost > self._cut_cost and self.weights is not None
                and self.clock.steps - self._cut_at >= RECUT_INTERVAL):
            self.recuts += 1
            start = time.perf_counter()
            self._decompose(self.weights)
            self._cut_cost = self.comm.allreduce(time.perf_counter() - start, op=MPI.MAX)
            self._lost = 0.0
            self._reuse_hint = False
            self._sort_into_cells()
        elif stale:
            # (while the halo still serves, a particle that crossed a cut stays where it
            # is: the halo follows the particles a rank holds, not its range of the
            # curve, and the keys and the exchange of a migration cost 8 ms a step of
            # Sedov's 90 at N = 2304; it moves with the next rebuild)
            self._migrate()
            self._sort_into_cells()  # (the halo is rebuilt next: its plan names local rows)

    def _sort_into_cells(self):
        """The locals in the order of the C's cell list over them, so that its copies
        into cell order and its stores back run through memory in order (a Hilbert
        order is not the cells' row order); only where the halo is rebuilt next, or
        there is none."""
        if not self.n_local:
            return
        try:
            order = self.compiled.cell_order(self.local)
        except EvaluationError:
            return  # (a non-finite x or bad h: the evaluation reports it, by particle)
        self._sorted_at = self.clock.steps
        if order is not None:
            self.local = {k: v[order] for k, v in self.local.items()}
            self._still = False  # (the halo's plan names local rows)
            self.ids = self.ids[order]

    # -- one evaluation -------------------------------------------------------------

    def _check(self, code, bad, n_held, what):
        if code == 0:
            return ""
        ident = self._ghost_ids[bad - self.n_local] if self.n_local <= bad < n_held else \
            (self.ids[bad] if 0 <= bad < self.n_local else None)
        return self.stages.message(code, ident, what)

    def _what(self) -> str:
        # (the serial Integrator's words: a run fails with the same line on any rank count)
        return f"{self.eqs.name}_advance failed at t = {self.clock.t:.6g}, step {self.clock.steps}"

    def _input_message(self) -> str:
        """The C's own input check, before a non-finite position reaches the curve and
        the halo: its message naming the first bad particle, or ""."""
        if all(np.isfinite(self.local[k]).all() for k in self.fields.inputs):
            return ""  # (one column at a time: no (inputs, N) table a step)
        finite = np.all([np.isfinite(self.local[k]) for k in self.fields.inputs], axis=0)
        code = _error_code(self.stages, "ERR_NONFINITE_INPUT")
        return self.stages.message(code, self.ids[int(np.argmin(finite))], self._what())

    def evaluate(self, time_step: bool = True):
        """rho, forces and every output of the local particles (collective); without
        ``time_step`` the time step it agrees is inf (the next evaluation's serves: the
        last step of an ``advance`` call, followed by its closing evaluation)."""
        nl, eqs, f = self.n_local, self.eqs, self.fields
        what = self._what()
        if self.comm.size == 1:  # (no halo: the whole evaluation in one call, as in serial)
            self.checks.agree(self._input_message())
            return self._evaluate_alone(what, time_step)
        h_start = self.local["h"].copy()
        guess = h_start * (H_MARGIN if eqs.adaptive else 1.0)
        compute = 0.0
        hint, self._reuse_hint = self._reuse_hint, None
        if hint is None and self._still:
            hint = True  # (the step's closing evaluation: nothing moved since the last one)
        if hint is None:  # (else _rebalance checked the inputs and asked every rank already)
            stale = self._stale(h_start * (H_REUSE if eqs.adaptive else 1.0))
            stale = self.checks.agree(self._input_message(), stale).flag
        reuse = not stale if hint is None else hint
        for attempt in range(MAX_WIDENINGS):
            if not (attempt == 0 and reuse and self._halo):  # (else the last halo still holds every pair)
                if self._halo:
                    self._halo[1].free()
                positions = self._positions()  # (only here: a step that keeps the halo needs none)
                self._halo = (positions, self._ghost_plan(positions, guess * (1 + SKIN)), guess)
                self._centre = arc_centres(self.geo, positions)  # (where the held go, unwrapped)
                self._moved = False
                self.rebuilds += 1
            _, plan, guess = self._halo
            ng = plan.n_received
            with self.timers.timed("packing"):
                held = self._held(nl, ng)
                held["h"][:nl] = h_start  # (a widening's retry starts the solve again)
            ghost_ids = np.empty(ng)
            plan.send([self.local[k] for k in f.inputs] + [self.ids.astype(float)],
                      into=[held[k][nl:] for k in f.inputs] + [ghost_ids])
            self._ghost_ids = ghost_ids.astype(np.int64)
            p, keep_p = self.stages.particles(self._opened(held, nl, guess), nl + ng)
            t0 = time.perf_counter()
            # the locals alone (NAME_density_subset), the C's cell list over every held
            # particle: a ghost's results are its owner's, and its solve on the partial
            # neighbourhood this rank holds was 40 % of Sedov's density stage at 2 ranks
            code, bad = self.stages.run("density", p, None, nl)
            compute += time.perf_counter() - t0
            failed = self._check(code, bad, nl + ng, what)
            if not eqs.adaptive:
                break  # (a fixed h needs no widening: a failure is told with the forces')
            short = held["h"][:nl] > guess
            if not self.checks.agree(failed, bool(short.any())).flag:
                break
            guess = np.where(short, held["h"][:nl] * H_MARGIN, guess)
            self.widenings += 1
        else:
            self.checks.agree(f"{what}: the smoothing lengths did not settle within the halo after "
                       f"{MAX_WIDENINGS} widenings")
        plan.send([held[k][:nl] for k in f.density_outputs], into=[held[k][nl:] for k in f.density_outputs])
        t0 = time.perf_counter()
        code, bad = self.stages.run("forces", p, None, nl)  # (the locals' forces alone)
        compute += time.perf_counter() - t0
        failed = failed or self._check(code, bad, nl + ng, what)
        p.n = nl  # (the locals: the time step's criteria)
        dt = self.stages.stable_time_step(p, self.clock) if time_step and not failed else np.inf
        del keep_p  # (the locals are held's first rows already: nothing to copy back)
        self._measured(compute, failed, dt)
        self._still = True  # (until a drift, a migration or a sort; the same on every rank)
        self.ghosts = ng

    def _opened(self, held: dict[str, np.ndarray], nl: int, guess: np.ndarray) -> dict[str, np.ndarray]:
        """The held arrays as the stages get them, and their options' open axes: on a
        periodic axis whose part this rank holds leaves a gap of more than two reaches,
        copies of the positions unwrapped to one image and the axis open (the C's cells
        then cover the arc held, not the whole box: at P ranks the box's would be P
        times too many for its budget, and coarsen).  The held state is not changed.
        The reach: the ghosts' h, and the locals' guess (a solve that ends beyond it is
        repeated with a wider halo, and so checked again)."""
        h = held["h"]
        largest = max(float(guess.max(initial=0.0)), float(h.max(initial=0.0)))
        mask, columns = unwrapped(self.geo, self._centre, [held[a] for a in self.axes],
                                  self.geo.support * largest * (1 + SLACK))
        if self.geo.periodic.any():  # (the member exists in periodic models only)
            self.stages.opt.open_axes = mask
        self.open_axes = mask
        return {**held, **dict(zip(self.axes, columns))} if mask else held

    def _held(self, nl: int, ng: int) -> dict[str, np.ndarray]:
        """Every array of the locals then the ghosts, the locals' columns being
        ``self.local``'s own (views of the first rows: the stages write the locals'
        results in place, and a step that keeps the halo copies only the ghosts'
        inputs); made anew when the counts change or the locals were replaced (a
        migration, a sort).  The ghosts' other fields start at zero, as their owners
        do not send them."""
        buf = self._buffers
        if buf is None or self._buffered != (nl, ng) or \
                any(self.local[k].base is not buf[k] for k in self.names):
            buf = {k: np.zeros(nl + ng) for k in self.names}
            for k in self.names:
                buf[k][:nl] = self.local[k]
                self.local[k] = buf[k][:nl]
            self._buffers, self._buffered = buf, (nl, ng)
        else:
            for k in self._ghost_zeroed:
                buf[k][nl:] = 0.0
        return buf

    def _evaluate_alone(self, what, time_step):
        """One rank: both stages in one call on the C's cell list (its fused passes)."""
        p, keep = self.stages.particles(self.local, self.n_local)
        t0 = time.perf_counter()
        code, bad = self.stages.run("evaluate", p, None)
        compute = time.perf_counter() - t0
        failed = self._check(code, bad, self.n_local, what)
        dt = self.stages.stable_time_step(p, self.clock) if time_step and not failed else np.inf
        del keep
        self._measured(compute, failed, dt)
        self.ghosts = 0

    def _cost(self) -> np.ndarray:
        """Each local particle's relative cost: the neighbours its kernel holds,
        rho h^d / m up to a constant (the pairs the C visits)."""
        loc = self.local
        if "rho" not in loc or not self.n_local:
            return np.ones(self.n_local)
        return loc["rho"] * loc["h"] ** self.geo.dimension / loc["m"]

    def _measured(self, compute, failed, dt):
        """The evaluation's end, agreed by every rank (its failure, compute time and
        cost, the smallest time step ``dt`` of the locals); its timers, and the
        particles' weights for the next cut: each one's cost at this rank's measured
        seconds per unit of cost (its ghosts, its h solves' iterations included), so
        that the particles of a slow rank weigh more and the cut moves towards
        balancing the time, not the count; the unit of cost a rank without particles
        measured nothing at is the mean of all.  The next kick's time step is agreed
        here too: the C's criteria read h, the sound speed, the signal velocity and
        a, which the kick leaves as they are."""
        cost = self._cost()
        agreed = self.checks.agree(failed, dt=dt, seconds=compute, cost=float(cost.sum()))
        self.timers.add("compute", compute)
        self.step_compute = compute
        self._agreed = agreed
        self._next_dt = (agreed.dt, self.clock.courant, self.clock.force_factor)
        spent, visited = agreed.time_sum, agreed.cost_sum
        total = float(cost.sum())
        rate = compute / total if total > 0 else (spent / visited if visited > 0 else 0.0)
        self.weights = cost * rate
        self.evaluations += 1

    def _ghost_plan(self, positions, built) -> Plan:
        """The halo, ``fields.layers`` kernel reaches deep: each layer beyond the first
        covers the neighbours of the ghosts of the layers before it (their positions
        and reaches sent first), so that those ghosts' neighbourhoods are complete."""
        plan = ghost_plan(self.comm, self.geo, positions, built, self.timers)
        self.neighbours = [len(plan.neighbours)]  # (each layer's: the last one's sends the ghosts)
        for _ in range(self.fields.layers - 1):
            *x, reach = plan.send([self.local[a] for a in self.axes] + [built])
            plan.free()
            plan = ghost_plan(self.comm, self.geo, positions, built, self.timers,
                              cover=(np.stack(x, axis=1), reach))
            self.neighbours.append(len(plan.neighbours))
        return plan

    def _stale(self, guess) -> bool:
        """Whether the last halo may not serve this evaluation (this rank's
        part; the halo serves if no rank's is stale): a particle changed rank since,
        one moved more than half the skin, or an h needs more than it was built for.
        (An extra ghost changes no sum: the C skips a pair beyond the kernel before
        adding anything.)"""
        if self._halo is None:
            return True  # (the same on every rank: the first evaluation)
        built_at, valid = self._halo[0], self._halo[2]
        if self._moved or len(built_at) != self.n_local or not bool(np.all(guess <= valid)):
            return True
        # a pair within support * max(g_i, g_j) * (1 + SKIN) was in the halo: each
        # particle moving less than half its own share of the skin keeps every pair in.
        # (A column at a time: with an (N, d) table of the moves and a sum over its rows
        # this took 1.2 ms of CPU a sound-wave step at 32768 particles a rank, now 0.5.)
        moved2 = np.zeros(self.n_local)
        for a, axis in enumerate(self.axes):
            step = self.local[axis] - built_at[:, a]
            if self.geo.periodic[a]:  # (a wrap across the box is no move)
                size = self.geo.size[a]
                step -= size * np.rint(step / size)
            step *= step
            moved2 += step
        return bool(np.any(moved2 > (0.5 * SKIN * self.geo.support * valid) ** 2))

    # -- the step -------------------------------------------------------------------

    def _limited_step(self) -> float:
        from mpi4py import MPI

        agreed, self._next_dt = self._next_dt, None
        if agreed is not None and agreed[1:] == (self.clock.courant, self.clock.force_factor):
            return limited_step(self.clock, agreed[0])  # (reduced with the last evaluation's checks)
        p, keep = self.stages.particles(self.local, self.n_local)
        mine = self.stages.stable_time_step(p, self.clock)
        with self.timers.timed("communication"):
            dt = self.comm.allreduce(mine, op=MPI.MIN)
        return limited_step(self.clock, dt)

    def _moving(self) -> np.ndarray:
        return self.local["fixed"] == 0 if "fixed" in self.local else np.ones(self.n_local, bool)

    def _moving_or_all(self):
        """The moving particles' mask, or None when every particle moves (in place,
        whole arrays: no gather and scatter of each column a step)."""
        if "fixed" not in self.local:
            return None
        m = self._moving()
        return None if m.all() else m

    def _kick(self, dt):
        m = self._moving_or_all()
        for field, rate in [("v" + a, "a" + a) for a in self.axes] + self.evolved:
            y, x = self.local[field], self.local[rate]
            if m is None:
                y += dt * x
            else:
                y[m] += dt * x[m]

    def _drift(self, dt):
        self._still = False
        loc, d = self.local, self.geo.dimension
        if self.eqs.adaptive:
            grow = 1.0 - dt * loc["drho_dt"] / (float(d) * loc["rho"])
            loc["h"] *= np.where((grow > 0.5) & (grow < 2.0), grow, 1.0)
        m = self._moving_or_all()
        for k, a in enumerate(self.axes):
            x, v = loc[a], loc["v" + a]
            if m is None:
                x += dt * v
            else:
                x[m] += dt * v[m]
            if self.geo.periodic[k]:  # (x - size * 0 is x: only the particles that left move)
                lo, size = self.geo.lower[k], self.geo.size[k]
                if m is None:
                    x -= size * np.floor((x - lo) / size)
                else:
                    x[m] -= size * np.floor((x[m] - lo) / size)

    def _collapse(self):
        """The step collapsed (on every rank alike): stop naming the particle that set it."""
        from mpi4py import MPI

        _, ident = self.comm.allreduce(self._worst(), op=MPI.MIN)  # (a pair: its step, then its id)
        code = _error_code(self.stages, "ERR_TIMESTEP_COLLAPSE")
        self.checks.agree(self.stages.message(code, ident if ident >= 0 else None, self._what()))

    def _worst(self):
        """(this rank's smallest criterion step, its particle's original id)."""
        loc, c = self.local, self.clock
        if not self.n_local:
            return (np.inf, -1)
        vsig = np.fmax(loc["vsig_max"], loc["sound_speed"]) if "vsig_max" in loc else loc["sound_speed"]
        with np.errstate(divide="ignore", invalid="ignore"):
            dt = np.where(vsig > 0, c.courant * loc["h"] / vsig, np.inf)
        dt = np.where(self._moving(), dt, np.inf)
        k = int(np.argmin(dt))
        return (float(dt[k]), int(self.ids[k]))

    def advance(self, t_stop, max_steps=2**62):
        """Steps until t_stop or max_steps, as ``NAME_advance`` (collective)."""
        c, start = self.clock, time.perf_counter()
        if not c.initialised:
            self.evaluate()
            c.initialised = True
        taken = 0
        while c.t < t_stop and taken < max_steps:
            dt = c.dt_fixed if c.dt_fixed > 0 else self._limited_step()
            dt = landed_step(c.t, dt, t_stop, c.dt_min)  # (as the C does)
            if not (dt > c.dt_min) or not np.isfinite(dt):
                self._collapse()
            self._kick(0.5 * dt)
            self._drift(dt)
            self._rebalance()
            # (the last step's time step would be the closing evaluation's to agree)
            self.evaluate(time_step=taken + 1 < max_steps and c.t + dt < t_stop)
            self._kick(0.5 * dt)
            c.t += dt
            c.dt = dt
            c.steps += 1
            taken += 1
        if taken > 0:
            self.evaluate()
        self.timers.add("advance", time.perf_counter() - start)
        self.timers.add("steps", taken)

    def close(self):
        """Frees the halo's graph communicator (collective; MPI has a bounded number)."""
        if self._halo:
            self._halo[1].free()
            self._halo = None

    # -- outputs --------------------------------------------------------------------

    def state(self):
        """On rank 0: every array in the original order, x, v and a as (N, d), the
        totals and t (as ``Integrator.state``); None on the other ranks."""
        with self.timers.timed("communication"):
            parts = self.comm.gather((self.ids, self.local), root=0)
        if self.comm.rank != 0:
            return None
        ids = np.concatenate([p[0] for p in parts])
        where = np.argsort(ids)
        out: dict[str, Any] = {k: np.concatenate([p[1][k] for p in parts])[where] for k in self.names}
        out.update(totals(self.eqs, out, out))
        for stem in ("", "v", "a"):
            out[stem or "x"] = np.stack([out.pop(stem + ax) for ax in self.axes], axis=1)
        out["t"] = self.clock.t
        return out

    def stats(self):
        """On rank 0: the decomposition and each rank's particles and times."""
        t = self.timers.seconds
        steps = max(1.0, t.get("steps", 0.0))
        mine = {"particles": self.n_local, "ghosts": int(self.ghosts), "neighbours": self.neighbours,
                "seconds_per_step": t.get("advance", 0.0) / steps,
                **{f"{k}_seconds_per_step": t.get(k, 0.0) / steps
                   for k in ("compute", "neighbours", "halo", "communication", "packing",
                             "imbalance", "decomposition")},
                "bytes_sent_per_step": self.timers.bytes_sent / steps, "migrated": self.migrated,
                "collectives_per_step": self.timers.calls.get("communication", 0) / steps}
        ranks = self.comm.gather(mine, root=0)
        if self.comm.rank != 0:
            return None
        n = sum(r["particles"] for r in ranks)
        return {"ranks": self.comm.size,
                "decomposition": {"curve": "hilbert", "recuts": self.recuts, "widenings": self.widenings,
                                  "halo_rebuilds": self.rebuilds, "evaluations": self.evaluations,
                                  "migrated": sum(r["migrated"] for r in ranks),
                                  "imbalance_threshold": IMBALANCE_THRESHOLD,
                                  "halo_fraction": sum(r["ghosts"] for r in ranks) / max(1, n),
                                  "per_rank": ranks}}


def _error_code(stages, label: str) -> int:
    return int(getattr(stages.lib, f"{stages.name.upper()}_{label}"))
