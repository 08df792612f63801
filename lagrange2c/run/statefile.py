"""Reading a particle state file (``IN.npz`` of ``lagrange2c eval``).

A state file is user input: nothing in it is unpickled, and the shapes in every
array header are checked against a memory budget before any array is read, so a
header claiming 10^12 rows is one error line, not a 14 TiB allocation.

Dtypes: the contract is float64 (either byte order; ``fixed`` may be bool).
Anything else (float32, int, longdouble...) is refused with the array's name
rather than converted: a silent conversion hides a host writing the wrong type,
and longdouble cannot be converted exactly.
"""

from __future__ import annotations

import math
import zipfile

import numpy as np

from lagrange2c.errors import Lagrange2cError, StateError
from lagrange2c.fileio import memory_budget, open_input

MAX_ARRAYS = 256  # far above x, v, m, h and a model's fields; bounds the zip directory
_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")


def _header(member, name, fail):
    """(shape, dtype) from the .npy header of a zip member, without reading its data."""
    fmt = np.lib.format
    try:
        version = fmt.read_magic(member)
        if version == (1, 0):
            shape, _, dtype = fmt.read_array_header_1_0(member)
        elif version == (2, 0):
            shape, _, dtype = fmt.read_array_header_2_0(member)
        else:
            raise ValueError(f"unsupported .npy format version {version}")
    except (ValueError, EOFError, SyntaxError, OSError, zipfile.BadZipFile) as exc:
        raise fail(f"array '{name}': not a readable .npy header ({exc})") from None
    return shape, dtype


def _allowed(name, dtype):
    if name == "fixed" and dtype == np.bool_:
        return True
    return dtype.kind == "f" and dtype.itemsize == 8


def read_npz(fh, fail, budget=None):
    """{name: array} from an open .npz file; ``fail(problem)`` builds the error."""
    start = fh.read(6)
    fh.seek(0)
    if start.startswith(b"\x93NUMPY"):
        raise fail("a single .npy array, not an .npz archive of named arrays "
                   "(write it with numpy.savez(path, x=..., v=..., m=..., h=...))")
    if start[:4] not in _ZIP_MAGIC:
        raise fail("not an .npz archive (a zip of .npy arrays saved by numpy.savez)")
    budget = memory_budget() // 4 if budget is None else budget  # eval allocates outputs too
    try:
        with zipfile.ZipFile(fh) as archive:
            infos = [i for i in archive.infolist() if i.filename.endswith(".npy")]
            if len(infos) > MAX_ARRAYS:
                raise fail(f"{len(infos)} arrays, more than the limit of {MAX_ARRAYS}")
            headers, total = {}, 0
            for info in infos:
                name = info.filename[:-4]
                with archive.open(info) as member:
                    shape, dtype = _header(member, name, fail)
                if dtype.hasobject or not _allowed(name, dtype):
                    raise fail(f"array '{name}' has dtype {dtype}, expected float64"
                               + (" (Python objects are never unpickled)"
                                  if dtype.hasobject else ""))
                nbytes = math.prod(shape) * dtype.itemsize
                if nbytes > info.file_size:  # the header claims more data than is stored
                    raise fail(f"array '{name}': its header claims shape {shape} "
                               f"({nbytes} bytes) but {info.file_size} bytes are stored")
                total += nbytes
                if total > budget:
                    raise fail(f"the arrays need {total / 2**30:.1f} GiB, more than the "
                               f"memory budget of {budget / 2**30:.1f} GiB")
                headers[name] = info
            arrays = {}
            for name, info in headers.items():
                with archive.open(info) as member:
                    arrays[name] = np.lib.format.read_array(member, allow_pickle=False)
    except Lagrange2cError:
        raise  # (a ValueError too: not to be rewrapped below)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, ValueError, OSError,
            NotImplementedError) as exc:
        raise fail(f"truncated or corrupt .npz archive ({exc})") from None
    return arrays


def load_state_file(path, model):
    """Read IN.npz (x, v, m, h and declared fields) with one clear error per problem."""
    from lagrange2c.run.runtime import particle_state

    def fail(problem):
        return StateError(f"{path}: {problem}")

    with open_input(path, "state", fail) as fh:
        arrays = read_npz(fh, fail)
    missing = [k for k in ("x", "v", "m", "h") if k not in arrays]
    if missing:
        raise fail(f"missing array(s) {', '.join(missing)}")
    fields = {k: arrays[k] for k in arrays if k not in ("x", "v", "m", "h")}
    return particle_state(model.equations, arrays["x"], arrays["v"], arrays["m"],
                          arrays["h"], fields, where=f"{path}: ")
