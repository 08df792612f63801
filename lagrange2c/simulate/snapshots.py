"""HDF5 snapshots in the GADGET/SWIFT layout (``Header`` attributes, ``PartType0/``).

A snapshot is built in memory and then written like any other output (a temporary
file renamed into place, :mod:`lagrange2c.fileio`): h5py never sees the disk, so a
full disk or ``ulimit -f`` is one OSError, not a cascade of HDF5 errors.
"""

from __future__ import annotations

import io
import math

import numpy as np

from lagrange2c.fileio import memory_budget, open_input, write_atomically

FIELDS = {  # snapshot key -> dataset name in PartType0
    "x": "Coordinates", "v": "Velocities", "m": "Masses", "rho": "Density",
    "h": "SmoothingLength", "u": "InternalEnergy", "pressure": "Pressure", "a": "Accelerations",
}
REQUIRED = ("x", "v", "m", "h")  # what initial conditions need
_HDF5_MAGIC = b"\x89HDF\r\n\x1a\n"


def snapshot_bytes(snap, box_size=None, extra=()):
    """One snapshot as the bytes of an HDF5 file (a view: no copy of a large one).

    Measured for 10^6 particles in 3D (128 MB): 0.8-1.0 s built in memory and
    written, against 0.07-0.35 s for h5py writing the file itself on this shared
    machine; the price of a full disk being one clean error."""
    import h5py

    buf = io.BytesIO()
    with h5py.File(buf, "w") as f:
        n, d = snap["x"].shape
        header = f.create_group("Header")
        header.attrs["Time"] = float(snap["t"])
        header.attrs["Dimension"] = d
        header.attrs["NumPart_ThisFile"] = np.array([n, 0, 0, 0, 0, 0], dtype=np.uint64)
        header.attrs["NumPart_Total"] = np.array([n, 0, 0, 0, 0, 0], dtype=np.uint64)
        header.attrs["BoxSize"] = np.asarray(box_size if box_size is not None else np.zeros(d))
        header.attrs["Code"] = "lagrange2c"
        part = f.create_group("PartType0")
        for key, name in FIELDS.items():
            if key in snap:
                part.create_dataset(name, data=np.asarray(snap[key]))
        for key in extra:
            if key in snap:
                part.create_dataset(key, data=np.asarray(snap[key]))
        part.create_dataset("ParticleIDs", data=np.arange(n, dtype=np.uint64))
    return buf.getbuffer()


def write_snapshot(path, snap, box_size=None, extra=()):
    """Write one snapshot atomically (OutputError if it cannot be written)."""
    data = snapshot_bytes(snap, box_size, extra)
    return write_atomically(path, lambda fh: fh.write(data))


def read_snapshot(path, fail=None):
    """The snapshot dict back (keys as in FIELDS, plus any extra datasets).

    ``fail(problem)`` builds the error for a file that is not a snapshot: not a
    regular file, not HDF5, without Header/Time or x, v, m, h, or too large."""
    import h5py

    from lagrange2c.errors import StateError

    fail = fail or (lambda problem: StateError(f"{path}: {problem}"))
    names = {v: k for k, v in FIELDS.items()}
    with open_input(path, "snapshot", fail) as fh:
        if fh.read(len(_HDF5_MAGIC)) != _HDF5_MAGIC:
            raise fail("not an HDF5 file")
        fh.seek(0)
        try:
            with h5py.File(fh, "r") as f:
                if "Header" not in f or "Time" not in f["Header"].attrs:
                    raise fail("no Header/Time attribute: not a lagrange2c/GADGET snapshot")
                part = f.get("PartType0")
                if not isinstance(part, h5py.Group):
                    raise fail("no PartType0 group: not a lagrange2c/GADGET snapshot")
                datasets = {names.get(k, k): ds for k, ds in part.items()
                            if k != "ParticleIDs" and isinstance(ds, h5py.Dataset)}
                missing = [FIELDS[k] for k in REQUIRED if k not in datasets]
                if missing:
                    raise fail(f"PartType0 lacks {', '.join(missing)}")
                need = sum(math.prod(ds.shape) * ds.dtype.itemsize for ds in datasets.values())
                if need > memory_budget() // 4:
                    raise fail(f"its datasets need {need / 2**30:.3g} GiB, more than the "
                               f"memory budget")
                snap = {"t": float(f["Header"].attrs["Time"])}
                for key, ds in datasets.items():
                    if ds.dtype.kind not in "fiub":
                        raise fail(f"dataset {ds.name} has dtype {ds.dtype}, not numbers")
                    snap[key] = ds[()]
        except (OSError, KeyError, ValueError, TypeError) as exc:
            raise fail(f"not a readable HDF5 snapshot ({exc})") from None
    n = len(snap["m"]) if np.ndim(snap["m"]) == 1 else -1
    bad = [k for k, a in snap.items() if k != "t" and (np.ndim(a) not in (1, 2) or len(a) != n)]
    if n < 1 or bad:
        raise fail(f"dataset(s) {', '.join(sorted(bad)) or 'Masses'} do not have one "
                   "row per particle")
    return snap


def snapshot_initial(path, fail):
    """Initial conditions from a snapshot: checked and read now, so a bad file is an
    error before anything is compiled; ``initial(n)`` ignores n (the file fixes it)."""
    snap = read_snapshot(path, fail=lambda problem: fail(f"{path}: {problem}"))
    state = {k: v for k, v in snap.items() if k not in ("t", "rho", "pressure", "u", "a")}

    def initial(n):
        return {k: np.array(v) for k, v in state.items()}
    return initial
