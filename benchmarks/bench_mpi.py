#!/usr/bin/env python
"""Strong scaling of distributed runs (lagrange2c.parallel) for P = 1, 2 on this machine.

    python benchmarks/bench_mpi.py                    # sedov_2d 128^2 and sound_wave_2d 256^2
    python benchmarks/bench_mpi.py --scene sod --n 400 --steps 40
    python benchmarks/bench_mpi.py --ghost-cost       # the halo's cost on one rank, no MPI
    python benchmarks/bench_mpi.py --against ../main  # this runner against another checkout's

For each scene: the serial C step loop (``Integrator``, the cell list) with 1 and 2
OpenMP threads is the baseline, timed in this process; then ``mpiexec -n P`` runs of
this file as a worker (1 thread per rank), the same state and steps.  A step's time is
the median over the timed steps (after 3 warm-up steps) of the slowest rank's; its
parts are one rank's means over the same steps (a halo rebuild every few steps
counts): the C's stages (compute), the halo search, communication (MPI calls, the
wait for the slowest rank included), packing (copies into and out of the messages),
the decomposition (keys, cuts, migration) and the rest (the Python of kick, drift
and the checks); imbalance is the slowest rank's compute less this rank's.  Also:
the halo fraction (ghosts / locals) and the bytes sent per evaluation against the
surface-to-volume estimate of compact domains.  The target's ratio (2 ranks / the
serial loop on 2 threads) is measured in ``--rounds`` interleaved rounds (default 3)
and printed last, as ``RESULT``, with the load average; the CPU seconds of a rank's C
stages against half the serial 1-thread step's are the part a load leaves alone.

Writes benchmarks/results/mpi.json.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import pickle
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve()
ROOT = HERE.parent.parent
sys.path.insert(0, str(ROOT))

WARMUP = 3
#: the parts of a step each rank times (lagrange2c.parallel.exchange.Timers)
PARTS = ("compute", "halo", "communication", "packing", "decomposition")


def worker(path: Path, steps: int):
    from mpi4py import MPI

    from lagrange2c.parallel.integrator import DistributedIntegrator
    from lagrange2c.parallel.runner import compiled_from
    from lagrange2c.run.jit import BuildOptions

    comm = MPI.COMM_WORLD
    eqs, source, cols, courant = pickle.loads(path.read_bytes())  # (written by this script)
    dist = DistributedIntegrator(comm, compiled_from(eqs, "", BuildOptions(), source),
                                 cols if comm.rank == 0 else None, threads=1, courant=courant)
    cpu = [0.0]  # the C stages' CPU seconds: what a load (other processes) leaves alone
    run = dist.stages.run

    def timed_run(*args, **kwargs):
        start = time.process_time()
        try:
            return run(*args, **kwargs)
        finally:
            cpu[0] += time.process_time() - start

    dist.stages.run = timed_run
    dist.advance(0.0)
    per_step, calls = [], 0
    for k in range(WARMUP + steps):
        if k == WARMUP:  # (the bytes of the timed steps alone: the first cut scatters every particle)
            bytes_before, evaluations_before = dist.timers.bytes_sent, dist.evaluations
        before = dict(dist.timers.seconds, compute_cpu=cpu[0])
        calls_before = dist.timers.calls.get("communication", 0)
        comm.Barrier()
        start = time.perf_counter()
        dist.advance(1e30, 1)
        wall = comm.allreduce(time.perf_counter() - start, op=MPI.MAX)
        if k >= WARMUP:
            spent = {key: value - before.get(key, 0.0)
                     for key, value in dict(dist.timers.seconds, compute_cpu=cpu[0]).items()}
            per_step.append((wall, spent))
            calls += dist.timers.calls.get("communication", 0) - calls_before
    bytes_sent = (comm.allreduce(dist.timers.bytes_sent - bytes_before, op=MPI.SUM)
                  / (dist.evaluations - evaluations_before))
    rows = comm.gather({"particles": dist.n_local, "ghosts": dist.ghosts, "open_axes": dist.open_axes,
                        **{key: statistics.fmean(s.get(key, 0.0) for _, s in per_step)
                           for key in PARTS + ("imbalance",)},
                        # (the median step's: a step preempted by another process costs cache)
                        "compute_cpu": statistics.median(s.get("compute_cpu", 0.0) for _, s in per_step),
                        "collectives": calls / steps,
                        "rest": statistics.fmean(w - sum(s.get(key, 0.0) for key in PARTS)
                                                 for w, s in per_step)}, root=0)
    if comm.rank == 0:
        walls = [w for w, _ in per_step]
        out = {"ranks": comm.size, "seconds_per_step": statistics.median(walls), "per_rank": rows,
               "halo_fraction": sum(r["ghosts"] for r in rows) / sum(r["particles"] for r in rows),
               "bytes_sent_per_evaluation": bytes_sent, "recuts": dist.recuts, "widenings": dist.widenings,
               "halo_rebuilds": dist.rebuilds, "evaluations": dist.evaluations}
        path.with_suffix(f".{comm.size}.json").write_text(json.dumps(out))


def serial_seconds(model, cols, threads, steps, courant):
    return serial_times(model, cols, threads, steps, courant)[0]


def serial_times(model, cols, threads, steps, courant):
    """(the median step's seconds, its CPU seconds, every thread's) of the serial C loop."""
    from lagrange2c.run.runtime import Integrator

    integ = Integrator(model.compiled, cols, threads=threads, courant=courant)
    integ.advance(0.0)
    times, cpu = [], []
    for k in range(WARMUP + steps):
        start, start_cpu = time.perf_counter(), time.process_time()
        integ.advance(1e30, 1)
        if k >= WARMUP:
            times.append(time.perf_counter() - start)
            cpu.append(time.process_time() - start_cpu)
    return statistics.median(times), statistics.median(cpu)


def surface_estimate(n_total, ranks, d, reach_in_spacing):
    """Ghosts / locals of P compact domains (cubes) of N/P particles: the shell one
    kernel reach thick around each, counted in particle spacings."""
    if ranks == 1:
        return 0.0
    side = (n_total / ranks) ** (1.0 / d)
    return ((side + 2 * reach_in_spacing) ** d - side ** d) / side ** d


def distributed(model, cols, courant, ranks, steps, root=ROOT):
    """``mpiexec -n ranks`` of this file (of the checkout ``root``) as a worker on the
    state ``cols``."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "state.pickle"
        path.write_bytes(pickle.dumps((model.equations, model.source, cols, courant)))
        env = dict(os.environ, PYTHONPATH=str(root), OMP_NUM_THREADS="1")
        subprocess.run(["mpiexec", "-n", str(ranks), sys.executable, str(root / "benchmarks" / HERE.name),
                        "--worker", str(path), "--steps", str(steps)], check=True, env=env, timeout=1200)
        return json.loads(path.with_suffix(f".{ranks}.json").read_text())


