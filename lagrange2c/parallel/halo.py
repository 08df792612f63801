"""Ghost particles.

Rank r needs particle j of another rank as a ghost if some particle i of r lies
within the kernel reach of the pair, support * max(g_i, g_j), where g is the
smoothing length the halo is built for (an adaptive h's guess, widened until the
solve converges inside it).  Every rank first learns each rank's bounding box and
largest reach (2d + 1 doubles a rank: the one table of P entries); the ranks whose
boxes lie within reach of each other are neighbours, and only they exchange more:
each publishes to its neighbours the coarse cells it occupies (cells at least one
largest reach wide, so a pair is at most one cell apart) with the largest reach in
each; the owner of j then tests j against the boxes of the 3^d cells around it,
periodic images included, and sends it where it is needed, along a graph
communicator of the neighbours (Neighbor_alltoallv).  A pair within reach has its
two boxes within that reach too, so no neighbour that needs a ghost is left out.

The neighbours themselves are the C's: its cell list over the locals and the ghosts
(``NAME_density_subset`` and ``NAME_forces_subset`` with no host lists).  A host
list of every pair within reach (scipy's k-d tree) cost as much as the C's stages.
"""

from __future__ import annotations

import itertools

import numpy as np

from lagrange2c.parallel.exchange import Plan, Timers

SLACK = 1e-9  # relative: a halo a hair wider than the reach (an extra ghost is harmless)


class Geometry:
    """The box and the kernel's support (in units of h), as the neighbour search needs them."""

    def __init__(self, dimension, periodic, lower, size, support):
        self.dimension = dimension
        self.periodic = np.array(periodic, dtype=bool)
        self.lower = np.array(lower, dtype=float)
        self.size = np.array(size, dtype=float)
        self.support = float(support)

    @classmethod
    def of_compiled(cls, compiled):
        """From the C's own queries (``NAME_box``, ``NAME_kernel_reach``), as a host
        in C would ask them."""
        ffi, lib, name, d = compiled.ffi, compiled.lib, compiled.name, compiled.equations.dimension
        lower, size, periodic = ffi.new("double[]", d), ffi.new("double[]", d), ffi.new("int[]", d)
        if getattr(lib, f"{name}_box")(lower, size, periodic) != 0:
            raise RuntimeError(f"{name}_box failed")  # (only with a NULL argument: a bug here)
        return cls(d, [bool(periodic[a]) for a in range(d)], list(lower), list(size),
                   getattr(lib, f"{name}_kernel_reach")(1.0))

    @classmethod
    def of(cls, eqs):
        d = eqs.dimension
        return cls(d, eqs.periodic or (False,) * d, eqs.box_lower or (0.0,) * d,
                   eqs.box_size or (1.0,) * d, eqs.kernel_support)

    def wrapped(self, x: np.ndarray) -> np.ndarray:
        """x with the periodic axes in [lower, lower + size)."""
        out = x.copy()
        for a in np.flatnonzero(self.periodic):
            u = np.mod(x[:, a] - self.lower[a], self.size[a])
            out[:, a] = self.lower[a] + np.where(u >= self.size[a], 0.0, u)
        return out


def ghost_plan(comm, geo: Geometry, x: np.ndarray, guess: np.ndarray, timers: Timers,
               cover=None) -> Plan:
    """Which local particles go to which ranks as ghosts (collective).  ``cover``:
    (positions, guesses) of held ghosts that a rank also needs every neighbour of
    (the inner layer of a deeper halo); they widen the region it publishes."""
    from mpi4py import MPI

    d, n = geo.dimension, len(x)
    reach = geo.support * guess * (1 + SLACK)
    xw = geo.wrapped(x)
    if cover is not None:  # (published with the locals, never sent: they are not this rank's)
        mine_x = np.concatenate([xw, geo.wrapped(cover[0])])
        mine_reach = np.concatenate([reach, geo.support * cover[1] * (1 + SLACK)])
    else:
        mine_x, mine_reach = xw, reach
    m = len(mine_x)
    box = np.concatenate([*extent(geo, mine_x), [mine_reach.max()]]) if m else \
        np.concatenate([np.full(d, np.inf), np.full(d, -np.inf), [0.0]])
    boxes = np.empty((comm.size, 2 * d + 1))
    with timers.timed("communication"):
        comm.Allgather([box, MPI.DOUBLE], [boxes, MPI.DOUBLE])
    width = float(boxes[:, 2 * d].max())
    lo, hi = boxes[:, :d].min(axis=0), boxes[:, d:2 * d].max(axis=0)
    if comm.size == 1 or width <= 0:
        return Plan(comm, np.zeros(0, np.int64), np.zeros(0, np.int64), timers)
    with timers.timed("halo"):
        neighbours = touching(geo, boxes, comm.rank)
        lower = np.where(geo.periodic, geo.lower, lo)
        ncell = np.where(geo.periodic, np.maximum(1, np.floor(geo.size / width)),
                         np.floor((hi - lo) / width) + 1).astype(np.int64)
        cw = np.where(geo.periodic, geo.size / ncell, width)
        mine_cell = np.clip(np.floor((mine_x - lower) / cw).astype(np.int64), 0, ncell - 1)
        cell = mine_cell[:n]
        ids = np.asarray(np.ravel_multi_index(mine_cell.T, ncell)) if m else np.zeros(0, np.int64)
        order = np.argsort(ids, kind="stable")
        occupied, first = np.unique(ids[order], return_index=True)
        cell_reach = np.maximum.reduceat(mine_reach[order], first) if m else np.zeros(0)
    with timers.timed("communication"):
        graph = comm.Create_dist_graph_adjacent(neighbours, neighbours, reorder=False)
        tables = graph.neighbor_allgather((occupied, cell_reach))
    with timers.timed("halo"):
        rows, dest = [], []
        for r, (their_cells, their_reach) in zip(neighbours, tables):
            if not len(their_cells) or not n:
                continue
            need = np.zeros(n, dtype=bool)
            for offset in itertools.product((-1, 0, 1), repeat=d):
                other = cell + np.array(offset)
                inside = np.all(geo.periodic | ((other >= 0) & (other < ncell)), axis=1)
                key = np.ravel_multi_index((np.mod(other, ncell)).T, ncell)
                at = np.minimum(np.searchsorted(their_cells, key), len(their_cells) - 1)
                hit = inside & (their_cells[at] == key)
                box_lo = lower + other * cw  # (the unwrapped image next to x)
                gap = np.maximum(0.0, np.maximum(box_lo - xw, xw - (box_lo + cw)))
                r2 = np.maximum(reach, their_reach[at]) ** 2
                need |= hit & ((gap * gap).sum(axis=1) < r2)
            found = np.flatnonzero(need)
            rows.append(found)
            dest.append(np.full(len(found), r))
        rows_a = np.concatenate(rows) if rows else np.zeros(0, np.int64)
        dest_a = np.concatenate(dest) if dest else np.zeros(0, np.int64)
    return Plan(comm, rows_a.astype(np.int64), dest_a.astype(np.int64), timers, graph, neighbours)


