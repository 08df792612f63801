"""Individual (block) time steps: particles in power-of-two time bins, as GADGET,
SWIFT and Phantom integrate, over the C's subset evaluation (NAME_evaluate_subset).

Why a Python driver over the C and not printed C: the work of a step is the C's
(the subset evaluation of the active particles); what runs here is bookkeeping
over index arrays, vectorised NumPy, plus one drift of every particle (a few
array operations, as cheap as the C's).  The limiter's neighbour search (grids of
cells, `_Neighbourhoods`) needs no new C.

The scheme.  A *cycle* starts with every particle synchronised and spans DT, the
largest step the criteria allow (and at most 2^max_bins times the smallest, at most
dt_growth times the last cycle's, at most dt_max, landing on the run's end, or on each
output time with forced syncs), cut into 2^(max_bins + SPARE) ticks; it ends early where
every particle is active, or once the hot gas's criterion has grown RENEW times.
Particle i has a step of L_i ticks (a power of two; bin k has L = 2^(max_bins +
SPARE - k)), the largest whose length is within its Courant/force
criterion (the C's NAME_time_step criterion, per particle: C h / v_sig with the C's
largest pair signal speed vsig_max, and the force criterion); the hot gas (v_sig above
hot_fraction of the largest) takes the cycle's smallest criterion.  Each step of a
particle is kick-drift-kick: half a kick with its acceleration at the start, the
drift of *every* particle between consecutive ends of steps (the sync points), and
at its end the active particles alone are evaluated (every particle read as a
neighbour) and kicked the other half.  A particle's step may halve at any of its
ends and double only where the doubled step is aligned (its end is a multiple of
it).  Limiter (Saitoh & Makino 2009): no particle within the kernel reach of an
active one has a step more than 4 times its; a longer one is woken (Durier & Dalla
Vecchia 2012): its step ends at the next tick of the shorter step, and its opening
half-kick is corrected to the shortened length.

What an inactive neighbour contributes: its drifted position, its h moved with its
density rate (the drift does this for every particle, as the C's drift does) and
its density predicted the same way (rho += dt drho_dt), its velocity and evolved
fields as kicked at the start of its step (as the global step's evaluation reads
v half a step kicked).  With one bin (max_bins = 0) every particle is active at
every step, the full NAME_evaluate runs, and the trajectory is the global step's
bit for bit.

Momentum: a pair's forces act on its two particles over different steps, so total
momentum is conserved to round-off only while neighbours share a step (as in
GADGET-2, SWIFT); its change with bins is measured (benchmarks/bench_block_steps.py).
"""

from __future__ import annotations

import numpy as np

from lagrange2c.errors import EvaluationError
from lagrange2c.run.runtime import NO_PARTICLE, Integrator, _axes, landed_step, limited_step

TIMESTEP_COLLAPSE = 9  # NAME_ERR_TIMESTEP_COLLAPSE
LIMITER_RATIO = 4  # a neighbour's step at most this many times an active particle's
# a particle whose signal speed is above this fraction of the largest takes the smallest
# criterion (Sedov 2D n = 64: the shocked gas on its own Courant steps costs 14 % in
# rho_l1; a fraction 0.2: 7 %; 0.1 and 0.05: none.  A fraction of the hottest particle's
# speed depends on the resolution (the centre gets hotter): at n = 32, 0.2 was enough; at
# n = 128, 0.1 is 19 % off at C = 0.4 and 0.05 is not: docs/block_steps.md)
HOT_FRACTION = 0.05
RENEW = 2.0  # a cycle ends once the smallest fresh criterion is this many times the cycle's
SPARE = 1  # ticks a cycle's smallest criterion spans: 2^SPARE
# the default limiter: True, over the pairs themselves (limiter_c.pairs); False, over the
# levels' blocks of cells (a superset of the pairs); run_scene's block_pair_limiter and the
# CLI's --block-pair-limiter override it (the measurements behind the choice: docs/block_steps.md, sessions
# 15-16: with its cost cut in session 16, less CPU than the cells' at 2D n = 128 and 192 and 3D n = 24, the
# same rho_l1 and shock radius to 4 digits and fewer evaluations; in session 15, before the cut, 2D n = 192
# took 6 % more CPU with it)
LIMITER_PAIRS = True
MAX_BINS = 40  # 2^40 ticks: far within int64, and DT / 2^40 still far above round-off


