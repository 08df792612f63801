"""The domain decomposition: a Hilbert curve over the box, cut into ranges of equal cost.

Why Hilbert and not Morton: consecutive Hilbert cells are always face neighbours, so a
range of the curve is one connected lump of space, while a Morton range jumps (a
Morton range that straddles a power-of-two boundary is two lumps far apart).  The
halo of a domain grows with its surface, and a lump has the least.  Both are as cheap
to compute here (a few integer operations per bit, vectorised over the particles).

Why a curve and not a graph partitioner: the cut is a weighted 1D prefix sum, which
a reduction of one histogram makes global (no rank needs the others' particles), and
re-cutting moves only the particles near the moved cut points.
"""

from __future__ import annotations

import numpy as np

#: bits per axis of the curve's grid (2^20 cells in 1D and 2D, 2^21 in 3D): the cut
#: points fall on the top 16 bits of a key, the rest orders particles within a rank,
#: and a finer grid only makes the keys of every migration dearer
BITS = {1: 20, 2: 10, 3: 7}
#: cut points fall on the edges of this many equal ranges of the curve
HISTOGRAM_BINS = 1 << 16


def hilbert_keys(cells: np.ndarray, bits: int) -> np.ndarray:
    """The Hilbert index of integer grid coordinates ``cells`` (N, d), each in
    [0, 2**bits): Skilling's transpose algorithm (AIP Conf. Proc. 707, 381, 2004),
    one pass over the bits for all particles at once."""
    n, d = cells.shape
    x = [cells[:, k].astype(np.uint64) for k in range(d)]
    if d == 1:
        return x[0]
    q = np.uint64(1) << np.uint64(bits - 1)
    while q > 1:  # inverse undo of excess work
        p = q - np.uint64(1)
        for k in range(d):
            hit = (x[k] & q) != 0
            x[0] = np.where(hit, x[0] ^ p, x[0])
            t = np.where(hit, np.uint64(0), (x[0] ^ x[k]) & p)
            x[0] ^= t
            x[k] ^= t
        q >>= np.uint64(1)
    for k in range(1, d):  # Gray encode
        x[k] ^= x[k - 1]
    t = np.zeros(n, dtype=np.uint64)
    q = np.uint64(1) << np.uint64(bits - 1)
    while q > 1:
        t = np.where((x[d - 1] & q) != 0, t ^ (q - np.uint64(1)), t)
        q >>= np.uint64(1)
    key = np.zeros(n, dtype=np.uint64)
    for b in range(bits - 1, -1, -1):  # interleave: the transpose's bit b of axis k
        for k in range(d):
            key = (key << np.uint64(1)) | (((x[k] ^ t) >> np.uint64(b)) & np.uint64(1))
    return key


class Frame:
    """The region the curve covers: the box on periodic axes; on open axes the
    particles' extent when the cut was made, with margins (a particle outside is
    clamped to the edge cells: it still has an owner, only a less compact one)."""

    def __init__(self, lower, size):
        self.lower = np.asarray(lower, dtype=float)
        self.size = np.asarray(size, dtype=float)

    def keys(self, x: np.ndarray) -> np.ndarray:
        d = x.shape[1]
        bits = BITS[d]
        top = float(1 << bits)
        with np.errstate(invalid="ignore"):
            scaled = np.floor((x - self.lower) / self.size * top)
        cells = np.clip(np.nan_to_num(scaled, nan=0.0), 0, top - 1).astype(np.uint64)
        return hilbert_keys(cells, bits)


def key_bits(dimension: int) -> int:
    return BITS[dimension] * dimension


def cut_points(keys: np.ndarray, weights: np.ndarray, ranks: int, dimension: int,
               reduce_sum) -> np.ndarray:
    """ranks + 1 keys: rank r owns [cuts[r], cuts[r + 1]).  ``reduce_sum`` adds an
    array over all ranks (an allreduce): each rank contributes the histogram of its
    own particles' weights along the curve, so no rank needs the others' keys."""
    shift = np.uint64(key_bits(dimension) - 16)
    hist = np.bincount((keys >> shift).astype(np.int64), weights=weights, minlength=HISTOGRAM_BINS)
    hist = reduce_sum(hist[:HISTOGRAM_BINS])
    cum = np.cumsum(hist)
    targets = cum[-1] * np.arange(1, ranks) / ranks
    edges = np.searchsorted(cum, targets, side="left") + 1  # a bin's end: cut after it
    cuts = np.zeros(ranks + 1, dtype=np.uint64)
    cuts[1:-1] = np.minimum(edges, HISTOGRAM_BINS).astype(np.uint64) << shift
    cuts[-1] = np.uint64(2**64 - 1)  # (above every key)
    return cuts


def owners(keys: np.ndarray, cuts: np.ndarray) -> np.ndarray:
    return np.searchsorted(cuts, keys, side="right") - 1
