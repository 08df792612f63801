"""HDF5 snapshots in the GADGET/SWIFT layout (``Header`` attributes, ``PartType0/``)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

FIELDS = {  # snapshot key -> dataset name in PartType0
    "x": "Coordinates", "v": "Velocities", "m": "Masses", "rho": "Density",
    "h": "SmoothingLength", "u": "InternalEnergy", "pressure": "Pressure", "a": "Accelerations",
}


def write_snapshot(path, snap, box_size=None, extra=()):
    """Write one snapshot atomically (a temporary file renamed into place)."""
    import h5py

    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        with h5py.File(tmp, "w") as f:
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
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def read_snapshot(path):
    """The snapshot dict back (keys as in FIELDS, plus any extra datasets)."""
    import h5py

    names = {v: k for k, v in FIELDS.items()}
    with h5py.File(path, "r") as f:
        snap = {"t": float(f["Header"].attrs["Time"])}
        for name, ds in f["PartType0"].items():
            if name != "ParticleIDs":
                snap[names.get(name, name)] = ds[()]
    return snap
