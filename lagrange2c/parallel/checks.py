"""A step's agreements between the ranks, each one fixed-size ``MPI_Allreduce``.

Whether some rank failed (and which: the first, whose message every rank then
raises), a flag any rank may raise (a stale halo, an h solve that ended outside it),
the smallest time step, and the largest and summed compute seconds and cost: six
doubles reduced at once with a user operation (MIN, MIN, MAX, MAX, SUM, SUM), in
O(log P) steps of 48 bytes where an allgather of Python objects was P entries to
every rank.  The message itself travels only when a rank failed (a broadcast from
that rank).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from lagrange2c.errors import EvaluationError

#: the record's slots and how each is combined
MIN_SLOTS, MAX_SLOTS, SUM_SLOTS = slice(0, 2), slice(2, 4), slice(4, 6)
SLOTS = 6


@dataclass
class Agreed:
    """What every rank learns: ``flag`` raised anywhere, the smallest ``dt``, the
    largest and the summed ``time``, the summed ``cost``."""

    flag: bool
    dt: float
    time_max: float
    time_sum: float
    cost_sum: float


def _combine(inbuf, inoutbuf, datatype):
    """The user operation: one record (SLOTS doubles) into another, elementwise."""
    a = np.frombuffer(inbuf, dtype=np.float64)
    b = np.frombuffer(inoutbuf, dtype=np.float64)
    np.minimum(a[MIN_SLOTS], b[MIN_SLOTS], out=b[MIN_SLOTS])
    np.maximum(a[MAX_SLOTS], b[MAX_SLOTS], out=b[MAX_SLOTS])
    b[SUM_SLOTS] += a[SUM_SLOTS]


@functools.cache
def _operation():
    """(the record's MPI type, the operation): one record is one element, so that MPI
    never hands the operation part of a record."""
    from mpi4py import MPI

    record = MPI.DOUBLE.Create_contiguous(SLOTS).Commit()
    return record, MPI.Op.Create(_combine, commute=True)


class Checks:
    """The agreements of one communicator's ranks; ``timers`` counts the waits."""

    def __init__(self, comm, timers):
        self.comm, self.timers = comm, timers
        self._mine = np.zeros(SLOTS)
        self._all = np.zeros(SLOTS)

    def agree(self, message: str = "", flag: bool = False, dt: float = math.inf,
              seconds: float = 0.0, cost: float = 0.0) -> Agreed:
        """Every rank stops with the first failing rank's ``message`` (an
        EvaluationError), or all go on with what they agreed (collective)."""
        size, rank = self.comm.size, self.comm.rank
        mine = self._mine
        mine[:] = (rank if message else size, dt, float(bool(flag)), seconds, seconds, cost)
        if size == 1:
            out = mine
        else:
            record, op = _operation()
            with self.timers.timed("communication"):  # (a wait for the slowest rank included)
                self.comm.Allreduce([mine, 1, record], [self._all, 1, record], op=op)
            out = self._all
        failed = int(out[0])
        if failed < size:
            with self.timers.timed("communication"):
                text = self.comm.bcast(message if rank == failed else None, root=failed)
            raise EvaluationError(text)
        return Agreed(bool(out[2]), float(out[1]), float(out[3]), float(out[4]), float(out[5]))
