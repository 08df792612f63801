"""The MPI host in C (examples/mpi_host/host_mpi.c), built with mpicc and run with
``mpiexec -n 2``, against the serial evaluation of the same state (the C's cell list,
which the Python runner matches to 1e-12 in tests/test_mpi.py): the protocol of
docs/embedding.md, written against the header's macro lists and run-time queries.
Skipped without mpicc or mpiexec."""

from __future__ import annotations

import os
import shutil
import subprocess

import numpy as np
import pytest
from conftest import ROOT, example

from lagrange2c.api import load
from lagrange2c.parallel.fields import ghost_fields
from lagrange2c.run.runtime import particle_state

HOST = ROOT / "examples" / "mpi_host" / "host_mpi.c"
MODEL = "periodic_polytrope_2d"  # adaptive h, periodic on both axes: ghosts across the wrap too

pytestmark = pytest.mark.skipif(shutil.which("mpicc") is None or shutil.which("mpiexec") is None,
                                reason="no mpicc or mpiexec on PATH")


def lattice(eqs, side=12, seed=3):
    rng = np.random.default_rng(seed)
    lower, size = np.array(eqs.box_lower), np.array(eqs.box_size)
    dx = size / side
    grid = np.stack(np.meshgrid(*[np.arange(side)] * 2, indexing="ij"), -1).reshape(-1, 2)
    x = lower + (grid + 0.5 + 0.1 * rng.standard_normal(grid.shape)) * dx
    v = 0.1 * rng.standard_normal(grid.shape)
    n = len(x)
    return x, v, np.full(n, np.prod(dx)) * (1 + 0.1 * rng.random(n)), np.full(n, 1.3 * dx[0])


def test_the_c_mpi_host_on_2_ranks_evaluates_as_the_serial_run_to_1e_12(tmp_path):
    model = load(example(MODEL))
    eqs = model.equations
    model.write_c(tmp_path)
    flags = ["-std=c99", "-Wall", "-Wextra", "-Wshadow", "-Werror", "-pedantic", "-O0"]  # (-O0: compiles 4x faster)
    subprocess.run(["mpicc", *flags, f"-I{ROOT / 'examples' / 'embed'}", f"-I{tmp_path}",
                    f"-DMODEL_NAME={MODEL}", f"-DMODEL_UPPER={MODEL.upper()}", str(HOST),
                    str(tmp_path / f"{MODEL}.c"), "-lm", "-o", str(tmp_path / "host_mpi")],
                   check=True, capture_output=True, timeout=120)
    cols = particle_state(eqs, *lattice(eqs))
    n = len(cols["m"])
    inputs = ghost_fields(eqs).inputs  # (the order of NAME_GHOST_INPUTS)
    np.concatenate([[float(n)]] + [cols[k] for k in inputs]).tofile(tmp_path / "in.bin")
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.run(["mpiexec", "-n", "2", str(tmp_path / "host_mpi"), str(tmp_path / "in.bin"),
                           str(tmp_path / "out.bin")], capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert f"{n} particles on 2 ranks" in proc.stdout
    names = [a.name for a in eqs.arrays if a.role != "work"]  # (the order of NAME_ARRAYS)
    got = dict(zip(names, np.fromfile(tmp_path / "out.bin").reshape(len(names), n)))
    ref = model.compiled.evaluate_columns(cols, threads=1, h_tolerance=1e-14)
    c2_h = float(np.max(ref["pressure"] / ref["rho"]) / np.min(ref["h"]))  # (the size of a)
    for key in ("rho", "h", "omega", "pressure", "ax", "ay", "du_dt", "drho_dt"):
        size = max(float(np.abs(ref[key]).max()), c2_h if key in ("ax", "ay") else 0.0)
        assert np.abs(got[key] - ref[key]).max() <= 1e-12 * size, key
    assert not np.allclose(ref["h"], cols["h"])  # (the solve moved h: the halo had to hold it)
