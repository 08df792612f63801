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
from lagrange2c.simulate.snapshot_layout import (
    FIELDS,
    N_TYPES,
    OLD_NAMES,
    VECTORS,
    Layout,
    fixed_bytes,
    metadata_groups,
    unit_attributes,
)

REQUIRED = ("x", "v", "m", "h")  # what initial conditions need
_HDF5_MAGIC = b"\x89HDF\r\n\x1a\n"
RUN_STATE = {"steps": "Steps", "dt_estimate": "TimeStepEstimate"}  # the clock, for a restart


def _per_particle(snap, n):
    """The snapshot's arrays with one row per particle (not t, steps or the totals)."""
    return {k: np.asarray(v) for k, v in snap.items()
            if k not in RUN_STATE and k != "t" and not k.startswith("total_")
            and np.ndim(v) in (1, 2) and len(v) == n}


def snapshot_bytes(snap, layout=None):
    """One snapshot as the bytes of an HDF5 file (a view: no copy of a large one).

    SWIFT's layout (see :mod:`lagrange2c.simulate.snapshot_layout`): 3-column vectors, the
    box's lower corner at 0 with the shift in Header/Shift as SWIFT records an IC
    shift (x = Coordinates - Shift), every per-particle array (a restart's inputs
    among them) under SWIFT's plural names.

    Measured for 10^6 particles in 3D (128 MB): 0.8-1.0 s built in memory and
    written, against 0.07-0.35 s for h5py writing the file itself on this shared
    machine; the price of a full disk being one clean error."""
    import h5py

    from lagrange2c import __version__

    x = np.asarray(snap["x"], dtype=float)
    n, d = x.shape
    layout = layout or Layout(d)
    lower, size = layout.box(x)
    buf = io.BytesIO()
    with h5py.File(buf, "w") as f:
        header = f.create_group("Header")
        counts = np.zeros(N_TYPES, np.uint64)
        counts[0] = n
        for name, value in (
                ("Time", np.array([float(snap["t"])])), ("Dimension", np.array([d], np.int32)),
                ("BoxSize", _pad(size, 1.0)), ("Shift", _pad(-lower, 0.0)),
                ("NumPart_ThisFile", counts), ("NumPart_Total", counts),
                ("NumPart_Total_HighWord", np.zeros(N_TYPES, np.uint64)),
                ("MassTable", np.zeros(N_TYPES)), ("NumFilesPerSnapshot", np.array([1], np.int32)),
                ("Redshift", np.array([0.0])), ("Scale-factor", np.array([1.0])),
                ("Flag_Entropy_ICs", np.zeros(N_TYPES, np.uint32)),
                ("Code", fixed_bytes("SWIFT")),  # the layout: yt picks its reader by it
                ("OutputType", fixed_bytes("FullVolume"))):
            header.attrs[name] = value
        for key, name in RUN_STATE.items():
            if key in snap:
                header.attrs[name] = np.array([snap[key]])
        metadata_groups(f, layout, __version__)
        part = f.create_group("PartType0")
        for key, values in _per_particle(snap, n).items():
            if key == "x":
                values = x - lower
            if key in VECTORS:
                values = np.hstack([values, np.zeros((n, 3 - d))])
            if values.dtype == bool:
                values = values.astype(np.int8)
            ds = part.create_dataset(FIELDS[key][0] if key in FIELDS else key, data=values)
            for attr, value in unit_attributes(key, d).items():
                ds.attrs[attr] = value
        ids = part.create_dataset("ParticleIDs", data=np.arange(1, n + 1, dtype=np.uint64))
        ids.attrs.update(unit_attributes("ParticleIDs", d, "Particle numbers from 1, in the "
                                         "order of the initial state"))
    return buf.getbuffer()


def _pad(values, fill):
    return np.concatenate([np.asarray(values, dtype=float), np.full(3 - len(values), fill)])


def write_snapshot(path, snap, layout=None):
    """Write one snapshot atomically (OutputError if it cannot be written)."""
    data = snapshot_bytes(snap, layout)
    return write_atomically(path, lambda fh: fh.write(data))