def against(other: Path, scene_name, n, steps, rounds):
    """2 ranks of this checkout's runner and of ``other``'s (the same state, pickled
    here), with the serial 2-thread loop, in interleaved rounds: on a loaded machine
    only ratios within a round mean anything.  Prints the medians and the ratios."""
    from lagrange2c.simulate.driver import scene_model
    from lagrange2c.simulate.scenes import get

    sys.path.insert(0, str(ROOT / "tests"))
    from test_mpi import columns

    scene = get(scene_name)
    state = scene.initial(n)
    model = scene_model(scene, state)
    cols = columns(state, model, 1.0)
    times: dict[str, list[float]] = {"serial 2 threads": [], "other": [], "this": []}
    for _ in range(rounds):
        times["serial 2 threads"].append(serial_seconds(model, cols, 2, steps, scene.courant))
        for key, root in (("other", other.resolve()), ("this", ROOT)):
            times[key].append(distributed(model, cols, scene.courant, 2, steps, root)["seconds_per_step"])
    med = {k: statistics.median(v) for k, v in times.items()}
    print(f"{scene_name} N = {len(cols['m'])}, {rounds} rounds, load average {os.getloadavg()[0]:.1f}: "
          + ", ".join(f"{k} {v:.4g} s" for k, v in med.items()))
    print(f"  2 ranks / serial 2 threads: {other} {med['other'] / med['serial 2 threads']:.2f}, this "
          f"{med['this'] / med['serial 2 threads']:.2f}; this / {other}: {med['this'] / med['other']:.2f}")


