"""Rows of particles from every rank to every rank: one MPI Alltoallv of doubles.

A plan (which local rows go to which rank, in which order) is made once and reused:
the ghosts' density results travel along the same plan as their inputs did, so the
receiver finds them in the rows where it put the ghosts.
"""

from __future__ import annotations

import time

import numpy as np


class Timers:
    """Seconds per category of one rank's work, summed over the run."""

    def __init__(self):
        self.seconds: dict[str, float] = {}
        self.bytes_sent = 0

    def add(self, what: str, seconds: float):
        self.seconds[what] = self.seconds.get(what, 0.0) + seconds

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
    """Local rows ``rows`` (sorted by destination) to ranks, ``counts[r]`` rows each;
    ``received[r]`` rows come from rank r."""

    def __init__(self, comm, rows: np.ndarray, dest: np.ndarray, timers: Timers):
        self.comm, self.timers = comm, timers
        order = np.argsort(dest, kind="stable")
        self.rows = rows[order]
        self.counts = np.bincount(dest, minlength=comm.size).astype(np.int64)
        with timers.timed("communication"):
            self.received = np.array(comm.alltoall(self.counts.tolist()), dtype=np.int64)

    @property
    def n_received(self) -> int:
        return int(self.received.sum())

    def send(self, columns: list[np.ndarray]) -> list[np.ndarray]:
        """``columns`` (each (n_local,)) at the plan's rows, to their ranks; returns
        the received columns, rows from rank 0 first."""
        from mpi4py import MPI

        k = len(columns)
        with self.timers.timed("packing"):
            out = np.empty((len(self.rows), k))
            for c, col in enumerate(columns):
                out[:, c] = col[self.rows]
            back = np.empty((self.n_received, k))
        with self.timers.timed("communication"):
            send_counts, recv_counts = self.counts * k, self.received * k
            self.comm.Alltoallv([out, (send_counts, _offsets(send_counts)), MPI.DOUBLE],
                                [back, (recv_counts, _offsets(recv_counts)), MPI.DOUBLE])
        self.timers.bytes_sent += out.nbytes - int(self.counts[self.comm.rank]) * k * 8
        with self.timers.timed("packing"):
            return [np.ascontiguousarray(back[:, c]) for c in range(k)]


def _offsets(counts: np.ndarray) -> np.ndarray:
    return np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
