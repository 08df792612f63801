"""Checkpointing for the adjoint of long leapfrog runs (issue 18, item 4).

``Leapfrog.adjoint_run`` reads the points of a run backwards, ``points[n]`` down to
``points[0]``.  ``Leapfrog.run`` keeps all n + 1 of them (``schedule="all"``, the
default: memory n x N x 2d numbers, no recomputation).  Here a run keeps only a few
states and recomputes the others from the nearest one when the adjoint asks:

* ``"revolve"``: the binomial schedule of Griewank (1992) and Griewank & Walther
  (2000, ACM TOMS 26, "Algorithm 799: revolve"), optimal for ``snapshots`` slots;
* ``"uniform"``: a state every ``interval`` steps, each segment recomputed and
  stored whole when the adjoint reaches it.

Counting (what the tests check).  Reading S_m-1, ..., S_0 of a chain S_k+1 = F(S_k)
backwards, S_0 given, with s stored states at most (S_0 among them), takes at least

    t(m, s) = r m - C(s + r, s + 1)   evaluations of F, r the least with C(s + r, s) >= m,

and the binomial schedule takes exactly that.  A run of n steps is read back as
m = n + 1 states (the forward sweep to S_n included), so store-all (s >= n + 1) costs
t = n, the forward run alone.  One F is one ``Leapfrog.step``: one evaluation of the
model, as in the forward run; the adjoint's own work per step is unchanged.  A stored
state is (x, v, a, point); S_k's point is the (x, half-step v) at which a_k was
evaluated, kept as it was computed so that the gradient is the store-all one to the
last bit (the C is deterministic with one thread).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from lagrange2c.errors import SpecError

SCHEDULES = ("all", "revolve", "uniform")


def repetitions(m: int, s: int) -> int:
    """The least r with C(s + r, s) >= m: how often the worst step is evaluated."""
    r = 0
    while math.comb(s + r, s) < m:
        r += 1
    return r


def binomial_cost(m: int, s: int) -> int:
    """t(m, s): the fewest evaluations of F that read m states backwards with s slots."""
    if m < 1 or s < 1:
        raise ValueError(f"need m >= 1 states and s >= 1 slots, got m = {m}, s = {s}")
    r = repetitions(m, s)
    return r * m - math.comb(s + r, s + 1)


def _costs(m: int, s: int) -> np.ndarray:
    """t(j, s) for j = 1..m at once (the split search of each recursion)."""
    j = np.arange(1, m + 1)
    betas, r = [1], 0
    while betas[-1] < m:
        r += 1
        betas.append(math.comb(s + r, s))
    reps = np.searchsorted(np.array(betas), j, side="left")
    return reps * j - np.array([math.comb(s + k, s + 1) for k in range(len(betas))])[reps]


def binomial_split(m: int, s: int) -> int:
    """Where the binomial schedule puts its next checkpoint: j steps on from the held
    state, j minimising j + t(m - j, s - 1) + t(j, s) (that minimum is t(m, s))."""
    j = np.arange(1, m)
    total = j + _costs(m - 1, s - 1)[::-1] + _costs(m - 1, s)
    return int(j[np.argmin(total)])


@dataclass
class _Tally:
    steps: int = 0  # evaluations of F (Leapfrog.step)
    held: int = 0  # states stored now
    peak: int = 0


@dataclass
class CheckpointedPoints:
    """The points of a run, read from the end (``points[n]``, then ``points[n-1]``...)
    as ``Leapfrog.adjoint_run`` reads them, recomputed from a few stored states.
    Any other order is a ``ValueError``: the schedule is for that order only."""

    n: int
    order: Iterator  # (k, state) for k = n down to 0
    expected: int = -1

    def __len__(self) -> int:
        return self.n + 1

    def end_state(self):
        """S_n, the first state the schedule gives (the forward sweep's end)."""
        k, state = next(self.order)
        assert k == self.n, (k, self.n)
        self.expected, self._end = self.n, state
        return state

    def __getitem__(self, k: int):
        if k != self.expected:
            raise ValueError(f"checkpointed points are read once, from the end: asked for "
                             f"{k}, next is {self.expected}")
        if k == self.n:
            state = self._end
        else:
            got, state = next(self.order)
            assert got == k, (got, k)
        self.expected = k - 1
        return state[3]


class Checkpointing:
    """``Leapfrog.run`` with a checkpoint schedule: ``run(x, v, steps)`` returns
    (x_end, v_end, points) as ``Leapfrog.run`` does, the points (read from the end by
    ``adjoint_run``) recomputed on demand.  ``steps_evaluated`` and ``peak_states``
    count the last run and its reversal so far."""

    def __init__(self, leapfrog, schedule: str = "revolve", snapshots: int = 8, interval: int = 10):
        if schedule not in SCHEDULES:
            raise SpecError(f"checkpoint schedule {schedule!r}: one of {', '.join(SCHEDULES)}")
        if schedule == "revolve" and (type(snapshots) is not int or snapshots < 1):
            raise SpecError(f"revolve needs snapshots >= 1 (an integer), got {snapshots!r}")
        if schedule == "uniform" and (type(interval) is not int or interval < 1):
            raise SpecError(f"uniform checkpoints need interval >= 1 (an integer), got {interval!r}")
        self.leapfrog, self.schedule = leapfrog, schedule
        self.snapshots, self.interval = snapshots, interval
        self.tally = _Tally()

    @property
    def steps_evaluated(self) -> int:
        return self.tally.steps

    @property
    def peak_states(self) -> int:
        return self.tally.peak

    def _step(self, state):
        x, v, a, _ = state
        self.tally.steps += 1
        return self.leapfrog.step(x, v, a)

    def _advance(self, state, count):
        for _ in range(count):
            state = self._step(state)
        return state

    def _hold(self, change):
        self.tally.held += change
        self.tally.peak = max(self.tally.peak, self.tally.held)

    def _revolve(self, k0, state, m, s):
        """(k, S_k) for k = k0 + m - 1 down to k0, from ``state`` = S_k0 (stored) with
        s slots, S_k0's among them."""
        if m == 1:
            yield k0, state
        elif s == 1:  # no slot left: each state from the stored one
            for k in range(m - 1, -1, -1):
                yield k0 + k, self._advance(state, k)
        else:
            j = binomial_split(m, s)
            later = self._advance(state, j)
            self._hold(+1)
            yield from self._revolve(k0 + j, later, m - j, s - 1)
            self._hold(-1)
            yield from self._revolve(k0, state, j, s)

    def _uniform(self, start, n):
        """S_0 and every interval-th state stored by the forward sweep; each segment
        between two of them recomputed and stored whole when the reversal reaches it."""
        c, marks, state = self.interval, {0: start}, start
        for k in range(1, n + 1):
            state = self._step(state)
            if k % c == 0 and k < n:
                marks[k] = state
                self._hold(+1)
        yield n, state
        for base in sorted(marks, reverse=True):
            segment = [marks[base]]
            for _ in range(base + 1, min(base + c, n)):
                segment.append(self._step(segment[-1]))
            self._hold(len(segment) - 1)
            for k in range(len(segment) - 1, -1, -1):
                yield base + k, segment[k]
            self._hold(-(len(segment) - 1) - (base > 0))

    def run(self, x, v, steps):
        x, v = np.array(x, dtype=float), np.array(v, dtype=float)
        self.tally = _Tally()
        if self.schedule == "all":  # Leapfrog.run itself: every point kept
            xe, ve, points = self.leapfrog.run(x, v, steps)
            self.tally.steps, self.tally.peak = steps, steps + 1
            return xe, ve, points
        start = (x, v, self.leapfrog.accel(x, v), (x, v))
        self._hold(+1)  # S_0
        order = (self._revolve(0, start, steps + 1, self.snapshots) if self.schedule == "revolve"
                 else self._uniform(start, steps))
        points = CheckpointedPoints(steps, order)
        xe, ve, _, _ = points.end_state()
        return xe, ve, points