def bench(scene_name, n, steps, rounds=1):
    import numpy as np

    from lagrange2c.parallel.fields import ghost_fields
    from lagrange2c.parallel.integrator import H_MARGIN, SKIN
    from lagrange2c.simulate.driver import scene_model
    from lagrange2c.simulate.scenes import get

    sys.path.insert(0, str(ROOT / "tests"))
    from test_mpi import columns

    scene = get(scene_name)

    def state_of(resolution):
        state = scene.initial(resolution)
        model = scene_model(scene, state)
        return model, columns(state, model, 1.0)

    model, cols = state_of(n)
    result = {"scene": scene_name, "n": len(cols["m"]), "steps": steps,
              "load_average_before": os.getloadavg()}
    for threads in (1, 2):
        result[f"serial_threads_{threads}"], result[f"serial_threads_{threads}_cpu"] = \
            serial_times(model, cols, threads, steps, scene.courant)
    for ranks in (1, 2):
        result[f"ranks_{ranks}"] = distributed(model, cols, scene.courant, ranks, steps)
    # the target's two, again, interleaved: on a shared machine a ratio of one pair is noise
    result["rounds"] = [{"serial_threads_2": result["serial_threads_2"],
                         "ranks_2": result["ranks_2"]["seconds_per_step"]}]
    for _ in range(rounds - 1):
        serial = serial_seconds(model, cols, 2, steps, scene.courant)
        ranks = distributed(model, cols, scene.courant, 2, steps)["seconds_per_step"]
        result["rounds"].append({"serial_threads_2": serial, "ranks_2": ranks})
    # weak scaling: twice the particles on twice the ranks (the resolution per side
    # times 2^(1/d)), against 1 rank on the original state
    d = scene.dimension
    big_model, big_cols = state_of(int(round(n * 2 ** (1.0 / d))))
    result["weak_n"] = len(big_cols["m"])
    result["weak_ranks_2"] = distributed(big_model, big_cols, scene.courant, 2, steps)
    spacing = (float(np.prod(model.equations.box_size or (1.0,) * d)) / result["n"]) ** (1.0 / d)
    reach = float(model.equations.kernel_support) * float(np.median(cols["h"])) / spacing
    # the halo is built for the h the solve starts from times its margin (adaptive h),
    # and the skin; each ghost carries its inputs and its id, and gets the density outputs
    eqs = model.equations
    depth = reach * (1 + SKIN) * (H_MARGIN if eqs.adaptive else 1.0)
    result["halo_fraction_estimate_2_ranks"] = surface_estimate(result["n"], 2, d, depth)
    fields = ghost_fields(eqs)
    result["doubles_per_ghost"] = len(fields.inputs) + 1 + len(fields.density_outputs)
    result["bytes_estimate_2_ranks"] = (result["halo_fraction_estimate_2_ranks"] * result["n"]
                                        * 8 * result["doubles_per_ghost"])
    result["load_average"] = os.getloadavg()
    return result


