"""120 steps on 2 ranks against the serial run: how far the trajectories part, and
whether momentum and energy are kept as in serial (skipped without mpi4py and mpiexec).

The first steps agree to round-off (tests/test_mpi.py); after that the sums taken in
another order let the runs part, slowly: the bound below is the one measured here
(``BOUND``, with a margin of about 30x), not a guess.  The totals are the independent
oracle: the leapfrog conserves momentum to round-off on any number of ranks, and the
energy error of 120 steps is the integrator's, which must not depend on the ranks.
"""

from __future__ import annotations

import os
import pickle
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve()
ROOT = HERE.parent.parent
sys.path.insert(0, str(HERE.parent))

STEPS = 120
#: name: (scene, resolution); h solved to 1e-14 as in tests/test_mpi.py
CASES = {"sod": ("sod", 40), "kelvin_helmholtz": ("kelvin_helmholtz", 12), "wave": ("sound_wave_2d", 12),
         "sedov": ("sedov_2d", 24)}
TOLERANCE = 1e-14
#: measured after 120 steps on 2 ranks (the largest of x, v, rho, h, each relative to
#: its largest value): sod 1.5e-14 (v), kelvin_helmholtz 7.0e-11 (v, the shear layer
#: amplifies round-off), the sound wave 0 (fixed h: the same sums bit for bit), Sedov
#: 6.0e-15 (v, after 6 re-cuts and 28 particles migrated); the bounds are 30-100x
#: that (a re-cut, which depends on measured times, changes the order of the sums)
BOUND = {"sod": 1e-12, "kelvin_helmholtz": 3e-9, "wave": 1e-12, "sedov": 1e-12}
KEYS = ("x", "v", "rho", "h")


def trajectory(advance, state):
    """The end state and each step's totals of ``STEPS`` steps, one a call."""
    totals = []
    for _ in range(STEPS):
        advance()
        s = state()
        if s is not None:
            totals.append((float(s["total_energy"]), np.asarray(s["total_momentum"], float)))
    return (None if s is None else {k: np.asarray(s[k]) for k in KEYS}), totals


def script(work: Path):
    """Under mpiexec -n 2: each case's steps; rank 0 writes them."""
    from mpi4py import MPI

    from lagrange2c.parallel.integrator import DistributedIntegrator
    from lagrange2c.parallel.runner import compiled_from
    from lagrange2c.run.jit import BuildOptions

    comm = MPI.COMM_WORLD

    def abort_all(kind, value, trace):  # (a rank that fails must not leave the others waiting)
        sys.__excepthook__(kind, value, trace)
        comm.Abort(1)

    sys.excepthook = abort_all
    results = {}
    for name, (eqs, source, cols, courant) in pickle.loads((work / "inputs.pickle").read_bytes()).items():
        dist = DistributedIntegrator(comm, compiled_from(eqs, "", BuildOptions(), source),
                                     cols if comm.rank == 0 else None, threads=1,
                                     h_tolerance=TOLERANCE, courant=courant)
        dist.advance(0.0)
        results[name] = trajectory(lambda: dist.advance(1e30, 1), dist.state)
        stats = dist.stats()
        if comm.rank == 0:
            results[name] += (stats,)
    if comm.rank == 0:
        (work / "out.pickle").write_bytes(pickle.dumps(results))


# ---------------------------------------------------------------------------- tests

mpi4py = pytest.importorskip("mpi4py", reason="the mpi extra is not installed")
if shutil.which("mpiexec") is None:
    pytest.skip("no mpiexec on PATH", allow_module_level=True)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    from test_mpi import columns

    from lagrange2c.run.runtime import Integrator
    from lagrange2c.simulate.driver import scene_model
    from lagrange2c.simulate.scenes import get

    work = tmp_path_factory.mktemp("mpi_long")
    inputs, reference = {}, {}
    for name, (scene_name, n) in CASES.items():
        scene = get(scene_name)
        state = scene.initial(n)
        model = scene_model(scene, state)
        cols = columns(state, model, 1.0)
        integ = Integrator(model.compiled, cols, threads=1, h_tolerance=TOLERANCE, courant=scene.courant)
        integ.advance(0.0)
        reference[name] = trajectory(lambda: integ.advance(1e30, 1), integ.state)
        inputs[name] = (model.equations, model.source, cols, scene.courant)
    (work / "inputs.pickle").write_bytes(pickle.dumps(inputs))
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    start = time.perf_counter()
    proc = subprocess.run(["mpiexec", "-n", "2", sys.executable, str(HERE), str(work)],
                          capture_output=True, text=True, timeout=300, env=env, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    print(f"mpiexec -n 2, {STEPS} steps: {time.perf_counter() - start:.1f} s")
    return reference, pickle.loads((work / "out.pickle").read_bytes())


def parting(ref_end, got_end):
    return {k: float(np.abs(got_end[k] - ref_end[k]).max() / np.abs(ref_end[k]).max()) for k in KEYS}


@pytest.mark.slow  # the serial and the 2-rank runs of 120 steps: ~100 s on the shared machine
@pytest.mark.parametrize("case", list(CASES))
def test_after_120_steps_on_2_ranks_the_trajectories_stay_within_the_measured_bound(runs, case):
    reference, out = runs
    (ref_end, _), (got_end, _, stats) = reference[case], out[case]
    parted = parting(ref_end, got_end)
    assert max(parted.values()) <= BOUND[case], parted
    assert min(r["particles"] for r in stats["decomposition"]["per_rank"]) > 0  # (both ranks worked)


@pytest.mark.slow
@pytest.mark.parametrize("case", ["kelvin_helmholtz", "sedov"])
def test_particles_that_drift_across_a_cut_migrate_to_its_owner_and_the_run_still_matches(runs, case):
    """The shear layer and the blast move particles across the cuts (87 and 28 of them
    in 120 steps when measured); the bound above holds after they moved."""
    assert runs[1][case][2]["decomposition"]["migrated"] > 0


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_momentum_and_energy_over_120_steps_on_2_ranks_change_as_in_serial(runs, case):
    reference, out = runs
    ref, got = reference[case][1], out[case][1]
    e0 = ref[0][0]
    ref_drift = max(abs(e - e0) for e, _ in ref)
    assert ref_drift > 0  # (the integrator's own error: what the ranks must not change)
    for (ref_e, ref_p), (got_e, got_p) in zip(ref, got):
        assert abs((got_e - got[0][0]) - (ref_e - e0)) <= 1e-3 * ref_drift + 1e-13 * abs(e0)
        assert np.abs(got_p - got[0][1]).max() <= 1e-12 * max(1.0, np.abs(ref_p).max())
        assert np.abs(ref_p - ref[0][1]).max() <= 1e-12 * max(1.0, np.abs(ref_p).max())


if __name__ == "__main__":
    script(Path(sys.argv[1]))
