"""Ghost particles and neighbour candidates.

Rank r needs particle j of another rank as a ghost if some particle i of r lies
within the kernel reach of the pair, support * max(g_i, g_j), where g is the
smoothing length the lists are built for (an adaptive h's guess, widened until the
solve converges inside it).  Each rank publishes the coarse cells it occupies (cells
at least one largest reach wide, so a pair is at most one cell apart) with the
largest reach in each; the owner of j then tests j against the boxes of the 3^d
cells around it, periodic images included, and sends it where it is needed.

Candidates: a k-d tree (scipy's cKDTree, periodic where the box is) over the local
and ghost particles finds every j within each particle's own reach; the union with
the transposed pairs gives the symmetric reach.  O(N log N); rows are sorted.
"""

from __future__ import annotations

import itertools

import numpy as np

from lagrange2c.parallel.exchange import Plan, Timers

SLACK = 1e-9  # relative: lists a hair longer than the reach (extra candidates are harmless)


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
    with timers.timed("communication"):
        width = comm.allreduce(float(mine_reach.max()) if m else 0.0, op=MPI.MAX)
        lo = allreduce_array(comm, mine_x.min(axis=0) if m else np.full(d, np.inf), MPI.MIN)
        hi = allreduce_array(comm, mine_x.max(axis=0) if m else np.full(d, -np.inf), MPI.MAX)
    if comm.size == 1 or width <= 0:
        return Plan(comm, np.zeros(0, np.int64), np.zeros(0, np.int64), timers)
    with timers.timed("halo"):
        lower = np.where(geo.periodic, geo.lower, lo)
        ncell = np.where(geo.periodic, np.maximum(1, np.floor(geo.size / width)),
                         np.floor((hi - lo) / width) + 1).astype(np.int64)
        cw = np.where(geo.periodic, geo.size / ncell, width)
        mine_cell = np.clip(np.floor((mine_x - lower) / cw).astype(np.int64), 0, ncell - 1)
        cell = mine_cell[:n]
        ids = np.ravel_multi_index(mine_cell.T, ncell) if m else np.zeros(0, np.int64)
        order = np.argsort(ids, kind="stable")
        occupied, first = np.unique(ids[order], return_index=True)
        cell_reach = np.maximum.reduceat(mine_reach[order], first) if m else np.zeros(0)
    with timers.timed("communication"):
        tables = comm.allgather((occupied, cell_reach))
    with timers.timed("halo"):
        rows, dest = [], []
        for r, (their_cells, their_reach) in enumerate(tables):
            if r == comm.rank or not len(their_cells) or not n:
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
    return Plan(comm, rows_a.astype(np.int64), dest_a.astype(np.int64), timers)


def allreduce_array(comm, values, op) -> np.ndarray:
    """Element by element over the ranks (mpi4py's lower-case ops compare objects whole)."""
    values = np.ascontiguousarray(values, dtype=float)
    out = np.empty_like(values)
    comm.Allreduce(values, out, op=op)
    return out


def candidate_lists(geo: Geometry, x: np.ndarray, guess: np.ndarray, n_local: int,
                    ghost_gather: bool = False, full_layers: int = 0):
    """CSR candidate lists (offsets, indices) over the held particles (locals first):
    a local row has every j within support * max(g_i, g_j); a ghost's row is itself
    alone (the C then spends nothing on ghosts, whose results are the owners'), but
    for the ghosts of the first ``full_layers`` layers around the locals (a ghost
    within the reach of a local is in layer 1, and so on), whose rows are complete
    like a local's (a deeper halo holds all their neighbours).

    ``ghost_gather`` or ``full_layers``: also the lists for the density stage,
    returned second: the locals' rows, the ghosts alone, or (``ghost_gather``, an
    adaptive h) a ghost's row has the held j within its own reach.  Alone, its h
    solve has no root and runs its 100 iterations; with the neighbours it has, it
    converges (or fails, which the locals-first order makes harmless) in a few, which
    measured 1.35x faster on Sedov (27 % ghosts)."""
    from scipy.spatial import cKDTree

    n, d = x.shape
    reach = geo.support * guess * (1 + SLACK)
    pos = geo.wrapped(x)
    box = np.empty(d)
    for axis in range(d):
        if geo.periodic[axis]:
            pos[:, axis] -= geo.lower[axis]
            box[axis] = geo.size[axis]
        else:  # an open axis: a period no pair can wrap across
            low = pos[:, axis].min() if n else 0.0
            pos[:, axis] -= low
            extent = float(pos[:, axis].max()) if n else 0.0
            box[axis] = 2.0 * extent + 4.0 * float(reach.max(initial=0.0)) + 1.0
    pos = np.minimum(pos, np.nextafter(box, 0))  # (cKDTree wants [0, box))
    tree = cKDTree(pos, boxsize=box)
    # pairs within the reach of their first particle, found class by class of reach
    # (factors of 2): one search per class at its largest reach costs at most 2^d
    # times the exact one, and stays vectorised (a per-particle radius query builds a
    # Python list per particle, 4x slower here)
    level = np.floor(np.log2(reach / reach.min())).astype(np.int64) if n else np.zeros(0, np.int64)
    firsts, seconds = [np.arange(n_local)], [np.arange(n_local)]  # (i itself, at distance 0)
    for c in np.unique(level):
        members = np.flatnonzero(level == c)
        found = cKDTree(pos[members], boxsize=box).sparse_distance_matrix(
            tree, float(reach[members].max()), output_type="ndarray")
        i = members[found["i"]]
        keep = found["v"] <= reach[i]
        firsts.append(i[keep])
        seconds.append(found["j"][keep])
    a, b = np.concatenate(firsts), np.concatenate(seconds).astype(np.int64)
    # symmetric reach: row i lists j if either kernel reaches the other
    ghosts_alone = np.arange(n_local, n) * (n + 1)  # (the keys of the pairs (g, g))
    local = np.concatenate([_keys(a, b, np.arange(n) < n_local, n), ghosts_alone])
    full = np.arange(n) < n_local
    for _ in range(full_layers):  # (each layer: the held particles a pair links to the last)
        last = full.copy()
        full[a[last[b]]] = True
        full[b[last[a]]] = True
    lists = _csr(np.concatenate([_keys(a, b, full, n), ghosts_alone]) if full_layers else local, n)
    if not (ghost_gather or full_layers):
        return lists
    # the density stage: the locals' rows, and the ghosts alone or with their own reach
    ghost = a >= n_local
    return lists, _csr(np.concatenate([local, a[ghost] * n + b[ghost]]) if ghost_gather else local, n)


def _keys(a: np.ndarray, b: np.ndarray, full: np.ndarray, n: int) -> np.ndarray:
    """Pair keys row * n + col of the rows ``full`` selects, both ways of each pair."""
    rows = np.concatenate([a[full[a]], b[full[b]]])
    cols = np.concatenate([b[full[a]], a[full[b]]])
    return rows * n + cols


def _csr(keys: np.ndarray, n: int):
    """(offsets, indices) of n rows from pair keys row * n + col, duplicates dropped."""
    keys = np.sort(keys)
    keys = keys[np.concatenate([[True], keys[1:] != keys[:-1]])] if len(keys) else keys
    rows, cols = keys // n, keys % n
    offsets = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=n))]).astype(np.uintp)
    return offsets, cols.astype(np.uintp)