def report(r):
    s1, s2 = r["serial_threads_1"], r["serial_threads_2"]
    load = ", ".join(f"{x:.1f}" for x in r["load_average"])
    print(f"\n{r['scene']}  N = {r['n']}  ({r['steps']} timed steps; seconds per step; load average "
          f"{load} after it)")
    print(f"  serial C loop, 1 thread        {s1:.4g}")
    print(f"  serial C loop, 2 threads       {s2:.4g}")
    for ranks in (1, 2):
        x = r[f"ranks_{ranks}"]
        print(f"  mpiexec -n {ranks}, 1 thread each  {x['seconds_per_step']:.4g}   "
              f"(x{x['seconds_per_step'] / s1:.2f} serial 1 thread, x{x['seconds_per_step'] / s2:.2f} "
              f"serial 2 threads)")
        for k, row in enumerate(x["per_rank"]):
            parts = "  ".join(f"{key} {row[key]:.3g}" for key in PARTS + ("rest", "imbalance"))
            print(f"    rank {k}: {row['particles']} particles, {row['ghosts']} ghosts, open axes "
                  f"{row.get('open_axes', 0):#b}, {row.get('collectives', 0):.1f} collectives a step; {parts}")
    x1, x2, w = r["ranks_1"], r["ranks_2"], r["weak_ranks_2"]
    print(f"  1 rank / serial 1 thread: {x1['seconds_per_step'] / s1:.2f};  2 ranks / serial 2 threads: "
          f"{x2['seconds_per_step'] / s2:.2f} (target <= 1.3)")
    # what load leaves alone: CPU seconds of the C, a rank's stages against half the serial
    # 1-thread loop's (its step's CPU: the C's evaluations, kick, drift and time step)
    rank_cpu = max(row["compute_cpu"] for row in x2["per_rank"])
    half = r["serial_threads_1_cpu"] / 2
    print(f"  CPU (median steps): the slowest rank's C stages {rank_cpu:.4g} s a step, half the serial "
          f"1-thread step {half:.4g} s: x{rank_cpu / half:.2f}")
    print(f"  strong scaling 1 -> 2 ranks: speed-up {x1['seconds_per_step'] / x2['seconds_per_step']:.2f}")
    print(f"  weak scaling: 2 ranks on N = {r['weak_n']} take {w['seconds_per_step']:.4g} s a step, efficiency "
          f"{x1['seconds_per_step'] / w['seconds_per_step']:.2f} (1 rank on N = {r['n']}: 1)")
    for label, x in (("strong", x2), ("weak", w)):
        rows = x["per_rank"]
        exchange = max(row["communication"] + row["packing"] + row["halo"] for row in rows)
        compute = max(row["compute"] for row in rows)
        print(f"  {label}, 2 ranks: the slowest rank's compute {compute:.3g} s, halo exchange "
              f"(search, packing, MPI and waits) {exchange:.3g} s a step, "
              f"{exchange / x['seconds_per_step']:.0%} of the step")
    print(f"  halo fraction at 2 ranks {x2['halo_fraction']:.3f} (compact-domain estimate "
          f"{r['halo_fraction_estimate_2_ranks']:.3f}); {x2['bytes_sent_per_evaluation'] / 1e3:.1f} kB sent "
          f"per evaluation (estimate {r['bytes_estimate_2_ranks'] / 1e3:.1f} kB: the estimated ghosts times "
          f"{r['doubles_per_ghost']} doubles); {x2['recuts']} re-cuts, {x2['widenings']} widenings, "
          f"{x2['halo_rebuilds']} halo builds in {x2['evaluations']} evaluations")
    ratios = [x["ranks_2"] / x["serial_threads_2"] for x in r["rounds"]]
    each = ", ".join(f"{x:.2f}" for x in ratios)
    print(f"  RESULT {r['scene']}: 2 ranks / serial 2 threads = {statistics.median(ratios):.2f} (median of "
          f"{len(ratios)} interleaved rounds: {each}; target <= 1.3; load average "
          f"{r['load_average_before'][0]:.1f} before, {r['load_average'][0]:.1f} after)")


