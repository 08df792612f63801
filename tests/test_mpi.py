"""Distributed runs on MPI against the serial run (skipped without mpi4py and mpiexec).

The serial reference is the C's own step loop (``Integrator``, the cell list); the
distributed runs are ``mpiexec -n 1/2/3/4`` (3 and 4 oversubscribe the 2 cores) of
this file as a script, the two-stage subset API on the C's cell list over locals and
ghosts with the halo exchange between the stages, the same steps one call at a time.  Per-step outputs must agree to 1e-12 relative.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import os
import pickle
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.xdist_group("test_mpi")  # one worker builds the module's mpiexec launch once

HERE = Path(__file__).resolve()
ROOT = HERE.parent.parent
STEPS = 5
RANKS = (1, 2, 3, 4)  # (3 and 4 oversubscribe the 2 cores)
KEYS = ("x", "v", "rho", "h", "a")
# name: (scene, resolution, h scale of the initial guess, h tolerance).  Adaptive h is
# solved to 1e-14: at the default 1e-10 the round-off of a sum taken in another order
# can decide whether Newton takes one more step, which moves h by up to 1e-10.
CASES = {
    # the default sod's reconstructed viscosity reads a gradient of the force stage at j:
    # a halo two kernels deep, the inner layer's gradients computed where they are held
    "sod": ("sod", 40, 1.0, 1e-14),
    "wave": ("sound_wave_2d", 12, 1.0, None),
    "kelvin_helmholtz": ("kelvin_helmholtz", 12, 1.0, 1e-14),  # (its switch: alpha evolves)
    # the initial guess of h half the solution: every solve ends outside the halo the
    # lists were built for, across rank boundaries, and the halo must widen
    "sedov_widening": ("sedov_2d", 12, 0.5, 1e-14),
}
FAULT_ID = 7
# runs of the CLI's path (run_scene, on 2 ranks) from initial conditions with one bad
# particle, the last on the Hilbert curve (the last rank's): "nan", a velocity of 1e300
# (the kinetic energy overflows: the initial state fails); "heavy", a million times the
# mass (its h does not converge: the initial state fails); "collapse", 1e30 in mass
# (its neighbours' first step collapses: the run fails after its first snapshot).  The
# wave's derivation is cheap (the default run's launch); Sod's has an adaptive h.
RUN_FAULTS = {"nan": ("sound_wave_2d", 12, "v", lambda old: 1e300),
              "heavy": ("sod", 40, "m", lambda old: old * 1e6),
              "collapse": ("sound_wave_2d", 12, "m", lambda old: 1e30)}
IN_LAUNCH_FAULTS = ("nan", "collapse")
SLOW_SECONDS = 0.01
RECUT_STEPS = 12  # (a cut waits lagrange2c.parallel.integrator.RECUT_INTERVAL = 10 steps)


def columns(state, model, h_scale):
    """The initial columns run_scene would make (alpha of a switch at its maximum)."""
    from lagrange2c.run.runtime import particle_state

    eqs = model.equations
    names = {a.name for a in eqs.arrays}
    fields = {k: np.asarray(v, float) for k, v in state.items() if k in names and k not in "xvmh"}
    if "alpha" in names and "alpha" not in fields:
        fields["alpha"] = np.full(len(state["m"]), float(model.spec.simulation.dissipation.switch_alpha_max))
    return particle_state(eqs, state["x"], state["v"], state["m"], np.asarray(state["h"]) * h_scale,
                          fields)


def record(states):
    return {f"{k}_{i}": np.asarray(s[k]) for i, s in enumerate(states) for k in KEYS + ("sound_speed", "total_energy", "total_momentum")}


# ---------------------------------------------------------------------------- script


def faulty_state(fault: str):
    """(the built-in scene, its initial state with one bad particle, that particle's
    index: the last along the curve, on the last rank)."""
    from lagrange2c.parallel.curve import Frame
    from lagrange2c.simulate.driver import scene_model
    from lagrange2c.simulate.scenes import get

    base, n, key, bad = RUN_FAULTS[fault]
    scene = get(base)
    state = {k: np.array(v) for k, v in scene.initial(n).items() if np.ndim(v) > 0}
    eqs = scene_model(scene, state).interface  # (periodic: the curve's frame is the box)
    last = int(np.argmax(Frame(eqs.box_lower, eqs.box_size).keys(state["x"])))
    state[key][last] = bad(state[key][last])
    return scene, state, last


def faulty_scene(fault: str):
    """(the scene starting from the faulty state, without plots (2 s), the bad index)."""
    scene, state, last = faulty_state(fault)
    return dataclasses.replace(scene, initial=lambda n: {k: v.copy() for k, v in state.items()},
                               plot=None), last


def fault_scene(work: Path, fault: str) -> tuple[Path, int]:
    """A scene file starting from .npz initial conditions with the faulty state."""
    scene, state, last = faulty_state(fault)
    np.savez(work / f"{fault}.npz", **state)
    path = work / f"{fault}.toml"
    path.write_text(f'[scene]\nbase = "{scene.name}"\nsnapshot = "{fault}.npz"\n')
    return path, last


def run_outcome(run, scene, out: Path):
    """What ``run`` (run_scene, or its distributed form) of ``scene`` leaves: (its
    error or its summary's failure, the files in ``out`` or None if there is none)."""
    from lagrange2c.errors import Lagrange2cError

    try:
        result = run(scene, out=out, threads=1).get("failed")
    except Lagrange2cError as exc:
        result = str(exc)
    return result, sorted(f.name for f in out.iterdir()) if out.exists() else None


def run_faults(world, work: Path):
    """The faulty scenes through the CLI's runner on the first 2 ranks."""
    from mpi4py import MPI

    from lagrange2c.parallel.runner import run_scene_distributed

    comm = world.Split(0 if world.rank < 2 else MPI.UNDEFINED, world.rank)
    if comm != MPI.COMM_NULL:
        run = functools.partial(run_scene_distributed, comm)
        got = {fault: run_outcome(run, faulty_scene(fault)[0] if comm.rank == 0 else None, work / f"run_{fault}")
               for fault in IN_LAUNCH_FAULTS}
        got = comm.gather(got, root=0)
        if comm.rank == 0:
            (work / "faults.pickle").write_bytes(pickle.dumps(got))
        comm.Free()


def script(work: Path):
    """Under mpiexec -n 4: the cases on the first 1, 2, 3 and 4 ranks in turn (one launch:
    the imports are most of a launch's time); rank 0 of each writes the results."""
    from mpi4py import MPI

    from lagrange2c.parallel.runner import compiled_from
    from lagrange2c.run.jit import BuildOptions

    world = MPI.COMM_WORLD

    def abort_all(kind, value, trace):  # (a rank that fails must not leave the others waiting)
        sys.__excepthook__(kind, value, trace)
        world.Abort(1)

    sys.excepthook = abort_all
    inputs = pickle.loads((work / "inputs.pickle").read_bytes())  # (written by this test)
    compiled = {name: compiled_from(eqs, "", BuildOptions(), source)
                for name, (eqs, source, *_) in inputs.items()}
    for ranks in range(1, world.size + 1):
        comm = world.Split(0 if world.rank < ranks else MPI.UNDEFINED, world.rank)
        if comm != MPI.COMM_NULL:
            results = run_cases(comm, inputs, compiled)
            if comm.rank == 0:
                (work / f"out_{ranks}.pickle").write_bytes(pickle.dumps(results))
            comm.Free()
        idle_barrier(world)
    run_faults(world, work)
    idle_barrier(world)


def idle_barrier(world):
    """A barrier the waiting ranks sleep in: MPICH's blocking one spins, and the ranks
    left out of a case (3 of 4 for the 1-rank runs) took the 2 cores from those in it."""
    request = world.Ibarrier()
    while not request.Test():
        time.sleep(0.002)


def run_cases(comm, inputs, compiled):
    """Each case's steps, then a fault: one rank's particle turns NaN."""
    from lagrange2c.errors import EvaluationError
    from lagrange2c.parallel.integrator import DistributedIntegrator

    results = {}
    for name, (_, _, cols, courant, tol) in inputs.items():
        dist = DistributedIntegrator(comm, compiled[name], cols if comm.rank == 0 else None, threads=1,
                                     h_tolerance=tol, courant=courant)
        dist.advance(0.0)
        states = []
        for _ in range(STEPS):
            dist.advance(1e30, 1)
            states.append(dist.state())
        stats = dist.stats()
        if comm.rank == 0:
            results[name] = (record(states), stats, dist.widenings)
    # a re-cut: rank 0's C calls made slower, so that it holds too much of the work
    _, _, cols, courant, tol = inputs["sod"]
    dist = DistributedIntegrator(comm, compiled["sod"], cols if comm.rank == 0 else None, threads=1,
                                 h_tolerance=tol, courant=courant)
    if comm.rank == 0 and comm.size > 1:
        slowed(dist.stages, SLOW_SECONDS)
    dist.advance(0.0)
    before = dist.comm.gather(dist.n_local, root=0)
    dist.advance(1e30, RECUT_STEPS)
    state, stats = dist.state(), dist.stats()
    if comm.rank == 0:
        results["recut"] = (record([state]), stats, before)
    dist = DistributedIntegrator(comm, compiled["sod"], cols if comm.rank == 0 else None, threads=1,
                                 courant=courant)
    dist.advance(0.0)
    dist.advance(1e30, 1)
    dist.local["vx"][dist.ids == FAULT_ID] = np.nan
    try:
        dist.advance(1e30, 1)
        message = None
    except EvaluationError as exc:
        message = str(exc)
    messages = comm.gather(message, root=0)
    if comm.rank == 0:
        results["fault"] = messages
    # h not converged: a particle a million times heavier than its neighbours has no h
    # with h = eta m/rho (its own kernel's share dominates rho); serial: the same code 8
    dist = DistributedIntegrator(comm, compiled["sod"], cols if comm.rank == 0 else None, threads=1,
                                 courant=courant)
    dist.advance(0.0)
    dist.advance(1e30, 1)
    dist.local["m"][dist.ids == FAULT_ID] *= 1e6
    try:
        dist.advance(1e30, 1)
        message = None
    except EvaluationError as exc:
        message = str(exc)
    messages = comm.gather(message, root=0)
    if comm.rank == 0:
        results["fault_h"] = messages
    return results


def slowed(stages, seconds):
    """``stages`` with every C call ``seconds`` longer (a rank on a slower core, or one
    whose particles cost more)."""
    run = stages.run

    def slow_run(*args, **kwargs):
        time.sleep(seconds)
        return run(*args, **kwargs)

    stages.run = slow_run


# ---------------------------------------------------------------------------- tests

mpi4py = pytest.importorskip("mpi4py", reason="the mpi extra is not installed")
if shutil.which("mpiexec") is None:
    pytest.skip("no mpiexec on PATH", allow_module_level=True)


def serial(model, cols, courant, tol, steps=STEPS, per_call=1):
    """The C's own step loop (its cell list), ``per_call`` steps a call."""
    from lagrange2c.run.runtime import Integrator

    integ = Integrator(model.compiled, cols, threads=1, h_tolerance=tol, courant=courant)
    integ.advance(0.0)
    states = []
    for _ in range(steps // per_call):
        integ.advance(1e30, per_call)
        states.append(integ.state())
    return record(states)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    from lagrange2c.simulate.driver import scene_model
    from lagrange2c.simulate.scenes import get

    work = tmp_path_factory.mktemp("mpi")
    inputs, reference, reordered = {}, {}, {}
    for name, (scene_name, n, h_scale, tol) in CASES.items():
        scene = get(scene_name)
        state = scene.initial(n)
        model = scene_model(scene, state)
        cols = columns(state, model, h_scale)
        reference[name] = serial(model, cols, scene.courant, tol)  # (the Integrator copies cols)
        # the serial run again on the particles in reverse order: its sums run in another
        # order, which is all that the ranks change
        again = serial(model, {k: v[::-1] for k, v in cols.items()}, scene.courant, tol)
        reordered[name] = {f"{key}_{k}": again[f"{key}_{k}"][::-1] for key in KEYS for k in range(STEPS)}
        inputs[name] = (model.equations, model.source, cols, scene.courant, tol)
        if name == "sod":
            reference["recut"] = serial(model, cols, scene.courant, tol, RECUT_STEPS, RECUT_STEPS)
    (work / "inputs.pickle").write_bytes(pickle.dumps(inputs))
    from lagrange2c.simulate.driver import run_scene

    serial_faults = {}
    for fault in IN_LAUNCH_FAULTS:
        scene, last = faulty_scene(fault)
        serial_faults[fault] = (last, *run_outcome(run_scene, scene, work / f"serial_{fault}"))
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    start = time.perf_counter()
    proc = subprocess.run(["mpiexec", "-n", str(max(RANKS)), sys.executable, str(HERE), str(work)],
                          capture_output=True, text=True, timeout=240, env=env, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    print(f"mpiexec -n {max(RANKS)} (on 1 to {max(RANKS)} ranks): {time.perf_counter() - start:.1f} s")
    out = {ranks: pickle.loads((work / f"out_{ranks}.pickle").read_bytes()) for ranks in RANKS}
    out["faults"] = (serial_faults, pickle.loads((work / "faults.pickle").read_bytes()))
    return reference, out, reordered


def scale(ref, key, k):
    """The size an output's round-off is relative to: its largest value, and for v and
    a at least the sound speed and c^2/h, the size of one neighbour's pressure term
    (the sound wave's accelerations are a 1e-4 difference of such terms)."""
    size = np.abs(ref[f"{key}_{k}"]).max()
    c, h = ref[f"sound_speed_{k}"].max(), ref[f"h_{k}"].min()
    return max(size, {"v": c, "a": c * c / h}.get(key, 0.0))


@pytest.mark.parametrize("ranks", [1, 2, 3, 4])
@pytest.mark.parametrize("case", list(CASES))
def test_each_step_on_p_ranks_equals_the_serial_run_to_1e_12(runs, case, ranks):
    """1e-12 relative, or 10x what reordering the particles does to the serial run if
    that is more: Kelvin-Helmholtz's conduction term has sqrt|P_i - P_j|, which in its
    uniform pressure turns a round-off of 1e-16 into 1e-8 in du/dt (the negative
    control below: the reordered serial run differs by more than 1e-12 there)."""
    reference, out, reordered = runs
    got, stats, _ = out[ranks][case]
    ref = reference[case]
    worst, allowed = {}, {}
    for key in KEYS:
        for k in range(STEPS):
            name = f"{key}_{k}"
            size = scale(ref, key, k)
            worst[name] = float(np.abs(got[name] - ref[name]).max() / size)
            allowed[name] = max(1e-12, 10 * float(np.abs(reordered[case][name] - ref[name]).max() / size))
    assert all(worst[k] <= allowed[k] for k in worst), sorted(worst.items(), key=lambda kv: -kv[1])[:3]
    if case == "kelvin_helmholtz":
        assert max(allowed.values()) > 1e-12  # (else the looser bound would be needless)
    else:
        assert max(allowed.values()) == 1e-12
    counts = [r["particles"] for r in stats["decomposition"]["per_rank"]]
    assert stats["ranks"] == ranks and sum(counts) == len(ref["x_0"])
    assert min(counts) > 0  # every rank held a share: the comparison is not a serial one


@pytest.mark.parametrize("ranks", [2, 3, 4])
def test_a_solve_that_ends_outside_the_halo_widens_it_and_still_matches(runs, ranks):
    _, out, _ = runs
    assert out[ranks]["sedov_widening"][2] > 0  # the widening did happen (else the case tests nothing)


@pytest.mark.parametrize("ranks", [2, 3, 4])
def test_the_halo_serves_the_steps_in_which_nothing_moves_beyond_the_skin(runs, ranks):
    """The sound wave's particles move ~1e-5 of a kernel per step: the halo is rebuilt
    only when one changes rank (a wave particle on a cut may), and the results still
    equal the serial run's."""
    _, out, _ = runs
    decomposition = out[ranks]["wave"][1]["decomposition"]
    assert decomposition["evaluations"] == 2 * STEPS + 1
    assert decomposition["halo_rebuilds"] <= 3
    assert out[ranks]["sod"][1]["decomposition"]["halo_rebuilds"] > 1  # (Sod's shock moves them)


@pytest.mark.parametrize("ranks", [2, 3, 4])
def test_ghosts_go_only_to_the_domains_within_reach(runs, ranks):
    """Sod's periodic tube cut into P intervals, a ring: on 2 and 3 ranks each domain
    touches every other; on 4 the first layer of its two-kernel halo joins a dense
    quarter on the left to the two next to it alone, not the one across (the sparse
    right half's h is eight times longer: its domain reaches the others, and the
    second layer, which covers the first's ghosts, joins them all).  The graph
    communicator's neighbours, not every rank; the run still equals the serial one
    (the test above)."""
    _, out, _ = runs
    layers = [r["neighbours"] for r in out[ranks]["sod"][1]["decomposition"]["per_rank"]]
    assert all(len(by_layer) == 2 and max(by_layer) <= ranks - 1 for by_layer in layers)
    first = [by_layer[0] for by_layer in layers]
    assert first == [ranks - 1] * ranks if ranks < 4 else min(first) == 2, layers


def test_one_rank_builds_no_halo_and_evaluates_in_one_call_as_in_serial(runs):
    stats = runs[1][1]["sod"][1]
    assert stats["decomposition"]["halo_rebuilds"] == 0 and stats["decomposition"]["halo_fraction"] == 0


@pytest.mark.parametrize("ranks", [2, 3, 4])
@pytest.mark.parametrize("case", ["sod", "wave", "kelvin_helmholtz"])
def test_momentum_and_energy_change_on_p_ranks_as_in_serial(runs, case, ranks):
    reference, out, _ = runs
    got = out[ranks][case][0]
    ref = reference[case]
    e0, p0 = ref["total_energy_0"], ref["total_momentum_0"]
    for k in range(STEPS):
        ref_e, got_e = ref[f"total_energy_{k}"] - e0, got[f"total_energy_{k}"] - got["total_energy_0"]
        assert abs(got_e - ref_e) <= 1e-12 * abs(e0)
        assert np.abs(got[f"total_momentum_{k}"] - p0).max() <= 1e-13


@pytest.mark.parametrize("ranks", [2, 3, 4])
def test_a_rank_that_takes_longer_is_re_cut_to_fewer_particles_and_the_run_still_matches(runs, ranks):
    """Rank 0's C calls 10 ms slower: after the 10 steps a cut waits, the curve is
    re-cut by the measured seconds per particle, rank 0 gives particles away (how
    the others share them depends on their own timings of ~0.1 ms, noise on a shared
    machine), and the state after 12 steps equals the serial run's to 1e-12."""
    reference, out, _ = runs
    got, stats, before = out[ranks]["recut"]
    counts = [r["particles"] for r in stats["decomposition"]["per_rank"]]
    assert stats["decomposition"]["recuts"] >= 1
    assert max(before) - min(before) <= 1  # (the first cut: by count)
    assert counts[0] < before[0] and sum(counts) == sum(before)
    ref = reference["recut"]
    for key in KEYS:
        assert np.abs(got[f"{key}_0"] - ref[f"{key}_0"]).max() <= 1e-12 * scale(ref, key, 0), key


@pytest.mark.parametrize("ranks", [2, 3, 4])
def test_a_non_finite_value_on_one_rank_stops_every_rank_with_one_message_naming_the_particle(runs, ranks):
    messages = runs[1][ranks]["fault"]
    assert all(m is not None for m in messages) and len(set(messages)) == 1, messages
    assert f"particle {FAULT_ID}," in messages[0] and "not finite" in messages[0], messages[0]


@pytest.mark.parametrize("ranks", [1, 2, 3, 4])
def test_an_unconverged_h_on_one_rank_stops_every_rank_with_one_message_naming_the_particle(runs, ranks):
    messages = runs[1][ranks]["fault_h"]
    assert all(m is not None for m in messages) and len(set(messages)) == 1, messages
    assert f"particle {FAULT_ID}," in messages[0] and "did not converge" in messages[0], messages[0]


def test_a_run_whose_initial_state_fails_on_one_rank_writes_nothing_and_says_what_the_serial_run_says(runs):
    """The CLI's path on 2 ranks (run_scene_distributed): the fast particle on rank 1
    makes the initial evaluation's energy overflow; every rank raises the serial run's
    message, naming the particle, and no run directory is left (the serial run leaves
    none)."""
    serial, ranks = runs[1]["faults"]
    last, message, files = serial["nan"]
    assert files is None and f"particle {last}," in message and "not finite" in message
    assert [r["nan"] for r in ranks] == [(message, None)] * 2


def test_a_run_that_fails_after_its_first_snapshot_keeps_what_the_serial_run_keeps(runs):
    """The first step collapses (around the heavy particle, on rank 1): the snapshot
    before it and a summary.json that records the failure, the serial run's files
    exactly, and every rank's result the serial one's failure; nothing half-written
    (a .tmp) left.  The particle named is the one with the smallest step, of several
    neighbours of the heavy one whose steps agree to round-off (the serial run takes
    the first in its cell order, the ranks the lowest id): the test leaves it out."""
    import re

    def unnamed(outcome):
        return re.sub(r"particle \d+,", "particle ?,", outcome[0]), outcome[1]

    serial, ranks = runs[1]["faults"]
    _, failed, files = serial["collapse"]
    assert files == ["snapshot_0000.hdf5", "summary.json"]
    assert re.search(r"particle \d+,", failed) and "collapsed" in failed
    assert [unnamed(r["collapse"]) for r in ranks] == [unnamed((failed, files))] * 2


def mpiexec_run(ranks, scene, out, *extra):
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    proc = subprocess.run(["mpiexec", "-n", str(ranks), sys.executable, "-m", "lagrange2c.cli", "run", scene,
                           "--threads", "1", "--out", str(out), *extra],
                          capture_output=True, text=True, timeout=120, env=env, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


@pytest.mark.slow  # two runs of the command (derivation, snapshots, plot): ~25 s on an idle machine
def test_mpiexec_lagrange2c_run_writes_one_summary_and_restarts_on_another_rank_count(tmp_path):
    from lagrange2c.simulate.snapshots import read_snapshot

    first = tmp_path / "two"
    proc = mpiexec_run(2, "sod", first, "--particles", "40", "--t-end", "0.01")
    assert proc.stdout.count("sod: N = ") == 1  # rank 0 alone reports
    summary = json.loads((first / "summary.json").read_text())
    assert summary["ranks"] == 2
    counts = [r["particles"] for r in summary["decomposition"]["per_rank"]]
    assert sum(counts) == summary["n"] and min(counts) > 0
    assert all(r["seconds_per_step"] > 0 for r in summary["decomposition"]["per_rank"])
    # the snapshot halfway, gathered through rank 0, continued on 3 ranks
    scene = tmp_path / "restart.toml"
    scene.write_text(f'[scene]\nbase = "sod"\nt_end = 0.01\nsnapshot = "{first / "snapshot_0005.hdf5"}"\n')
    mpiexec_run(3, str(scene), tmp_path / "three")
    again = json.loads((tmp_path / "three" / "summary.json").read_text())
    assert again["ranks"] == 3 and again["steps"] == summary["steps"]
    end_two = read_snapshot(first / "snapshot_0010.hdf5")
    end_three = read_snapshot(tmp_path / "three" / "snapshot_0010.hdf5")
    # the default h tolerance (1e-10) lets the re-solved h of the restart differ by that much
    for key in ("x", "v", "rho", "h"):
        np.testing.assert_allclose(end_three[key], end_two[key], rtol=1e-7, atol=1e-9)


@pytest.mark.slow  # one launch of the real command: ~8 s on an idle machine
def test_mpiexec_lagrange2c_run_of_a_failing_scene_prints_one_line_exits_2_and_writes_nothing(tmp_path):
    """The command itself under mpiexec -n 2: one line on stderr from all ranks (the
    other rank's are silenced before the scene file is read), exit code 2, no run
    directory (Sod's heaviest particle on the last rank: its h does not converge); and
    a bad command-line value is one line too."""
    scene, last = fault_scene(tmp_path, "heavy")
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    for extra, words in ((["--particles", "0"], "--particles: must be at least 1"),
                         ([], f"did not converge (particle {last},")):
        proc = subprocess.run(["mpiexec", "-n", "2", sys.executable, "-m", "lagrange2c.cli", "run",
                               str(scene), "--threads", "1", "--out", str(tmp_path / "out"), *extra],
                              capture_output=True, text=True, timeout=120, env=env, cwd=tmp_path)
        lines = proc.stderr.strip().splitlines()
        assert proc.returncode == 2 and len(lines) == 1 and words in lines[0], proc.stderr[-3000:]
        assert lines[0].startswith("lagrange2c: error: ")
        assert proc.stdout.count("lagrange2c run ") <= 1
        assert not (tmp_path / "out").exists()


if __name__ == "__main__":
    script(Path(sys.argv[1]))