def extent(geo: Geometry, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The bounding box (lower, upper corner) of wrapped positions ``x``; on a
    periodic axis the shortest arc that holds them (its upper end beyond the box
    where it wraps): a domain at the box's edge holds ghosts from the far side, and
    their plain extent would be the whole box."""
    lo, hi = x.min(axis=0), x.max(axis=0)
    for axis in np.flatnonzero(geo.periodic):
        u = np.sort(x[:, axis])
        gaps = np.diff(u, append=u[0] + geo.size[axis])
        k = int(np.argmax(gaps))  # (the widest empty arc, from u[k] on)
        if k < len(u) - 1:
            lo[axis], hi[axis] = u[k + 1], u[k] + geo.size[axis]
    return lo, hi


def arc_centres(geo: Geometry, x: np.ndarray) -> np.ndarray:
    """The centre of the shortest arc that holds positions ``x`` on each periodic axis
    (nan elsewhere): where ``unwrapped`` puts a rank's particles."""
    centre = np.full(geo.dimension, np.nan)
    if len(x):
        lo, hi = extent(geo, geo.wrapped(x))
        centre[geo.periodic] = 0.5 * (lo + hi)[geo.periodic]
    return centre


def unwrapped(geo: Geometry, centre: np.ndarray, columns: list[np.ndarray], reach: float):
    """(open_axes, columns): the periodic axes a rank may give the C as open (its cells
    over the arc it holds, not the whole box), and copies of those axes' columns moved
    to the image nearest ``centre`` (x + k L), the others as they are.  An axis opens
    where the particles so moved span less than the box by more than two reaches
    ``reach`` (the largest pair's): then no pair within reach goes around the outside,
    and its minimum image is the plain difference."""
    mask, out = 0, list(columns)
    for a in np.flatnonzero(geo.periodic & np.isfinite(centre)):
        size = geo.size[a]
        moved = columns[a] - size * np.round((columns[a] - centre[a]) / size)
        if len(moved) and moved.max() - moved.min() < size - 2.0 * reach:
            mask |= 1 << int(a)
            out[a] = moved
    return mask, out


def touching(geo: Geometry, boxes: np.ndarray, me: int) -> list[int]:
    """The ranks (sorted, not ``me``) whose boxes (rows of lower corner, upper corner,
    largest reach) lie within the larger of the two reaches of ``me``'s, periodic
    images included.  Each pair is measured from its lower rank's side, so that both
    ranks get the same bits and agree on being neighbours."""
    d, p = geo.dimension, len(boxes)
    others = np.array([r for r in range(p) if r != me], dtype=np.int64)
    empty: np.ndarray = np.any(boxes[:, :d] > boxes[:, d:2 * d], axis=1)  # (a rank without particles)
    if empty[me]:
        return []
    others = others[~empty[others]]
    a, b = boxes[np.minimum(others, me)], boxes[np.maximum(others, me)]
    lo_a, hi_a, lo_b, hi_b = a[:, :d], a[:, d:2 * d], b[:, :d], b[:, d:2 * d]
    gap = np.maximum(0.0, np.maximum(lo_b - hi_a, lo_a - hi_b))
    for axis in np.flatnonzero(geo.periodic):
        for shift in (-geo.size[axis], geo.size[axis]):
            image = np.maximum(0.0, np.maximum(lo_b[:, axis] + shift - hi_a[:, axis],
                                               lo_a[:, axis] - (hi_b[:, axis] + shift)))
            gap[:, axis] = np.minimum(gap[:, axis], image)
    reach = np.maximum(a[:, 2 * d], b[:, 2 * d])
    near = (gap * gap).sum(axis=1) <= reach * reach
    return [int(r) for r in others[near]]


def allreduce_array(comm, values, op) -> np.ndarray:
    """Element by element over the ranks (mpi4py's lower-case ops compare objects whole)."""
    values = np.ascontiguousarray(values, dtype=float)
    out = np.empty_like(values)
    comm.Allreduce(values, out, op=op)
    return out