def ghost_cost(scene_name, n, repeats=7):
    """What the halo costs one rank's evaluation, in one process (no MPI, interleaved
    runs, so the ratios hold on a loaded machine): the locals a slab of half the box
    (its first axis), the ghosts every particle within the halo's depth of it; the two
    subset stages over locals and ghosts against one ``NAME_evaluate`` of the locals
    alone, against its two stages alone, and against half of one ``NAME_evaluate`` of the
    whole box (the serial run's, the target's base).  CPU seconds: a load leaves them
    nearly alone."""
    import numpy as np

    from lagrange2c.parallel.integrator import H_MARGIN, SKIN
    from lagrange2c.parallel.stages import Stages
    from lagrange2c.run.runtime import Integrator
    from lagrange2c.simulate.driver import scene_model
    from lagrange2c.simulate.scenes import get

    sys.path.insert(0, str(ROOT / "tests"))
    from test_mpi import columns

    scene = get(scene_name)
    state = scene.initial(n)
    model = scene_model(scene, state)
    eqs = model.equations
    integ = Integrator(model.compiled, columns(state, model, 1.0), threads=1, courant=scene.courant)
    integ.advance(0.0)
    got = integ.state()
    axes = "xyz"[:eqs.dimension]
    stages = Stages(model.compiled, 1, None)
    cols = {**{k: got[stem][:, a] for a, ax in enumerate(axes) for stem, k in (("x", ax), ("v", "v" + ax),
                                                                              ("a", "a" + ax))},
            **{k: got[k] for k in stages.arrays if k in got and np.ndim(got[k]) == 1}}
    u = (cols["x"] - eqs.box_lower[0]) / eqs.box_size[0]
    depth = (eqs.kernel_support * cols["h"].max() * (1 + SKIN) * (H_MARGIN if eqs.adaptive else 1.0)
             / eqs.box_size[0])
    local = u < 0.5
    ghost = ~local & ((u < 0.5 + depth) | (u >= 1 - depth))  # (the periodic image too)
    full = {k: np.asarray(cols.get(k, np.zeros(len(u))), float) for k in stages.arrays}

    def in_cell_order(rows):  # (as the serial loop and the runner keep their particles)
        order = model.compiled.cell_order({k: v[rows] for k, v in full.items()})
        return rows if order is None else rows[order]

    rows = np.concatenate([in_cell_order(np.flatnonzero(local)), np.flatnonzero(ghost)])
    nl, nh = int(local.sum()), len(rows)
    held = {k: np.ascontiguousarray(v[rows]) for k, v in full.items()}

    everyone = in_cell_order(np.arange(len(u)))
    whole = {k: np.ascontiguousarray(v[everyone]) for k, v in full.items()}

    def timed(source, count, calls):
        arrays = {k: v[:count].copy() for k, v in source.items()}
        p, keep = stages.particles(arrays, count)
        start = time.process_time()
        for stage, active in calls:
            assert stages.run(stage, p, None, active)[0] == 0
        return time.process_time() - start

    runs = {"half of one call, the whole box": (whole, len(u), [("evaluate", None)], 0.5),
            "one call, locals": (held, nl, [("evaluate", None)], 1.0),
            "two stages, locals": (held, nl, [("density", None), ("forces", None)], 1.0),
            "two subset stages, locals and ghosts": (held, nh, [("density", nl), ("forces", nl)], 1.0)}
    times: dict[str, list[float]] = {k: [] for k in runs}
    for _ in range(repeats):
        for k, (source, count, calls, share) in runs.items():
            times[k].append(share * timed(source, count, calls))
    med = {k: statistics.median(v) for k, v in times.items()}
    base = med["half of one call, the whole box"]
    print(f"{scene_name} N = {len(u)}: {nl} locals, {nh - nl} ghosts (fraction {(nh - nl) / nl:.3f}); "
          f"load average {os.getloadavg()[0]:.1f}")
    for k, v in med.items():
        print(f"  {k:40s} {v:.4g} CPU s  x{v / base:.3f}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worker", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--scene", action="append")
    ap.add_argument("--n", type=int, action="append")
    ap.add_argument("--steps", type=int, default=6)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "mpi.json")
    ap.add_argument("--ghost-cost", action="store_true",
                    help="only what the halo costs one rank's evaluation, in one process")
    ap.add_argument("--against", type=Path, metavar="CHECKOUT",
                    help="2 ranks of this runner against another checkout's, interleaved")
    ap.add_argument("--rounds", type=int, default=3,
                    help="interleaved rounds of the serial 2-thread loop and 2 ranks (default 3)")
    args = ap.parse_args()
    if args.worker:
        return worker(args.worker, args.steps)
    if args.against:
        for scene, n in zip(args.scene or ["sedov_2d", "sound_wave_2d"], args.n or [128, 256]):
            against(args.against, scene, n, args.steps, args.rounds)
        return None
    if args.ghost_cost:
        for scene, n in zip(args.scene or ["sedov_2d", "sound_wave_2d"], args.n or [128, 256]):
            ghost_cost(scene, n)
        return None
    scenes = args.scene or ["sedov_2d", "sound_wave_2d"]
    sizes = args.n or [128, 256][:len(scenes)] + [128] * max(0, len(scenes) - 2)
    results = [bench(s, n, args.steps, args.rounds) for s, n in zip(scenes, sizes)]
    for r in results:
        report(r)
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
