#!/usr/bin/env python
"""Block (individual) time steps against the global step on Sedov 2D and 3D, at equal error.

    python benchmarks/bench_block_steps.py            # Sedov 2D n = 64, 3D n = 16 (~10 min, 2 cores)
    python benchmarks/bench_block_steps.py --quick    # 2D n = 32, 3D n = 12 (~2 min)
    python benchmarks/bench_block_steps.py --repeats 3
    python benchmarks/bench_block_steps.py --only sedov_3d
    python benchmarks/bench_block_steps.py --case sedov_3d:24 --case sedov_2d:96   # other resolutions
    python benchmarks/bench_block_steps.py --case sedov_2d:128 --hot 0.05  # another hot fraction
    python benchmarks/bench_block_steps.py --profile  # where a subset evaluation's time goes (~1 min)
    python benchmarks/bench_block_steps.py --profile --case sedov_2d:128  # (at n = 128)
    python benchmarks/bench_block_steps.py --case sedov_2d:192 --skip-own --repeats 2  # (~20 min)
    python benchmarks/bench_block_steps.py --split --case sedov_2d:128  # where a block run's CPU goes
    python benchmarks/bench_block_steps.py --case sedov_3d:24 --skip-own --both-limiters  # pairs and cells

Each case runs the scene (run_scene, one thread, no files) with the global step at
the scene's Courant number, and at 0.4 and 0.5 until one is not at equal error (the
global step's own cheapest setting at that error: the largest Courant number whose run
is at equal error; upward, as its error grows with the Courant number), then
block steps (8 bins, the limiter on) in two settings, each at Courant numbers from
0.5 down until one is at equal error: the default (the hot gas, signal speed above
0.05 of the largest (--hot), at the smallest criterion) and h2's (every particle on its own
criterion: ``hot_fraction=None``, down to the scene's Courant number).  "Equal
error": rho_l1 within 1 % of the global run's at the scene's Courant number (or
below) and the shock radius (the vertex of the radially binned density's peak,
continuous since the scene interpolates it) within 1 % of that run's.  For each
setting at equal error, its wall time, CPU time and particle evaluations (active
particles summed over the sync points; the global step evaluates N per step) are
compared with the global run's and with the global step's cheapest setting at that
error.  Walls are medians of --repeats runs (the trajectories are deterministic);
the machine is shared, so only ratios within one run mean anything.  Beside the
wall (run_scene's integration) each run's CPU time (the process's, around the whole
run_scene: one thread, so the work itself, less sensitive than the wall to other
processes on the machine; it includes the few tenths of a second of loading the
model and the exact solution that every run shares, so its ratios lean towards 1).
Writes benchmarks/results/block_steps.json.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

COURANTS = (0.5, 0.4, 0.3, 0.2, 0.15, 0.1)
OWN_COURANTS = (0.5, 0.4, 0.3)  # (h2's setting: 14 % off in 2D at 0.3, so no lower)
GLOBAL_COURANTS = (0.4, 0.5)  # (the global step's, above the scene's 0.3: upward until one is not equal)
BINS = 8
RHO_TOLERANCE = 0.01
RADIUS_TOLERANCE = 0.01  # (the shock radius is interpolated, no longer a bin's centre)
HOT = [None]  # the hot fraction of the default setting in this run (--hot; None: blocksteps')
SKIP_OWN = [False]  # --skip-own: h2's setting left out (in 2D it reached equal error at no N)
BOTH = [False]  # --both-limiters: the default setting with each limiter, one global search
PAIRS = [None]  # --pair-limiter / --no-pair-limiter: over the pairs / the cells (None: blocksteps')
SYNC = [True]  # every output time a full sync point (the cycles cut there); --through-outputs: not
SEARCH = {"block": COURANTS, "global": GLOBAL_COURANTS}  # (--block-courants, --global-courants)


def _run(scene, n, block_steps, courant, repeats, hot=True, pairs=None):
    """``hot``: True, the default block steps (``--hot``'s fraction, 0.1 unless set);
    False, every particle on its own criterion (h2's: ``hot_fraction=None``).  ``pairs``:
    the limiter over the pairs (True) or the cells (False); None: --pair-limiter's."""
    pairs = PAIRS[0] if pairs is None else pairs
    from lagrange2c.simulate.blocksteps import BlockIntegrator
    from lagrange2c.simulate.driver import run_scene

    made = []

    def block(compiled, cols, **kw):
        fraction = _hot() if hot else None
        made.append(BlockIntegrator(compiled, cols, max_bins=block_steps, hot_fraction=fraction,
                                    horizon=scene.t_end, sync_outputs=SYNC[0], limiter_pairs=pairs, **kw))
        return made[-1]

    walls, cpus, summary = [], [], None
    for _ in range(repeats):
        cpu0 = time.process_time()
        if block_steps is None or (hot and HOT[0] is None):  # (run_scene's own options)
            summary = run_scene(scene, n=n, threads=1, write_files=False, block_steps=block_steps,
                                courant=courant, block_sync_outputs=SYNC[0], block_pair_limiter=pairs)
        else:
            summary = run_scene(scene, n=n, threads=1, write_files=False, courant=courant,
                                integrator=block)
            summary["block_steps"] = made[-1].stats()
        walls.append(summary["wall_seconds"])
        cpus.append(time.process_time() - cpu0)
    assert summary is not None
    diag = summary["diagnostics"]
    evaluations = (summary["block_steps"]["particle_evaluations"] if block_steps is not None
                   else summary["steps"] * summary["n"])
    return {"courant": courant, "block_steps": block_steps, "hot": hot, "pairs": pairs, "n_particles": summary["n"],
            "steps": summary["steps"], "wall_median": statistics.median(walls), "walls": walls,
            "cpu_median": statistics.median(cpus), "cpus": cpus,
            "evaluations": int(evaluations), "rho_l1": summary["errors"]["rho_l1"],
            "shock_radius": float(diag["shock_radius"]), "rho_max": float(diag["rho_max"]),
            "energy_rel_error": summary["energy_rel_error"],
            "momentum_abs_error": summary["momentum_abs_error"],
            "stats": summary.get("block_steps")}


def _again(scene, n, rows, rounds):
    """``rounds`` more runs of each of ``rows``, interleaved (on a shared machine the load
    drifts: runs of one setting in a row would carry it into the ratios), their walls
    and CPU times added to each row's and the medians taken over all."""
    for _ in range(rounds):
        for row in rows:
            more = _run(scene, n, row["block_steps"], row["courant"], 1, hot=row["hot"], pairs=row.get("pairs"))
            row["walls"] += more["walls"]
            row["cpus"] += more["cpus"]
    for row in rows:
        row["wall_median"], row["cpu_median"] = statistics.median(row["walls"]), statistics.median(row["cpus"])


def case(name, n, repeats, n_outputs=None):
    import dataclasses

    from lagrange2c.simulate.scenes import get

    scene = get(name)
    if n_outputs is not None:
        scene = dataclasses.replace(scene, n_outputs=n_outputs)
    scene.initial(n)  # (the glass, built once and held: not in any timed run)
    glob = _run(scene, n, None, scene.courant, 1)
    rows = [glob]
    load = os.getloadavg()
    print(f"{name} n = {n} (N = {glob['n_particles']}), t_end = {scene.t_end}, {scene.n_outputs} outputs; "
          f"load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}")
    _print(glob)
    # the global step's own cheapest setting at that error: a larger Courant number may keep it
    # (upward from the scene's: the error grows with the Courant number, so the first that
    # is not at equal error ends the search, and in 2D the dearest run, 0.5, is then skipped)
    cheapest = glob
    for courant in SEARCH["global"]:
        row = _run(scene, n, None, courant, 1)
        rows.append(row)
        _print(row, glob)
        if not _equal(row, glob):
            break
        cheapest = row  # (the largest such Courant number so far: the fewest evaluations)
    result = {"scene": name, "n": n, "n_outputs": scene.n_outputs, "runs": rows, "equal_error": None,
              "settings": {}, "cheapest_global_courant": cheapest["courant"]}
    found = {}
    # (--both-limiters: the default setting with the limiter over the pairs and over the cells,
    # against the same global runs, which cost most of a 3D run)
    limiters = [(" pairs", True), (" cells", False)] if BOTH[0] else [("", None)]
    settings = [(f"hot {_hot():g}{label}", True, SEARCH["block"], pairs) for label, pairs in limiters]
    settings += [] if SKIP_OWN[0] else [("own criteria", False, OWN_COURANTS, None)]
    for setting, hot, courants, pairs in settings:
        equal = None
        for courant in courants:
            row = _run(scene, n, BINS, courant, 1, hot=hot, pairs=pairs)
            rows.append(row)
            _print(row, glob)
            if _equal(row, glob):
                equal = row
                break  # (smaller Courant numbers only cost more)
        if equal is None:
            print(f"  {setting}: no block run down to Courant {courants[-1]} reached the global step's error")
            continue
        found[setting] = equal
    timed = [glob] + ([cheapest] if cheapest is not glob else []) + list(found.values())
    if repeats > 1:
        _again(scene, n, timed, repeats - 1)
        print(f"  timed: {repeats} runs each of {len(timed)} settings, interleaved; medians:")
        for row in timed:
            _print(row, glob)
    for setting, equal in found.items():
        e = {"courant": equal["courant"],
             "wall_ratio_global_over_block": glob["wall_median"] / equal["wall_median"],
             "cpu_ratio_global_over_block": glob["cpu_median"] / equal["cpu_median"],
             "evaluation_ratio_global_over_block": glob["evaluations"] / equal["evaluations"],
             "wall_ratio_cheapest_global_over_block": cheapest["wall_median"] / equal["wall_median"],
             "cpu_ratio_cheapest_global_over_block": cheapest["cpu_median"] / equal["cpu_median"],
             "evaluation_ratio_cheapest_global_over_block": cheapest["evaluations"] / equal["evaluations"]}
        result["settings"][setting] = e
        print(f"  {setting}: equal error at Courant {equal['courant']}; against the cheapest global step at "
              f"that error (C = {cheapest['courant']}): wall {e['wall_ratio_cheapest_global_over_block']:.2f}x, "
              f"cpu {e['cpu_ratio_cheapest_global_over_block']:.2f}x, evaluations "
              f"{e['evaluation_ratio_cheapest_global_over_block']:.2f}x", flush=True)
    if result["settings"]:  # (the default's, else the other's)
        result["equal_error"] = next(iter(result["settings"].values()))
    return result


def profile(n=64, t=0.05, repeats=5, name="sedov_2d"):
    """Where a subset evaluation's time goes: Sedov 2D (or ``name``'s) n to t with block steps, then
    the C's full evaluation, a subset of one particle (its O(N) part: the checks, the
    cell list, the copies, the per-particle pass over every particle), of the hot
    particles (signal speed above 0.1 of the largest: among those the block steps
    evaluate at every sync point), of as many random and as many cold ones; and the force
    stage alone (NAME_forces_subset) of the hot and the cold.  Medians of ``repeats``
    calls, one thread."""
    import numpy as np

    from lagrange2c.simulate.blocksteps import BlockIntegrator
    from lagrange2c.simulate.driver import run_scene
    from lagrange2c.simulate.scenes import get

    made = []

    def keep(compiled, cols, **kw):
        made.append(BlockIntegrator(compiled, cols, max_bins=BINS, **kw))
        return made[-1]

    scene = get(name)
    scene.initial(n)
    run_scene(scene, n=n, threads=1, write_files=False, courant=0.4, t_end=t, integrator=keep)
    integ = made[-1]
    lib, ffi, name, count = integ.compiled.lib, integ.ffi, integ.eqs.name, len(integ.ids)
    bad = ffi.new("size_t *")

    def timed(call):
        walls = []
        for _ in range(repeats):
            start = time.perf_counter()
            code = call()
            walls.append(time.perf_counter() - start)
            if code:
                raise RuntimeError(f"{name}: error {code}")
        return statistics.median(walls)

    def stage(fn, idx):
        act = np.ascontiguousarray(np.sort(idx), dtype=np.uintp)
        f = getattr(lib, f"{name}_{fn}")
        return timed(lambda: f(integ.p, ffi.NULL, ffi.from_buffer("size_t[]", act), len(act), integ.opt, bad))

    vsig = integ._signal_speed()
    hot = np.flatnonzero(vsig > 0.1 * vsig.max())
    rng = np.random.default_rng(1)
    cold = rng.choice(np.setdiff1d(np.arange(count), hot), min(len(hot), count - len(hot)), replace=False)
    full = timed(lambda: getattr(lib, f"{name}_evaluate")(integ.p, integ.opt, bad))
    print(f"{name} n = {n} (N = {count}) at t = {t}, {len(hot)} hot; medians of {repeats}, one thread")
    print(f"  full evaluation            {full * 1e3:8.2f} ms  {full / count * 1e6:6.1f} us a particle")
    rows = {"full": full}
    for label, idx in (("subset of one", [count // 2]), ("subset of the hot", hot),
                       ("subset of as many random", rng.choice(count, len(hot), replace=False)),
                       ("subset of as many cold", cold)):
        wall = stage("evaluate_subset", idx)
        rows[label] = wall
        print(f"  {label:26s} {wall * 1e3:8.2f} ms  {wall / len(idx) * 1e6:6.1f} us a particle"
              f"  ({wall / full:.3f} of a full evaluation)")
    for label, idx in (("hot", hot), ("cold", cold)):
        wall = stage("forces_subset", idx)
        rows[f"forces stage, {label}"] = wall
        print(f"  forces stage of the {label:5s}   {wall * 1e3:8.2f} ms  {wall / len(idx) * 1e6:6.1f} us a particle")
    return rows


def split(name="sedov_2d", n=128, courant=0.5):
    """Where a block run's CPU time goes: the C's subset and full evaluations (those
    of advance itself, the initial state's and the outputs' at the final v, apart from
    the cycles' ends where every particle is active), the limiter, the drift and the next steps, each timed around its calls (process CPU
    time; not cProfile, whose cost per Python call doubled the limiter's share), the
    rest (the bookkeeping of the sync points, the kicks, the predictions) as the
    remainder of the run's CPU time."""
    import collections

    from lagrange2c.simulate.blocksteps import BlockIntegrator
    from lagrange2c.simulate.driver import run_scene
    from lagrange2c.simulate.scenes import get

    spent, calls = collections.Counter(), collections.Counter()
    made = []

    class Timed(BlockIntegrator):
        def _timed(self, key, fn, *args, **kwargs):
            start = time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[key] += time.process_time() - start
                calls[key] += 1

        def _evaluate(self, active):
            key = "C subset evaluation"
            if len(active) == len(self.ids):  # (advance's own: the initial state's and the outputs')
                outputs = sys._getframe(1).f_code.co_name in ("advance", "_evaluate_outputs")
                key = "C full evaluation, start+outputs" if outputs else "C full evaluation, sync"
            return self._timed(key, super()._evaluate, active)

        def _limited(self, *args):
            return self._timed("limiter", super()._limited, *args)

        def _evaluate_outputs(self):  # (the per-particle pass alone; else a full evaluation, above)
            if self._outputs is None:
                return super()._evaluate_outputs()
            return self._timed("C outputs pass", super()._evaluate_outputs)

        def _drift(self, *args, **kwargs):
            return self._timed("drift", super()._drift, *args, **kwargs)

        def _next_lengths(self, *args):
            return self._timed("next steps", super()._next_lengths, *args)

    scene = get(name)
    scene.initial(n)  # (the glass: not in the timed run)
    cpu = time.process_time()
    summary = run_scene(scene, n=n, threads=1, write_files=False, courant=courant,
                        integrator=lambda compiled, cols, **kw: made.append(
                            Timed(compiled, cols, max_bins=BINS, horizon=scene.t_end, sync_outputs=SYNC[0],
                                  limiter_pairs=PAIRS[0], **kw)) or made[-1])
    total = time.process_time() - cpu
    load = os.getloadavg()
    stats = made[-1].stats()
    print(f"{name} n = {n} (N = {summary['n']}), 8 bins, C = {courant}, "
          f"{'outputs synced' if SYNC[0] else 'cycles through the outputs'}: cpu {total:.2f} s, wall "
          f"{summary['wall_seconds']:.2f} s, load average {load[0]:.1f}; {stats}")
    for key, seconds in spent.most_common():
        print(f"  {key:28s} {seconds:7.2f} s  {100 * seconds / total:5.1f} %  ({calls[key]} calls)")
    rest = total - sum(spent.values())
    print(f"  {'rest':28s} {rest:7.2f} s  {100 * rest / total:5.1f} %")
    return dict(spent, rest=rest, total=total)


def _equal(row, glob):
    """Equal error: rho_l1 within RHO_TOLERANCE of the global run's (or below), the shock
    radius within RADIUS_TOLERANCE of its."""
    return (row["rho_l1"] <= glob["rho_l1"] * (1 + RHO_TOLERANCE)
            and abs(row["shock_radius"] - glob["shock_radius"]) <= RADIUS_TOLERANCE * glob["shock_radius"])


def _print(row, glob=None):
    label = "global" if row["block_steps"] is None else f"{row['block_steps']} bins"
    if row["stats"] is not None and row["stats"]["hot_fraction"] is None:
        label += " own"
    elif row["stats"] is not None and row["stats"]["hot_fraction"] != _default_hot():
        label += f" hot {row['stats']['hot_fraction']:g}"
    if row["stats"] is not None and row["stats"].get("limiter_pairs"):
        label += " pairs"  # (the limiter over the pairs themselves)
    line = (f"  {label:12s} C = {row['courant']:<4} steps {row['steps']:5d}  wall {row['wall_median']:7.2f} s"
            f"  cpu {row['cpu_median']:7.2f} s"
            f"  evaluations {row['evaluations']:9d}  rho_l1 {row['rho_l1']:.4f}  R {row['shock_radius']:.4f}"
            f"  rho_max {row['rho_max']:.3f}  dE {row['energy_rel_error']:.2e}"
            f"  dp {row['momentum_abs_error']:.1e}")
    if glob is not None:
        line += (f"  | wall {glob['wall_median'] / row['wall_median']:.2f}x, cpu "
                 f"{glob['cpu_median'] / row['cpu_median']:.2f}x, evaluations "
                 f"{glob['evaluations'] / row['evaluations']:.2f}x fewer, rho_l1 "
                 f"{row['rho_l1'] / glob['rho_l1']:.3f} of global")
    print(line, flush=True)


def _default_hot():
    from lagrange2c.simulate.blocksteps import HOT_FRACTION

    return HOT_FRACTION


def _hot():
    """The hot fraction of the default block setting in this run."""
    return _default_hot() if HOT[0] is None else HOT[0]


def _case(text):
    """SCENE:N, a Sedov scene at N particles a side."""
    name, _, n = text.partition(":")
    if name not in ("sedov_2d", "sedov_3d") or not n.isdigit() or int(n) < 8:
        raise argparse.ArgumentTypeError(f"expected sedov_2d:N or sedov_3d:N (N >= 8), got {text[:40]!r}")
    return name, int(n)


def _courants(text):
    """A comma-separated list of Courant numbers in (0, 1], or 'none' (no run)."""
    if text.strip().lower() == "none":
        return ()
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected Courant numbers like 0.5,0.45, got {text[:40]!r}") from None
    if not values or not all(0.0 < v <= 1.0 for v in values):
        raise argparse.ArgumentTypeError(f"Courant numbers must be in (0, 1], got {text[:40]!r}")
    return values


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--only", choices=("sedov_2d", "sedov_3d"), help="one scene of the two")
    ap.add_argument("--hot", type=float, default=None, metavar="F",
                    help="the hot fraction of the default block setting (default: blocksteps.HOT_FRACTION)")
    ap.add_argument("--case", action="append", type=_case, metavar="SCENE:N",
                    help="a scene at a resolution instead of the default cases (repeatable)")
    ap.add_argument("--profile", action="store_true",
                    help="only the subset evaluation's split (see profile; --case sedov_2d:N or sedov_3d:N)")
    ap.add_argument("--split", action="store_true",
                    help="only where a block run's CPU goes (C = 0.5; --case, default sedov_2d:128)")
    ap.add_argument("--skip-own", action="store_true",
                    help="leave out h2's setting (every particle on its own criterion): in 2D it reached "
                         "equal error at no resolution measured, and at n >= 128 its runs cost minutes")
    ap.add_argument("--block-courants", type=_courants, metavar="C,C,...",
                    help=f"the block runs' Courant numbers, searched in this order (default {COURANTS})")
    ap.add_argument("--global-courants", type=_courants, metavar="C,C,...",
                    help="the global step's beside the scene's, upward (default 0.4,0.5; 'none': the "
                         "scene's alone, its cheapest setting where its 0.4 is known not at equal error)")
    ap.add_argument("--through-outputs", action="store_true",
                    help="block runs whose cycles run through the output times (snapshots predicted); "
                         "default: every output time a full sync point (the cycles cut there)")
    ap.add_argument("--pair-limiter", action=argparse.BooleanOptionalAction, default=None,
                    help="block runs with the limiter over the pairs themselves (run_scene's "
                         "block_pair_limiter=True; --no-pair-limiter: over the levels' blocks of "
                         "cells); absent: blocksteps.LIMITER_PAIRS")
    ap.add_argument("--both-limiters", action="store_true",
                    help="the default block setting twice, with the limiter over the pairs and over "
                         "the cells, against the same global runs (the ratios of one run)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results/block_steps.json"))
    args = ap.parse_args(argv)
    if args.hot is not None and not 0.0 < args.hot <= 1.0:
        ap.error(f"--hot must be in (0, 1], got {args.hot}")
    HOT[0] = args.hot
    SKIP_OWN[0] = args.skip_own
    SYNC[0] = not args.through_outputs
    PAIRS[0] = args.pair_limiter
    BOTH[0] = args.both_limiters
    SEARCH["block"] = args.block_courants if args.block_courants is not None else COURANTS
    SEARCH["global"] = args.global_courants if args.global_courants is not None else GLOBAL_COURANTS
    if args.profile:  # (--case SCENE:N: another scene or resolution; 3D to half its t_end)
        for name, n in args.case or [("sedov_2d", 64)]:
            profile(n=n, name=name, t=0.05 if name == "sedov_2d" else 0.025)
        return
    if args.split:
        for name, n in args.case or [("sedov_2d", 128)]:
            split(name, n)
        return
    cases = [("sedov_2d", 32), ("sedov_3d", 12)] if args.quick else [("sedov_2d", 64), ("sedov_3d", 16)]
    cases = args.case or [c for c in cases if args.only in (None, c[0])]
    load = os.getloadavg()
    print(f"load average at the start {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}", flush=True)
    results = [case(name, n, max(1, args.repeats)) for name, n in cases]
    end = os.getloadavg()
    print(f"load average at the end {end[0]:.1f} {end[1]:.1f} {end[2]:.1f}")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({"load_average": {"start": load, "end": end}, "cases": results},
                                         indent=2, default=float) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