class BlockIntegrator(Integrator):
    """``Integrator`` with individual time steps in ``max_bins + 1`` power-of-two bins.

    ``limiter=False`` turns the neighbour limiter off (only for tests: the negative
    control of a cold particle next to a blast).  ``horizon``: the run's end, on which the
    cycles land; with it (and bins, and NAME_evaluate_outputs) and ``sync_outputs=False`` the
    cycles run through the output times (``advance``); by default every output time is a
    full sync (at equal error that is cheaper in 2D: Sedov n = 192, docs/block_steps.md).
    ``limiter_pairs``: the limiter over the pairs themselves (``_pair_caps``) instead of
    the levels' blocks of cells (None: LIMITER_PAIRS).
    ``evaluations`` counts particle evaluations (active particles summed over the sync
    points); ``unresolved`` counts particles whose criterion was below the smallest bin's step (they took
    that step: the cycle's DT was set at its start)."""

    def __init__(self, compiled, cols, max_bins=8, limiter=True, hot_fraction=HOT_FRACTION,
                 horizon=None, sync_outputs=True, limiter_pairs=None, **kwargs):
        if not 0 <= int(max_bins) <= MAX_BINS:
            raise ValueError(f"max_bins must be in [0, {MAX_BINS}], got {max_bins}")
        if hot_fraction is not None and not 0.0 < float(hot_fraction) <= 1.0:
            raise ValueError(f"hot_fraction must be in (0, 1] or None, got {hot_fraction}")
        super().__init__(compiled, cols, **kwargs)
        self.hot_fraction = None if hot_fraction is None else float(hot_fraction)
        self._hot = None  # (the cycle's signal speed above which a particle is hot, its step)
        self.max_bins, self.limiter = int(max_bins), bool(limiter)
        names = {a.name for a in self.eqs.arrays}
        self.axes = _axes(self.eqs.dimension)
        sim = self.eqs.simulation
        self.evolved = [(f, f"d{f}_dt") for f in ([sim.heat_field] if sim.heat_field else [])]
        if "alpha" in names:
            self.evolved.append(("alpha", "dalpha_dt"))
        self.kicked = [("v" + a, "a" + a) for a in self.axes] + self.evolved
        self.vsig = "vsig_max" if "vsig_max" in names else None
        n = len(self.ids)
        self._moving = self.arrays["fixed"] == 0 if "fixed" in self.arrays else np.ones(n, bool)
        self._all_moving = bool(self._moving.all())
        self._subset = getattr(compiled.lib, f"{self.eqs.name}_evaluate_subset")
        self._full = getattr(compiled.lib, f"{self.eqs.name}_evaluate")
        # the outputs at the end of advance from the per-particle pass alone, where the model
        # has it (NAME_evaluate_outputs; not where an energy needs a pair sum) and bins exist
        # (with one, advance is the global step's, whose outputs are a full evaluation's)
        self._outputs = getattr(compiled.lib, f"{self.eqs.name}_evaluate_outputs", None) if max_bins else None
        # the run's end (run_scene's t_end): with it the cycles land on it alone and run
        # through the output times (SWIFT's snapshots, drifted and predicted) unless
        # sync_outputs (each output time ends a cycle: a full sync, the state of a sync point)
        self.horizon = None if horizon is None else float(horizon)
        self.sync_outputs = bool(sync_outputs)
        self._cyc, self._parked = None, None  # (the cycle in progress; the state saved under a park)
        self.outputs_evaluations = 0  # (full evaluations for the outputs: where _outputs is None)
        self._geometry = _geometry(compiled)
        self.evaluations = 0
        self.sync_points = 0
        self.unresolved = 0
        self.woken = 0
        self.renewed = 0  # (cycles ended early for the hot gas's step: _close_at)
        # the limiter over the pairs themselves (limiter_c.pairs) instead of the levels' blocks
        # of cells (a superset: _near); with the forced syncs at the output times Sedov 3D n = 24
        # 23 % fewer evaluations, 2D n = 128 5 %, n = 24 4 %, rho_l1 the same (session 15); through
        # the outputs 2D n = 24 to t = 0.05 takes 36 % more (one long cycle, session 14)
        self.limiter_pairs = LIMITER_PAIRS if limiter_pairs is None else bool(limiter_pairs)
        self._lowest = np.inf
        self._median_reach = None  # (the pair limiter's cell width, taken at a cycle's opening: _pair_caps)
        self.check_ratio, self.max_ratio = False, 0.0  # (tests: see _measure_ratio)
        self.predict_velocities = True  # (False: the idle read as kicked, for comparison)
        self.bins = np.zeros(n, np.int64)  # the bin of each particle's last step (original order)
        self._last_dt = np.full(n, np.inf)  # its last step's length (original order; inf: none yet)

    def _sort_into_cells(self):
        super()._sort_into_cells()
        if "fixed" in self.arrays:  # (the mask in the new order)
            self._moving = self.arrays["fixed"] == 0
            self._all_moving = bool(self._moving.all())

    # -- the per-particle criterion --------------------------------------------

    def criteria(self, idx=None):
        """Each particle's Courant/force step (those of ``idx``), as NAME_time_step
        computes it per particle: inf for a fixed particle or where neither binds."""
        arr, c = self.arrays, self.clock
        sel = slice(None) if idx is None else idx
        courant = c.courant if c.courant > 0 else 0.3
        force = c.force_factor if c.force_factor > 0 else 0.25
        h = arr["h"][sel]
        vsig = self._signal_speed(sel)
        a2 = arr["a" + self.axes[0]][sel] * arr["a" + self.axes[0]][sel]
        for a in self.axes[1:]:
            a2 = a2 + arr["a" + a][sel] * arr["a" + a][sel]
        with np.errstate(divide="ignore", invalid="ignore"):
            dt = np.where(vsig > 0.0, courant * h / vsig, np.inf)
            dt = np.where(a2 > 0.0, np.fmin(dt, force * np.sqrt(h / np.sqrt(a2))), dt)
        dt = np.where(self._moving[sel], dt, np.inf)
        if self._hot is not None:
            cut, lo = self._hot
            dt = np.where(vsig > cut, np.fmin(dt, lo), dt)
        return dt

    def _signal_speed(self, sel=slice(None)):
        """The C's largest pair signal speed max_j c_i + c_j - beta min(0, v_ij . r_ij / r)
        (vsig_max, where the model has dissipation), at least the sound speed."""
        arr = self.arrays
        return np.fmax(arr[self.vsig][sel], arr["sound_speed"][sel]) if self.vsig else arr["sound_speed"][sel]

    def _cycle_step(self):
        """(DT of the next cycle, as the C's limited step with one bin, the particle
        that set its smallest criterion, each particle's criterion)."""
        c = self.clock
        self._hot = None
        dt = self.criteria()
        worst = int(np.argmin(dt)) if len(dt) else 0
        lo = float(dt[worst]) if len(dt) else np.inf
        if self.hot_fraction is not None and np.isfinite(lo):
            # the hot gas (signal speed above hot_fraction of the largest) at the smallest
            # criterion, the cold gas on its own bins: the time error of the scheme is first
            # order in the shocked gas (the energy error halves with the step), where the
            # global step runs it at the hottest particle's step
            vsig = self._signal_speed()
            self._hot = (self.hot_fraction * float(np.max(vsig[self._moving], initial=0.0)), lo)
            dt = np.where(vsig > self._hot[0], np.fmin(dt, lo), dt)  # (what criteria() now gives)
        hi = float(np.max(np.where(np.isfinite(dt), dt, -np.inf), initial=-np.inf))
        # the smallest criterion times a power of two: it is then the smallest bin's step
        # exactly, and criteria within a factor of 2 share bin 0 (as one global step)
        spread = np.floor(np.log2(hi / lo)) if np.isfinite(lo) and hi > lo else 0.0
        big = lo * 2.0 ** min(self.max_bins, int(spread))
        return limited_step(c, big), worst, dt

    def _ticks_within(self, dt, tick, top):
        """The largest power-of-two number of ticks (at most ``top``, a power of two)
        whose length is within each criterion ``dt``; 1 where even one tick is not."""
        with np.errstate(divide="ignore", over="ignore"):
            # (1 + 1e-12: the smallest criterion is a power of two ticks, up to round-off)
            ratio = np.where(np.isfinite(dt), dt / tick * (1.0 + 1e-12), float(top))
        self.unresolved += int(np.count_nonzero(ratio < 1.0))
        k = np.floor(np.log2(np.clip(ratio, 1.0, float(top)))).astype(np.int64)
        return np.left_shift(np.int64(1), k)

    # -- kicks, drift, evaluation -------------------------------------------------

    def _drift(self, dt, predict):
        """x += dt v of every moving particle (into the box on a periodic axis); with
        adaptive h, h of every particle moved with its density rate as the C's drift
        moves it, and (``predict``: inactive particles exist) rho predicted too."""
        arr = self.arrays
        if self.eqs.adaptive:
            grow = 1.0 - dt * arr["drho_dt"] / (float(len(self.axes)) * arr["rho"])
            # (h * 1.0 is h: the factor 1 where the growth is out of bounds, not a multiply under
            # a mask of nearly every particle, ~4 times a plain one)
            np.multiply(arr["h"], np.where((grow > 0.5) & (grow < 2.0), grow, 1.0), out=arr["h"])
            if predict:
                arr["rho"] += dt * arr["drho_dt"]
        m = self._moving
        all_moving = bool(m.all())
        g = self._geometry
        for k, a in enumerate(self.axes):
            x = arr[a]
            if all_moving:
                x += dt * arr["v" + a]
                if g.periodic[k] and not _inside(x, g.lower[k], g.size[k]):
                    x -= g.size[k] * np.floor((x - g.lower[k]) / g.size[k])
            else:
                x[m] += dt * arr["v" + a][m]
                if g.periodic[k]:
                    x[m] -= g.size[k] * np.floor((x[m] - g.lower[k]) / g.size[k])

    def _evaluate(self, active):
        bad = self.ffi.new("size_t *", NO_PARTICLE)
        if len(active) == len(self.ids):
            code = self._full(self.p, self.opt, bad)
        else:
            act = np.ascontiguousarray(active, dtype=np.uintp)
            code = self._subset(self.p, self.ffi.NULL, self.ffi.from_buffer("size_t[]", act), len(act),
                                self.opt, bad)
        self.evaluations += len(active)
        self._raise(code, bad)

    def _evaluate_predicted(self, active, idle, s, start, end, tick):
        """The active particles' evaluation with the idle ones' velocities and evolved
        fields predicted to tick s (GADGET's VelPred): each holds its value kicked to
        the middle of its step, here moved by its rate to s, and restored after.  (Whole
        arrays under a mask of the idle: contiguous, where gathers and scatters by index
        over most of the particles cost more; the same arithmetic per particle.)"""
        # (the others: the active and the fixed particles, a few; an add and a copy under a
        # mask of most of the particles cost more than plain ones and a few by index: 0.39 ->
        # 0.29 ms a call, Sedov 2D n = 192's calls replayed)
        others = active if self._all_moving else np.flatnonzero(~(idle & self._moving))
        saved = [self.arrays[f].copy() for f, _ in self.kicked]
        # (s - (start + end) / 2 ticks, a half-integer, exact either way: in integers first, one
        # cast, not three float temporaries)
        shift = (2 * s - start - end) * (0.5 * tick)
        for f, rate in self.kicked:
            moved = shift * self.arrays[rate]
            moved[others] = -0.0  # (x + -0.0 is x for every x, -0.0 and NaN included: the others unchanged)
            self.arrays[f] += moved
        try:
            self._evaluate(active)
        finally:
            for (f, _), value in zip(self.kicked, saved, strict=True):
                # the predicted values put back, what the evaluation left at the others kept
                # (as a copy under the mask would)
                kept = self.arrays[f][others]
                np.copyto(self.arrays[f], value)
                self.arrays[f][others] = kept

    def _predict(self, mask, shift):
        """The velocities and evolved fields of the particles of ``mask`` moved by their
        rates over ``shift`` (per particle), in place."""
        for f, rate in self.kicked:
            np.add(self.arrays[f], shift * self.arrays[rate], out=self.arrays[f], where=mask)

    def _raise(self, code, bad):
        if code and bad[0] < len(self.ids):
            bad[0] = int(self.ids[bad[0]])
        self.compiled.raise_for(code, bad, f"{self.eqs.name} block steps failed at t = "
                                           f"{self.clock.t:.6g}, step {self.clock.steps}")

    # -- the cycle ----------------------------------------------------------------

    def advance(self, t_stop, max_steps=2**62):
        """Cycles until t_stop or max_steps sync points; as Integrator.advance, the
        outputs at the end are those at the final x and v (``_evaluate_outputs``).

        Through the outputs (``through``: a horizon, no ``sync_outputs``, bins and
        ``NAME_evaluate_outputs``), the cycles land on the horizon alone and t_stop may
        fall inside one: the state returned is the one drifted and predicted to t_stop
        (``_park``), and the next call goes on from the sync point before it, as if
        it had not stopped (bit for bit)."""
        self._unpark()
        if not self.through and self._cyc is None:
            self._sort_check()
        c = self.clock
        if not c.initialised:
            self._evaluate(np.arange(len(self.ids)))
            c.initialised = 1
        # a through run's cycles land on the horizon, a forced-sync run's on t_stop
        target = max(t_stop, self.horizon) if self.through else t_stop
        taken, inside = 0, False
        while c.t < t_stop and taken < max_steps:
            if self._cyc is None:
                if self.through:  # (at cycle starts alone: not where a call happens to begin)
                    self._sort_check()
                self._cyc = self._open(target)
            taken += self._sync_points(t_stop)
            inside = self._cyc is not None
            if inside:  # (t_stop is before its next sync point)
                break
        if self.through:
            self._park(t_stop if inside else c.t)
        elif taken > 0:
            self._evaluate_outputs()

    @property
    def through(self):
        """Whether the cycles run through the output times (to the horizon alone)."""
        return self.horizon is not None and not self.sync_outputs and self._outputs is not None

    def _sort_check(self):
        """The particles into cell order every sort_interval sync points (as Integrator)."""
        if self.keep_cell_order and (self._sorted_at is None
                                     or self.clock.steps - self._sorted_at >= self.sort_interval):
            self._sort_into_cells()
            self._sorted_at = self.clock.steps

    def _park(self, t):
        """The state at t (inside the open cycle, at or after its last sync point; or
        the end of the last cycle) for the caller, without touching the integration:
        every array saved, then every particle drifted to t (h and rho moved with the
        density rate, as an inactive neighbour's are at a sync point), its velocity and
        evolved fields predicted to t (the values kicked to the middle of its step moved
        by their rates, as an idle neighbour's are), and the energies, pressures, u and
        sound speeds from the per-particle pass on that state (NAME_evaluate_outputs).
        ``_unpark`` puts every array back: the next sync point sees what it would have."""
        c = self.clock
        self._parked = ({k: v.copy() for k, v in self.arrays.items()}, c.t)
        cyc = self._cyc
        if cyc is not None:  # (at a cycle's end every value is its end's: nothing to predict)
            if t > c.t:
                self._drift(t - c.t, predict=True)
            # each value was kicked to the middle of its particle's step: moved to t
            self._predict(self._moving, (t - cyc.t0) - cyc.tick * (0.5 * (cyc.start + cyc.end)))
        self._evaluate_outputs()
        c.t = t

    def _unpark(self):
        if self._parked is None:
            return
        saved, t = self._parked
        for k, value in saved.items():
            np.copyto(self.arrays[k], value)
        self.clock.t, self._parked = t, None

    def _evaluate_outputs(self):
        """The outputs at the final x and v.  A cycle ends with every particle evaluated
        at the final x (its last sync point), so the per-particle pass alone from rho, h
        and the final v and fields gives the energies, pressures and sound speeds of a
        full evaluation there bit for bit (NAME_evaluate_outputs; tested), with no pair
        sums; the accelerations and rates stay the sync point's, those the next opening
        kick takes (a full evaluation's would be at the final v, not the kicked one's).
        Without that entry point: a full evaluation, as the global step's C does."""
        if self._outputs is None:
            self._evaluate(np.arange(len(self.ids)))
            self.evaluations -= len(self.ids)  # (the outputs' evaluation: not a step's)
            self.outputs_evaluations += 1
            return
        bad = self.ffi.new("size_t *", NO_PARTICLE)
        self._raise(self._outputs(self.p, self.opt, bad), bad)

    def _open(self, target):
        """A new cycle from the synchronised state, landing on ``target``: its DT and
        ticks, each particle's first step (limited), the opening half-kicks."""
        c, n = self.clock, len(self.ids)
        if c.dt_fixed > 0:
            big, worst, dt = c.dt_fixed, 0, None
        else:
            big, worst, dt = self._cycle_step()
        span = landed_step(c.t, big, target, c.dt_min)  # (land on the target, as the C does)
        # the ticks: 2^max_bins of them span DT; a cycle cut short to land on the target
        # keeps (about) that tick and ends after as many, then no power of two: a particle
        # whose criterion allows the whole cycle takes it in one step, the others steps of
        # powers of two that end on their bins' grid and, shortened, at the cycle's end
        # (with bins, SPARE bins of ticks below the smallest criterion's: a criterion that
        # falls within the cycle, as the blast's does as it starts, halves its step instead
        # of going unresolved; the cold gas keeps its 2^max_bins times the smallest)
        top = 1 if dt is None else 2 ** (self.max_bins + (SPARE if self.max_bins else 0))
        if span < big:
            top = max(1, min(top, int(np.ceil(span / (big / top)))))
        tick = span / top
        self._top = top
        if not (tick > c.dt_min) or not np.isfinite(tick):
            bad = self.ffi.new("size_t *", int(self.ids[worst]) if n else NO_PARTICLE)
            self.compiled.raise_for(TIMESTEP_COLLAPSE, bad, f"{self.eqs.name} block steps failed at "
                                                            f"t = {c.t:.6g}, step {c.steps}")
        everyone = np.arange(n)
        self._median_reach = None  # (the pair limiter's grid: from this cycle's h)
        length = self._ticks_within(dt, tick, _pow2_floor(top)) if dt is not None else np.ones(n, np.int64)
        if top & (top - 1) and dt is not None:
            length = np.where(dt / tick * (1.0 + 1e-12) >= top, top, length)
        # across cycles a step at most doubles (dt_growth per particle, as within one)
        last = self._last_length(tick)
        length = np.minimum(length, np.maximum(2 * last, 1))
        if self.limiter and len(np.unique(length)) > 1:
            length = self._limited(everyone, length, length)[0]
        self._kick_lengths(everyone, 0.5 * tick * length)
        # (its end: the target where it landed on it, so that a call to exactly the target
        # takes the last sync point whatever the round-off of t0 + span)
        return _Cycle(c.t, span, big, tick, top, np.zeros(n, np.int64), length.copy(),
                      target if span == target - c.t else c.t + span)

    def _sync_points(self, t_stop):
        """The open cycle's sync points up to t_stop (all, to its end, where t_stop is
        at or past it: then the cycle is closed); the number taken."""
        c, cyc, n = self.clock, self._cyc, len(self.ids)
        start, end, tick, top = cyc.start, cyc.end, cyc.tick, cyc.top
        steps, closed = 0, False
        while cyc.s < top:
            s_next = int(end.min())
            if t_stop < cyc.t_end and not (s_next < top and cyc.t0 + s_next * tick <= t_stop):
                break  # (t_stop falls before the next sync point: the caller parks there)
            # rho predicted only where some particle stays inactive (else all are solved)
            self._drift((s_next - cyc.s) * tick, predict=bool((end != s_next).any()))
            s = cyc.s = s_next
            active = np.flatnonzero(end == s)
            if self.predict_velocities and len(active) < n:
                self._evaluate_predicted(active, end != s, s, start, end, tick)
            else:
                self._evaluate(active)
            self._kick_lengths(active, 0.5 * tick * (end[active] - start[active]))
            # (a through run's last cycle ends on the horizon exactly: t0 + span may round
            # off below it, which would leave a sliver of a cycle to collapse)
            c.t = cyc.t0 + s * tick if s < top else (cyc.t_end if self.through else cyc.t0 + cyc.span)
            steps += 1
            c.steps += 1
            self.sync_points += 1
            if s >= top or len(active) == n:
                closed = True
                break
            new = self._next_lengths(active, s, end[active] - start[active], tick)
            start[active], end[active] = s, s + new
            if self.limiter:
                self._wake(active, new, start, end, s, tick)
            if self._renewing(tick):
                self._close_at(int(end.min()), active, start, end, tick)
            if self.check_ratio:
                self._measure_ratio(active, s, end)
            self._kick_lengths(active, 0.5 * tick * (end[active] - start[active]))
        if closed:
            early = cyc.s < top
            if early:  # (every particle active before the end: the cycle ends here, re-planned)
                c.t = cyc.t0 + cyc.s * tick
            c.dt = cyc.s * tick if early else cyc.span
            if early or cyc.span == cyc.big:  # (one cut short to land on its target limits no later step)
                self._record(start, end, tick)
            self._cyc = None
        return steps

    def _renewing(self, tick):
        """Whether the cycle ends at the next sync point, re-planned: where the smallest
        fresh criterion (the active particles') has grown RENEW times the hot gas's step
        (in a long cycle the hot gas would keep its start's step: Sedov 2D n = 64, twice
        the evaluations), or fallen below one tick (the smallest step no longer
        resolves it: the next cycle's ticks are finer)."""
        lowest = self._lowest
        # (through the outputs only: with forced syncs every output time re-plans, and the
        # early end there costs Sedov 2D n = 128 its equal error at C = 0.5, rho_l1 +7 %)
        return lowest < tick or (self.through and self._hot is not None and lowest >= RENEW * self._hot[1])

    def _close_at(self, s_close, active, start, end, tick):
        """Every step cut to end at tick ``s_close`` (the next sync point): there every
        particle is active and the cycle ends, re-planned.  The idle particles' opening
        half-kicks corrected to the shortened steps (the active ones' are still to come)."""
        cut = np.flatnonzero(end > s_close)
        idle = cut[~np.isin(cut, active)]
        self._kick_lengths(idle, 0.5 * tick * (s_close - end[idle]))
        end[cut] = s_close
        self.renewed += 1

    def _kick_lengths(self, idx, dt):
        idx = np.asarray(idx)
        moving = self._moving[idx]
        idx, dt = idx[moving], dt[moving]
        for f, rate in self.kicked:
            self.arrays[f][idx] += dt * self.arrays[rate][idx]

    def _next_lengths(self, active, s, current, tick):
        """The next step of the active particles at tick s (0 < s < the cycle's ticks):
        within their criterion, at most double the current one, aligned (s a multiple
        of it, so that it ends on the grid of its bin) and not past the cycle's end."""
        hot, self._hot = self._hot, None  # (their own criteria first: the smallest of them)
        dt = self.criteria(active)
        self._hot = hot
        self._lowest = float(np.min(dt, initial=np.inf))
        if hot is not None:
            dt = np.where(self._signal_speed(active) > hot[0], np.fmin(dt, hot[1]), dt)
        want = self._ticks_within(dt, tick, _pow2_floor(self._top - s))
        # (a woken particle's step is no power of two: its largest power of two within)
        doubled = 2 * np.left_shift(np.int64(1), np.floor(np.log2(current)).astype(np.int64))
        return np.minimum(np.minimum(want, doubled), s & -s)  # s & -s: the longest step aligned at s

    def _limited(self, active, new, bound=None):
        """The active particles' new steps ``new`` capped so that none is over
        LIMITER_RATIO times an active neighbour's (repeated until none changes: a cap
        shortens a step that caps others), and each particle's cap from the active
        ones.  Neighbours are found on grids of cells (``_Neighbourhoods``): a superset
        of the pairs within the larger kernel reach of the two, so the bound holds for
        every pair, in O(N) array operations (a k-d tree's pair lists cost more than the
        subset evaluation itself).  The rounds and block minima run in C (limiter_c:
        the same caps as ``_limited_numpy``, tested, in ~1/6 of its time)."""
        if self.limiter_pairs:
            return self._pair_caps(active, new, bound)
        return self._near().caps(active, new, LIMITER_RATIO, MAX_BINS + 1)

    def _pair_caps(self, active, new, bound=None):
        """``_limited`` over the pairs themselves (limiter_c.pairs): an active particle and
        every particle within the larger kernel reach of the two, as Saitoh & Makino's
        neighbours, where the levels' blocks of cells hold a superset up to several times
        their volume in 3D (Sedov 3D n = 24: 25 % fewer evaluations, rho_l1 the same to
        1e-5).  One grid, cells the median reach wide (no more than ~4N of them).  ``bound``
        (each particle's step, or the ticks to its step's end: ``_wake``): where no cap can
        bind, the cap is left BIG (None: every cap the definition's)."""
        from lagrange2c.simulate import limiter_c

        g, x, h = self._geometry, [self.arrays[a] for a in self.axes], self.arrays["h"]
        reach = g.support * h
        n = len(reach)
        extent = g.extent(x)  # (as unit's, without the unit coordinates: only the cell width needs it)
        floor_width = float(np.prod(np.maximum(extent, 1e-300)) / (4.0 * n + 16.0)) ** (1.0 / len(x))
        if self._median_reach is None:
            # (once a cycle, at its opening call: the grid is the search's alone, the caps
            # that bind are the definition's on any grid, and np.median each call was 0.44 s
            # of a Sedov 2D n = 192 run's 1.7 s in the limiter; h moves little within a cycle)
            self._median_reach = float(np.median(reach))
        width = max(self._median_reach, floor_width)
        if bound is None:
            bound = np.full(n, _Grid.BIG, np.int64)
        return limiter_c.pairs(x, g.lower, g.size, g.periodic, reach, width, active, new, LIMITER_RATIO,
                               MAX_BINS + 1, bound)

    def _near(self):
        x = [self.arrays[a] for a in self.axes]
        return _Neighbourhoods(self._geometry, x, self._geometry.support * self.arrays["h"])

    def _limited_numpy(self, active, new):
        """``_limited`` in NumPy (the reference its C is tested against)."""
        near = self._near()
        cap = near.block_min(active, LIMITER_RATIO * new)
        for _ in range(MAX_BINS + 1):
            capped = np.minimum(new, cap[active])
            changed = np.flatnonzero(capped != new)
            if len(changed) == 0:
                break
            new = capped
            # a cap only lowers a step: the least over every source of the new steps is the
            # old least and the changed sources' new steps (the others' are as they were)
            cap = np.minimum(cap, near.block_min(active[changed], LIMITER_RATIO * new[changed]))
        return new, cap

    def _wake(self, active, new, start, end, s, tick):
        """Limit the active particles' new steps (``_limited``); an inactive neighbour
        due later than LIMITER_RATIO times an active particle's step is woken: its step
        ends at the next tick of that capped step, its opening half-kick corrected."""
        new, cap = self._limited(active, new, end - s)
        end[active] = s + new
        # (what binds is when j is next evaluated: its step's end, not its length)
        idle = np.flatnonzero(end - s > cap)
        if len(idle):
            step = cap[idle]
            new_end = np.minimum((s // step + 1) * step, end[idle])  # the next tick of it after s
            # its opening half-kick was for the old length: correct it to the new one
            self._kick_lengths(idle, 0.5 * tick * (new_end - end[idle]))
            end[idle] = new_end
            self.woken += len(idle)

    def _measure_ratio(self, active, s, end):
        """max_ratio: the largest time to a neighbour's next evaluation over the step
        of the active particle (after the limiter, if on), at every sync point so far."""
        i, j = self._pairs(active)
        if len(i):
            self.max_ratio = max(self.max_ratio, float(np.max((end[j] - s) / (end[active][i] - s))))

    def _pairs(self, idx):
        """(i, j): positions into idx, and particles j within the kernel reach of idx[i]."""
        x = np.stack([self.arrays[a] for a in self.axes], axis=1)
        return self._geometry.pairs(x, self.arrays["h"], np.asarray(idx))

    def _last_length(self, tick):
        """Each particle's last step in ticks of this cycle (inf before the first)."""
        last = self._last_dt[self.ids]
        with np.errstate(over="ignore", invalid="ignore"):  # (1 + 1e-12: as in _ticks_within)
            ratio = np.where(np.isfinite(last), last / tick * (1.0 + 1e-12), 2.0 ** MAX_BINS)
        return np.left_shift(np.int64(1), np.floor(np.log2(np.clip(ratio, 1.0, 2.0 ** MAX_BINS)))
                             .astype(np.int64))

    def _record(self, start, end, tick):
        self._last_dt[self.ids] = (end - start) * tick
        length = np.maximum(end - start, 1)
        spare = SPARE if self.max_bins else 0  # (bin max_bins: 2^SPARE ticks; the spare below it)
        self.bins[self.ids] = self.max_bins + spare - np.floor(np.log2(length)).astype(np.int64)

    def stats(self):
        """What the block steps did: particle evaluations, sync points, woken
        particles, and steps that the cycle's smallest bin could not resolve."""
        return {"particle_evaluations": int(self.evaluations), "sync_points": int(self.sync_points),
                "woken": int(self.woken), "unresolved": int(self.unresolved), "renewed": int(self.renewed),
                "outputs": "synced" if not self.through else "predicted",
                "max_bins": self.max_bins, "limiter": self.limiter, "limiter_pairs": self.limiter_pairs,
                "hot_fraction": self.hot_fraction}


class _Cycle:
    """A cycle in progress: its start t0, length ``span`` (``big``: the DT it was planned
    with; less where it landed on its target), tick and ticks ``top``, each particle's
    current step [start, end) in ticks, the last sync point ``s`` and the end's time."""

    __slots__ = ("t0", "span", "big", "tick", "top", "start", "end", "t_end", "s")

    def __init__(self, t0, span, big, tick, top, start, end, t_end):
        self.t0, self.span, self.big, self.tick, self.top = t0, span, big, tick, top
        self.start, self.end, self.t_end, self.s = start, end, t_end, 0


class _Grid:
    """Particles in cells at least ``width`` wide (periodic axes wrap): ``coords``, each
    particle's cell along each axis; ``shape``, the cells along each."""

    BIG = np.iinfo(np.int64).max
    BIG32 = np.iinfo(np.int32).max

    def __init__(self, coords, shape, periodic):
        self.coords, self.shape, self.periodic = coords, shape, periodic

    def block_min(self, idx, values, radius=1, at=None):
        """For every particle (those of ``at``, if given), the least of ``values`` (one per
        particle of idx) over the particles of idx in the (2 radius + 1)^d block of cells
        around its own (BIG where none).

        Computed on the box of cells the sources' blocks cover, not the whole grid: at a
        sync point the active particles of a level are often a few cells (the grid of the
        smallest reach holds one particle in a blast), and the window over every cell of
        every grid was most of the limiter's time.  The box along an axis is the sources'
        span widened by ``radius`` each way; a periodic axis it would wrap onto itself is
        taken whole.  Along a periodic axis a box narrower than the axis holds every cell
        within ``radius`` of a source, and two of its cells are as far apart across it as
        around the axis, or more than ``radius`` both ways: the minimum is the same."""
        if len(idx) == 0:
            return np.full(len(self.coords[0]) if at is None else len(at), self.BIG, np.int64)
        r = int(radius)
        lows, sizes, whole = [], [], []
        for axis, cells in enumerate(self.shape):
            c = self.coords[axis][idx]
            lo, hi = int(c.min()) - r, int(c.max()) + r
            if self.periodic[axis] and hi - lo + 1 >= cells:
                lo, hi = 0, cells - 1
            elif not self.periodic[axis]:
                lo, hi = max(lo, 0), min(hi, cells - 1)
            lows.append(lo)
            sizes.append(hi - lo + 1)
            whole.append(bool(self.periodic[axis]) and hi - lo + 1 == cells)
        # (values within int32, as the ticks of 8 bins are: the window in half the bytes)
        small = int(values.max()) < self.BIG32
        kind = np.int32 if small else np.int64
        box = np.full(int(np.prod(sizes)), self.BIG32 if small else self.BIG, kind)
        flat = 0
        for axis in range(len(self.shape)):
            flat = flat * sizes[axis] + self._along(axis, idx, lows[axis], sizes[axis])
        np.minimum.at(box, flat, values.astype(kind, copy=False))  # (one dtype: ufunc.at's fast path)
        box = _window(box.reshape(sizes), r, whole)
        # the box padded by one cell of BIG each way: a receiver outside it reads a pad cell
        padded = np.full([k + 2 for k in sizes], self.BIG, np.int64)
        padded[tuple(slice(1, -1) for _ in sizes)] = box
        if small:
            padded[padded == self.BIG32] = self.BIG
        flat = 0
        for axis in range(len(self.shape)):
            k = self._along(axis, at, lows[axis] - 1, sizes[axis] + 2, wraps=not whole[axis])
            np.maximum(k, 0, out=k)  # (two ufuncs in place: np.clip's checks cost more)
            flat = flat * (sizes[axis] + 2) + np.minimum(k, sizes[axis] + 1, out=k)
        return padded.reshape(-1)[flat]

    def _along(self, axis, idx, lo, size, wraps=True):
        """The cells of particles idx (None: all) along an axis counted from ``lo`` (a
        periodic one: the box's, within [0, cells) where the box wraps around the axis;
        ``wraps=False``: a box the whole axis wide, padded, that does not)."""
        c = self.coords[axis] if idx is None else self.coords[axis][idx]
        cells = self.shape[axis]
        k = c - lo
        if wraps and self.periodic[axis] and (lo < 0 or lo + size > cells):
            k = np.mod(k, cells, out=k)
        return k


def _window(out, r, whole):
    """The least over the (2 r + 1)^d block of each cell of ``out``: along a ``whole``
    periodic axis the block wraps, along the others it ends at the box's edge (which
    is at least r from every source, or the grid's edge)."""
    for axis, wraps in enumerate(whole):
        count = out.shape[axis]
        if count == 1:
            continue
        if wraps and 2 * r + 1 >= count:  # (the block spans the axis)
            out = np.broadcast_to(out.min(axis=axis, keepdims=True), out.shape)
            continue
        core = [slice(None)] * out.ndim

        def at(lo, hi, core=core, axis=axis):
            core[axis] = slice(lo, hi)
            return tuple(core)

        if not wraps:  # (in place: each cell against its neighbours k cells either way)
            acc = out.copy()
            for k in range(1, min(r, count - 1) + 1):
                up, down = at(k, count), at(0, count - k)
                np.minimum(acc[up], out[down], out=acc[up])
                np.minimum(acc[down], out[up], out=acc[down])
            out = acc
            continue
        # wrapped: 2 r + 1 slices of the axis padded by r cells each side from its other end
        shape = list(out.shape)
        shape[axis] = count + 2 * r
        wide = np.empty(shape, out.dtype)
        wide[at(r, r + count)] = out
        wide[at(0, r)] = out[at(count - r, count)]
        wide[at(r + count, count + 2 * r)] = out[at(0, r)]
        acc = wide[at(0, count)].copy()
        for k in range(1, 2 * r + 1):
            np.minimum(acc, wide[at(k, k + count)], out=acc)
        out = acc
    return out


def _inside(x, lower, size):
    """Whether every x is in [lower, lower + size) as the drift's wrap computes it (floor
    of (x - lower) / size is 0 for all; it is monotonic in x, so the two ends decide):
    then the wrap subtracts nothing and is skipped."""
    return len(x) == 0 or (np.floor((float(x.min()) - lower) / size) == 0.0
                           and np.floor((float(x.max()) - lower) / size) == 0.0)


def _pow2_floor(k: int) -> int:
    """The largest power of two not above the positive integer k."""
    return 1 << (int(k).bit_length() - 1)


class _Neighbourhoods:
    """Every pair within the larger kernel reach of its two particles, as adjacent
    cells of one of a few grids.  A particle's level: the grid whose cells are at
    least its reach wide (widths doubling from the smallest reach); a pair whose
    larger level is L lies in adjacent cells of grid L, where the particles of level
    L meet every particle of level at most L.  Why not one grid one largest reach
    wide: in a blast the hot centre's h is ~5 times the shell's, and cells that wide
    put most of the box beside an active particle, which the limiter then keeps
    within 4 times the smallest step."""

    SPLIT = 3  # cells 1/3 of the level's reach, blocks 3 cells each way: within 4/3 of it

    def __init__(self, geometry, x, reach):
        """``x``: (N, d), or one array per axis."""
        d, n = len(_columns(x)), len(reach)
        low = float(reach.min()) if n else 1.0
        level = np.ceil(np.log2(np.maximum(reach / low, 1.0)) - 1e-9)
        self.level = np.maximum(level, 0).astype(np.int64)
        # (no grid of more cells than ~4N: wider cells still hold every pair)
        self._geometry, self._unit = geometry, geometry.unit(x)
        floor_width = float(np.prod(np.maximum(self._unit[1], 1e-300)) / (4.0 * n + 16.0)) ** (1.0 / d)
        self.n = n
        counts = np.bincount(self.level) if n else np.zeros(0, np.int64)
        self._levels = np.flatnonzero(counts)
        # each particle's grid, counted from 0 (the C's, limiter_c.caps), and its level's largest reach
        self.grid_of = np.searchsorted(self._levels, self.level)
        top = np.full(len(self._levels), -np.inf)
        np.maximum.at(top, self.grid_of, reach)
        self.widths, self.shapes = [], []  # (each grid's cell width; its cells, scales and radius)
        for reach_top in top:
            width = max(float(reach_top) / self.SPLIT, floor_width)
            radius = max(int(np.ceil(float(reach_top) / width - 1e-12)), 1)
            self.widths.append(width)
            self.shapes.append((*geometry.grid_shape(width, self._unit[1]), radius))
        self._grids = None

    @property
    def grids(self):
        """(level, its _Grid of every particle's cells, radius) of each level: NumPy's,
        made on first use (the C's caps compute the cells themselves)."""
        if self._grids is None:
            self._grids = [(int(lev), self._geometry.grid(None, width, self._unit), shape[2])
                           for lev, width, shape in zip(self._levels, self.widths, self.shapes, strict=True)]
            # the particles by level (a stable sort): those of a level and those below it
            order = np.argsort(self.level, kind="stable")
            ends = np.cumsum(np.bincount(self.grid_of))
            self._here, self._lower = {}, {}
            for lev, lo, hi in zip(self._levels, ends - np.bincount(self.grid_of), ends, strict=True):
                self._here[int(lev)], self._lower[int(lev)] = order[lo:hi], order[:lo]
        return self._grids

    def caps(self, active, steps, ratio, rounds):
        """``BlockIntegrator._limited``'s fixed point in C (limiter_c.caps): the same
        block minima as ``block_min`` on the same grids, so the same caps."""
        from lagrange2c.simulate import limiter_c

        return limiter_c.caps(self._unit[0], self._geometry.periodic, self.grid_of, self.shapes, active,
                              steps, ratio, rounds)

    def block_min(self, idx, values):
        """For every particle, the least of ``values`` (one per particle of idx) over the
        particles of idx it may pair with (BIG where none)."""
        if len(self.grids) == 1:
            _, grid, radius = self.grids[0]
            return grid.block_min(idx, values, radius)
        out = np.full(self.n, _Grid.BIG, np.int64)
        at = self.level[idx]
        for lev, grid, radius in self.grids:
            below = at <= lev
            if not below.any():
                continue
            # a particle of this level meets every active particle up to it; one below it,
            # the active of this level (each level's particles, its own grid's box)
            here = self._here[lev]
            out[here] = np.minimum(out[here], grid.block_min(idx[below], values[below], radius, at=here))
            top, lower = at == lev, self._lower[lev]
            if len(lower) and top.any():
                out[lower] = np.minimum(out[lower], grid.block_min(idx[top], values[top], radius, at=lower))
        return out


class _Geometry:
    """The box as the C reports it (NAME_box), and the kernel's reach per h."""

    def __init__(self, lower, size, periodic, support):
        self.lower, self.size = np.array(lower), np.array(size)
        self.periodic, self.support = np.array(periodic, bool), float(support)

    def grid(self, x, width, unit=None):
        """The particles in cells at least ``width`` wide (a periodic axis: a whole
        number of them across the box); ``unit``: ``self.unit(x)``, if already made."""
        t, extent = self.unit(x) if unit is None else unit
        counts, scales = self.grid_shape(width, extent)
        # (int32 where every flat index of the grid, padded, fits: half the bytes to move)
        kind = np.int32 if float(np.prod([c + 2.0 for c in counts])) < 2.0**31 else np.int64
        coords = []
        for a, count in enumerate(counts):
            # (t >= 0: the cast is the floor; t * scale <= count, within int32 where chosen)
            k = (t[a] * scales[a]).astype(kind)
            np.minimum(k, count - 1, out=k)
            coords.append(k)
        shape = counts
        return _Grid(coords, tuple(shape), tuple(bool(p) for p in self.periodic))

    def grid_shape(self, width, extent):
        """(the cells along each axis, the scale of a unit coordinate to its cell) of a
        grid of cells at least ``width`` wide over ``extent``."""
        counts, scales = [], []
        for a in range(len(extent)):
            if self.periodic[a]:
                counts.append(max(1, int(extent[a] // width)))
                scales.append(float(counts[-1]))  # (cells of size / count: at least width)
            else:
                counts.append(max(1, int(extent[a] // width) + 1))
                scales.append(extent[a] / width if extent[a] > 0 else 0.0)
        return counts, scales

    def unit(self, x):
        """Each axis's coordinates as fractions of its extent, in [0, 1] (a periodic
        axis: of the box, wrapped into it; an open one: of the particles' span), and
        the extents.  ``x``: (N, d), or one array per axis (no copy into one)."""
        t, extent = [], []
        for a, col in enumerate(_columns(x)):
            if self.periodic[a]:
                size = float(self.size[a])
                y = col - self.lower[a]
                if len(y) and not (float(y.min()) >= 0.0 and float(y.max()) < size):
                    y = np.mod(y, size)  # (the drift keeps them in the box: mod is then y)
                t.append(y / size)
                extent.append(size)
            else:
                low = float(col.min()) if len(col) else 0.0
                span = float(col.max()) - low if len(col) else 0.0
                t.append((col - low) / span if span > 0 else np.zeros(len(col)))
                extent.append(span)
        return t, extent

    def extent(self, x):
        """``unit(x)``'s extents alone (a periodic axis: the box's size; an open one: the
        particles' span), without the unit coordinates."""
        out = []
        for a, col in enumerate(_columns(x)):
            if self.periodic[a]:
                out.append(float(self.size[a]))
            else:
                out.append(float(col.max()) - float(col.min()) if len(col) else 0.0)
        return out

    def pairs(self, x, h, idx):
        """(i, j): j within support * h of particle idx[i] (periodic images included)."""
        from scipy.spatial import cKDTree

        n, d = x.shape
        reach = self.support * h
        pos, box = x.copy(), np.empty(d)
        for a in range(d):
            if self.periodic[a]:
                pos[:, a] = np.mod(pos[:, a] - self.lower[a], self.size[a])
                box[a] = self.size[a]
            else:  # an open axis: a period no pair can wrap across
                pos[:, a] -= pos[:, a].min()
                box[a] = 2.0 * pos[:, a].max() + 4.0 * float(reach.max()) + 1.0
        pos = np.minimum(pos, np.nextafter(box, 0))
        tree = cKDTree(pos, boxsize=box)
        # by classes of reach (factors of 2): vectorised, as parallel/halo.py searches
        r = reach[idx]
        level = np.floor(np.log2(r / r.min())).astype(np.int64)
        firsts, seconds = [], []
        for c in np.unique(level):
            members = np.flatnonzero(level == c)
            found = cKDTree(pos[idx[members]], boxsize=box).sparse_distance_matrix(
                tree, float(r[members].max()), output_type="ndarray")
            i = members[found["i"]]
            keep = found["v"] <= r[i]
            firsts.append(i[keep])
            seconds.append(found["j"][keep].astype(np.int64))
        return np.concatenate(firsts), np.concatenate(seconds)


def _columns(x):
    """The coordinates of each axis: x's columns (x (N, d)), or x itself (one array per axis)."""
    return [x[:, a] for a in range(x.shape[1])] if isinstance(x, np.ndarray) else list(x)


def _geometry(compiled):
    ffi, lib, name, d = compiled.ffi, compiled.lib, compiled.name, compiled.equations.dimension
    lower, size, periodic = ffi.new("double[]", d), ffi.new("double[]", d), ffi.new("int[]", d)
    if getattr(lib, f"{name}_box")(lower, size, periodic) != 0:
        raise EvaluationError(f"{name}_box failed")
    return _Geometry(list(lower), list(size), [bool(periodic[a]) for a in range(d)],
                     getattr(lib, f"{name}_kernel_reach")(1.0))


def block_integrator(max_bins, integrator, device, fail, horizon=None, sync_outputs=True, limiter_pairs=None):
    """The integrator class run_scene builds for ``block_steps = max_bins`` (cycles landing
    on ``horizon``, through the output times unless ``sync_outputs``; the limiter over the
    pairs where ``limiter_pairs``, None: LIMITER_PAIRS); ``fail`` (a message -> exception)
    for what block steps cannot run with."""
    import functools

    if integrator is not None:
        raise fail("block time steps are not available under MPI (run on one process, or "
                   "without --block-steps)")
    if device != "cpu":
        raise fail(f"block time steps run on the CPU only, not on device {str(device)[:20]!r}")
    if isinstance(max_bins, bool) or not isinstance(max_bins, (int, np.integer)) \
            or not 0 <= max_bins <= MAX_BINS:
        raise fail(f"block_steps must be a whole number of bins in [0, {MAX_BINS}], got "
                   f"{str(max_bins)[:40]}")
    return functools.partial(BlockIntegrator, max_bins=int(max_bins), horizon=horizon,
                             sync_outputs=bool(sync_outputs), limiter_pairs=limiter_pairs)
