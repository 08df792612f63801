"""Rows of particles between ranks: one MPI Alltoallv of doubles, or among the
ranks that touch, one MPI Neighbor_alltoallv on a graph communicator of them.

A plan (which local rows go to which rank, in which order) is made once and reused:
the ghosts' density results travel along the same plan as their inputs did, so the
receiver finds them in the rows where it put the ghosts.  A migration may send a
particle anywhere (every rank); a halo only to the domains within reach, ~3^d - 1 of
them however many ranks there are, so its messages and counts scale with those.
"""

from __future__ import annotations

import time

import numpy as np


class Timers:
    """Seconds per category of one rank's work, summed over the run."""

    def __init__(self):
        self.seconds: dict[str, float] = {}
        self.calls: dict[str, int] = {}  # (communication: the collectives made)
        self.bytes_sent = 0

    def add(self, what: str, seconds: float):
        self.seconds[what] = self.seconds.get(what, 0.0) + seconds
        self.calls[what] = self.calls.get(what, 0) + 1

    def timed(self, what: str):
        return _Timed(self, what)


class _Timed:
    def __init__(self, timers: Timers, what: str):
        self.timers, self.what = timers, what

    def __enter__(self):
        self.start = time.perf_counter()

    def __exit__(self, *exc):
        self.timers.add(self.what, time.perf_counter() - self.start)


class Plan:
    """Local rows ``rows`` (sorted by destination) to ranks, ``counts[k]`` rows each;
    ``received[k]`` rows come from the k-th of them: rank k of ``comm``, or with
    ``neighbours`` (sorted ranks, the same set both ways) the k-th neighbour, along
    ``graph``, the distributed graph communicator of them (the plan frees it)."""

    def __init__(self, comm, rows: np.ndarray, dest: np.ndarray, timers: Timers, graph=None,
                 neighbours=None):
        self.comm, self.timers, self.graph = comm, timers, graph
        order = np.argsort(dest, kind="stable")
        self.rows = rows[order]
        self.self_index = comm.rank
        self.neighbours = list(range(comm.size)) if graph is None else list(neighbours)
        if graph is not None:
            nb = np.asarray(neighbours, dtype=np.int64)
            dest = np.searchsorted(nb, dest)  # (every destination is a neighbour)
            size, self.self_index = len(nb), -1
        else:
            size = comm.size
        self.counts = np.bincount(dest, minlength=size).astype(np.int64)
        self.received = np.zeros(size, dtype=np.int64)
        with timers.timed("communication"):
            if graph is None:
                self.received[:] = comm.alltoall(self.counts.tolist())
            else:
                from mpi4py import MPI

                graph.Neighbor_alltoall([self.counts, MPI.INT64_T], [self.received, MPI.INT64_T])

    def free(self):
        """Frees the graph communicator (MPI has a bounded number of them)."""
        if self.graph is not None:
            self.graph.Free()
            self.graph = None

    @property
    def n_received(self) -> int:
        return int(self.received.sum())

    def send(self, columns: list[np.ndarray], into: list[np.ndarray] | None = None) -> list[np.ndarray]:
        """``columns`` (each (n_local,)) at the plan's rows, to their ranks; returns
        the received columns, rows from the lowest rank first (written into the
        arrays ``into``, each (n_received,), where given)."""
        from mpi4py import MPI

        k = len(columns)
        with self.timers.timed("packing"):
            out = np.empty((len(self.rows), k))
            for c, col in enumerate(columns):
                out[:, c] = col[self.rows]
            back = np.empty((self.n_received, k))
        with self.timers.timed("communication"):
            send_counts, recv_counts = self.counts * k, self.received * k
            send = [out, (send_counts, _offsets(send_counts)), MPI.DOUBLE]
            recv = [back, (recv_counts, _offsets(recv_counts)), MPI.DOUBLE]
            if self.graph is None:
                self.comm.Alltoallv(send, recv)
            else:
                self.graph.Neighbor_alltoallv(send, recv)
        own = int(self.counts[self.self_index]) if self.self_index >= 0 else 0
        self.timers.bytes_sent += out.nbytes - own * k * 8
        with self.timers.timed("packing"):
            if into is None:
                return [np.ascontiguousarray(back[:, c]) for c in range(k)]
            for c, column in enumerate(into):
                column[:] = back[:, c]
            return into


def _offsets(counts: np.ndarray) -> np.ndarray:
    return (np.cumsum(counts) - counts).astype(np.int64)