def read_snapshot(path, fail=None):
    """The snapshot dict back: keys as in snapshot_layout.FIELDS (x, v, m, h, rho, ...),
    any other dataset by its name, t and the run's clock (steps, dt_estimate) where
    recorded.  Reads this layout and the project's older one (singular names,
    d-column vectors, no shift).

    ``fail(problem)`` builds the error for a file that is not a snapshot: not a
    regular file, not HDF5, without Header/Time or x, v, m, h, or too large."""
    import h5py

    from lagrange2c.errors import Lagrange2cError, StateError

    fail = fail or (lambda problem: StateError(f"{path}: {problem}"))
    names = {v[0]: k for k, v in FIELDS.items()} | OLD_NAMES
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
                missing = [FIELDS[k][0] for k in REQUIRED if k not in datasets]
                if missing:
                    raise fail(f"PartType0 lacks {', '.join(missing)}")
                need = sum(math.prod(ds.shape) * ds.dtype.itemsize for ds in datasets.values())
                if need > memory_budget() // 4:
                    raise fail(f"its datasets need {need / 2**30:.3g} GiB, more than the "
                               f"memory budget")
                attrs = f["Header"].attrs
                snap = {"t": float(np.ravel(attrs["Time"])[0])}
                for key, name in RUN_STATE.items():
                    if name in attrs:
                        snap[key] = np.ravel(attrs[name])[0].item()
                for key, ds in datasets.items():
                    if ds.dtype.kind not in "fiub":
                        raise fail(f"dataset {ds.name} has dtype {ds.dtype}, not numbers")
                    snap[key] = ds[()]
                shift = np.ravel(attrs["Shift"]) if "Shift" in attrs else None
                d = int(np.ravel(attrs["Dimension"])[0]) if "Dimension" in attrs else None
        except Lagrange2cError:
            raise  # (a ValueError too: not to be rewrapped below)
        except (OSError, KeyError, ValueError, TypeError) as exc:
            raise fail(f"not a readable HDF5 snapshot ({exc})") from None
    n = len(snap["m"]) if np.ndim(snap["m"]) == 1 else -1
    bad = [k for k, a in _rows(snap).items() if np.ndim(a) not in (1, 2) or len(a) != n]
    if n < 1 or bad:
        raise fail(f"dataset(s) {', '.join(sorted(bad)) or 'Masses'} do not have one "
                   "row per particle")
    return _unpad(snap, d, shift, fail)


def _rows(snap):
    return {k: a for k, a in snap.items() if k != "t" and k not in RUN_STATE}


def _unpad(snap, d, shift, fail):
    """Vectors back to d columns and positions back to the model's frame."""
    d = d or np.shape(snap["x"])[-1]
    if not 1 <= d <= 3 or np.ndim(snap["x"]) != 2 or np.shape(snap["x"])[1] < d:
        raise fail(f"Coordinates of shape {np.shape(snap['x'])} in a {d}D snapshot")
    for key in VECTORS:
        if key in snap and np.ndim(snap[key]) == 2:
            snap[key] = np.ascontiguousarray(snap[key][:, :d])
    if shift is not None:
        snap["x"] = snap["x"] - shift[:d]
    if "fixed" in snap:
        snap["fixed"] = snap["fixed"] != 0
    return snap


def read_initial_conditions(path, fail):
    """A state to start a run from: a snapshot (this layout, the older one, or a
    user's file in it) or an .npz of x (N, d), v (N, d), m (N,), h (N,) and the
    model's fields, float64 (``fixed`` may be bool), as ``lagrange2c eval`` reads."""
    from lagrange2c.run.statefile import read_npz

    with open_input(path, "initial conditions", fail) as fh:
        start = fh.read(len(_HDF5_MAGIC))
        fh.seek(0)
        if start != _HDF5_MAGIC and start[:2] != b"PK":
            raise fail("not an HDF5 file or an .npz archive (numpy.savez) of initial "
                       "conditions")
        snap = None if start == _HDF5_MAGIC else read_npz(fh, fail)
    if snap is None:
        return read_snapshot(path, fail)
    missing = [k for k in REQUIRED if k not in snap]
    if missing:
        raise fail(f"missing array(s) {', '.join(missing)} (an .npz of initial conditions "
                   "holds x, v, m, h and the model's fields)")
    snap["x"], snap["v"] = (np.atleast_2d(snap[k].T).T for k in ("x", "v"))  # (N,) in 1D
    n = len(snap["m"]) if np.ndim(snap["m"]) == 1 else -1
    bad = [k for k, a in snap.items() if np.ndim(a) not in (1, 2) or len(a) != n]
    if n < 1 or bad:
        raise fail(f"array(s) {', '.join(sorted(bad)) or 'm'} do not have one row per particle")
    snap["t"] = 0.0
    return snap


def snapshot_initial(path, fail):
    """Initial conditions from a file (:func:`read_initial_conditions`): checked and read
    now, so a bad file is an error before anything is compiled; ``initial(n)``
    ignores n (the file fixes it).  A snapshot's t and clock are kept: a run from
    one of the tool's snapshots is a restart."""
    snap = read_initial_conditions(path, fail=lambda problem: fail(f"{path}: {problem}"))

    def initial(n):
        return {k: np.array(v) for k, v in snap.items()}
    return initial
