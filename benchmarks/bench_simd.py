#!/usr/bin/env python
"""The vectorised CPU lowering ([codegen] vector = true) against the scalar loops.

    python benchmarks/bench_simd.py --quick     # 3D 1e5, 1D/2D 1e4 and 1e5 (a few minutes)
    python benchmarks/bench_simd.py             # also 1e6 (3D: --sizes3 1e5 1e6)

For each of examples/polytrope_{1,2,3}d.toml (fixed h) and N, one state
(common.make_state, shuffled) is evaluated by

* vec:  the spec with [codegen] vector = true, built with -march=native
* sca:  the same spec with vector = false, the same flags (the loops before this lowering)
* old:  vector = false without -fno-math-errno -fno-trapping-math: the code and flags of before
* mix:  (3D) vector = true with [codegen] precision = "mixed" (float32 pairs and cell tiles,
  docs/precision.md), checked against sca to the documented bound (MIXED_BOUND), not TOL
* base: benchmarks/baseline/sph_baseline.c (common.Baseline, its own flags)
* tile: the tile entry points (NAME_tile_blocks, docs/embedding.md "Tiles for task-based
  hosts") driven by examples/tile_host/tile_host.c (its own cells, 1/2 of the reach,
  pruned by box distance) on the vec build, -fopenmp.  The host times the tiles and
  NAME_evaluate in one process (best of --repeat each, from C: no Python call in
  the time); built against the sca model too, its NAME_evaluate is sca from C, and
  "vs sca" of the tile row is tile / that (two processes run one after the other),
  "vs base" tile / base's median (base timed from Python through ctypes)

First vec and sca are checked to agree (max|diff|/max|ref| per output <= 1e-13, the
norm-wise error of common.rel_err; 1 and 2 threads); then the three are timed in
alternating rounds (bench_eval.timeit_rounds: medians, and the median ratio per round).
The force stage alone (stage="forces", the density results given) is timed too.

Interactions: ordered pairs i != j within the kernel reach (common.Baseline.count_pairs);
each evaluation visits them in the density and in the force pass.  Flops per interaction
are counted from the emitted expressions (lagrange2c.emit.costs.interaction_cost, as
bench_features.py does).  % of peak: of 2 FMA units x 4 doubles x 2 flops x the clock
of /proc/cpuinfo (one core); printed beside it, a measured loop of independent 4-wide
FMAs (-O2 -march=native), which on a shared machine measures what is left of the core.
SWIFT's vectorised loop: 3-5e8 interactions/s per core (float32; Willis et al. 2017).

Writes benchmarks/results/simd.json.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import ctypes
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import common
from bench_eval import timeit_rounds
from common import Baseline, make_state, rel_err

from lagrange2c.run.precision import FLOAT32_BOUND  # (common put the checkout first on the path)

TOL = 1e-13
MIXED_BOUND = FLOAT32_BOUND  # (docs/precision.md: a mixed build's outputs against the double build's)
SWIFT = (3e8, 5e8)

_FMA_C = r"""
#include <immintrin.h>
double fma_flops(long iters)
{
    __m256d a[10], b = _mm256_set1_pd(1.0000001), c = _mm256_set1_pd(1e-9);
    for (int k = 0; k < 10; ++k) a[k] = _mm256_set1_pd(1.0 + k);
    for (long it = 0; it < iters; ++it)
        for (int k = 0; k < 10; ++k) a[k] = _mm256_fmadd_pd(a[k], b, c);
    __m256d s = a[0];
    for (int k = 1; k < 10; ++k) s = _mm256_add_pd(s, a[k]);
    double out[4];
    _mm256_storeu_pd(out, s);
    return out[0] + out[1] + out[2] + out[3];
}
"""


def measured_peak():
    """Flop/s of one core on independent FMAs (best of 5 runs), or None without AVX2/FMA."""
    with tempfile.TemporaryDirectory(prefix="l2c-fma-") as tmp:
        src, so = Path(tmp, "fma.c"), Path(tmp, "fma.so")
        src.write_text(_FMA_C)
        cmd = [*common._cc(), "-O2", "-march=native", "-shared", "-fPIC", str(src), "-o", str(so)]
        if subprocess.run(cmd, capture_output=True).returncode != 0:
            return None
        lib = ctypes.CDLL(str(so))
        lib.fma_flops.argtypes, lib.fma_flops.restype = [ctypes.c_long], ctypes.c_double
        iters, best = 20_000_000, float("inf")
        for _ in range(5):
            t0 = time.perf_counter()
            lib.fma_flops(iters)
            best = min(best, time.perf_counter() - t0)
        return iters * 10 * 4 * 2 / best


def nominal_peak():
    """2 FMA units x 4 doubles x 2 flops x the highest clock /proc/cpuinfo shows."""
    try:
        mhz = max(float(line.split(":")[1]) for line in open("/proc/cpuinfo") if line.startswith("cpu MHz"))
    except (OSError, ValueError):
        return None
    return 2 * 4 * 2 * mhz * 1e6


TILE_HOST = Path(__file__).resolve().parent.parent / "examples" / "tile_host" / "tile_host.c"


def tile_host(model, tmp):
    """examples/tile_host built against the model, -O3 -march=native -fopenmp and the
    vector flags (None if it does not build: no compiler, no OpenMP)."""
    from lagrange2c.run.jit import VECTOR_FLAGS

    model.write_c(tmp)
    exe = Path(tmp, "tile_host")
    name = model.name
    cmd = [*common._cc(), "-std=c99", "-O3", "-march=native", "-fopenmp", *VECTOR_FLAGS, f"-I{tmp}",
           f"-DMODEL_NAME={name}", f"-DMODEL_UPPER={name.upper()}", str(TILE_HOST),
           str(Path(tmp, f"{name}.c")), "-o", str(exe), "-lm"]
    return exe if subprocess.run(cmd, capture_output=True).returncode == 0 else None


def time_tiles(exe, x, v, m, h, threads, repeat, tmp):
    """(tiles s, evaluate s, agreement line) of the tile host on this state."""
    state = Path(tmp, "state.bin")
    d = x.shape[1]
    import numpy as np

    np.concatenate([[len(m)], *(x[:, k] for k in range(d)), *(v[:, k] for k in range(d)), m, h]).astype(
        np.float64).tofile(state)
    env = dict(os.environ, OMP_NUM_THREADS=str(threads))
    proc = subprocess.run([str(exe), "0", "--state", str(state), "--time", str(repeat)], capture_output=True,
                          text=True, env=env, timeout=3600)
    agree = next((line for line in proc.stdout.splitlines() if "agree" in line.lower()), proc.stderr.strip())
    timed = [line.split() for line in proc.stdout.splitlines() if line.startswith("time tiles")]
    if proc.returncode != 0 or not timed:
        return None, None, agree
    return float(timed[0][2]), float(timed[0][4]), agree


def models(d):
    from lagrange2c.api import loads
    from lagrange2c.run.jit import BuildOptions

    text = common.SPECS[d].read_text()
    out = {}
    builds = [("vec", "true", True, ""), ("sca", "false", True, ""), ("old", "false", False, "")]
    if d == 3:
        builds.append(("mix", "true", True, 'precision = "mixed"\n'))
    for tag, flag, flags, more in builds:
        opts = BuildOptions(march_native=True, vector_flags=flags)
        model = loads(text + f"\n[codegen]\nvector = {flag}\n{more}", source=str(common.SPECS[d]),
                      build_options=opts)
        model.compile()
        out[tag] = model
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="N up to 1e5")
    ap.add_argument("--dims", type=int, nargs="+", default=[3, 2, 1])
    ap.add_argument("--sizes", type=float, nargs="+", default=None, help="N of 1D and 2D")
    ap.add_argument("--sizes3", type=float, nargs="+", default=None, help="N of 3D")
    ap.add_argument("--threads", type=int, nargs="+", default=[1])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--no-tiles", action="store_true", help="leave out the tile host rows (slow at 1e6)")
    ap.add_argument("--out", default=str(common.RESULTS_DIR / "simd.json"))
    args = ap.parse_args(argv)
    from lagrange2c.emit.costs import interaction_cost
    from lagrange2c.run.runtime import particle_state

    sizes = [int(s) for s in (args.sizes or ([1e4, 1e5] + ([] if args.quick else [1e6])))]
    sizes3 = [int(s) for s in (args.sizes3 or [1e5])]
    info = common.machine_info()
    peak, nominal = measured_peak(), nominal_peak()
    print(f"machine: {info['cpu']}, {info['cores']} cores; {info['cc']}")
    print("double peak of one core: measured FMA loop "
          + (f"{peak / 1e9:.1f} GFLOP/s" if peak else "n/a")
          + "; 2 FMA x 4 doubles x 2 flops x clock "
          + (f"{nominal / 1e9:.1f} GFLOP/s" if nominal else "n/a"))
    # % of peak against the nominal figure: on a shared machine the FMA loop measures
    # what the other processes leave of the core, not the core
    ref_peak = nominal or peak

    def save(rows):  # (after each N too: a long run cut short keeps what it measured)
        path = Path(args.out)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(dict(machine=info, peak_measured=peak, peak_nominal=nominal,
                                        tolerance=TOL, rows=rows, args=vars(args)), indent=1))
        return path

    rows, ok = [], True
    for d in args.dims:
        built = models(d)
        tmp = tempfile.mkdtemp(prefix="l2c-tiles-")
        tmp_sca = tempfile.mkdtemp(prefix="l2c-tiles-")
        exe = exe_sca = None
        if not args.no_tiles:
            exe, exe_sca = tile_host(built["vec"], tmp), tile_host(built["sca"], tmp_sca)
            exe = exe if exe_sca is not None else None
        if exe is None and not args.no_tiles:
            print("  (the tile host did not build: no tile rows)")
        eqs = built["vec"].equations
        per_pass, (flops, _) = interaction_cost(eqs)
        force_flops = per_pass.get("force_pass", (0, 0))[0]
        base = Baseline(d)
        print(f"\n{d}D {common.SPECS[d].name}: {flops} flops/interaction ({per_pass})")
        print(f"{'N':>8} {'thr':>3} {'impl':>6} {'median ms':>10} {'Mint/s':>8} {'GFLOP/s':>8} "
              f"{'%peak':>6} {'vs sca':>7} {'vs base':>8}")
        for n_target in (sizes3 if d == 3 else sizes):
            x, v, m, h = make_state(d, n_target, seed=d)
            n = len(m)
            pairs = base.count_pairs(x, h, threads=2)
            cols = particle_state(eqs, x, v, m, h)
            for thr in sorted({1, 2} | set(args.threads)):  # agreement first
                got = {k: mod.compiled.evaluate_columns(cols, threads=thr) for k, mod in built.items()}
                errs = {f"{k}/{f}": rel_err(got["sca"][f], got[k][f]) for k in ("vec", "old") for f in got["sca"]}
                worst = max(errs.values())
                ok &= worst <= TOL
                print(f"  N={n} threads={thr}: vec vs sca max rel err {worst:.2e}"
                      + ("" if worst <= TOL else f"  !! above {TOL}: {errs}"))
                if "mix" in got:
                    mixed = max(rel_err(got["sca"][f], got["mix"][f]) for f in got["sca"])
                    ok &= mixed <= MIXED_BOUND
                    print(f"  N={n} threads={thr}: mix vs sca max rel err {mixed:.2e} (bound {MIXED_BOUND})")
            outs = {k: mod.compiled.evaluate_columns(cols, threads=1) for k, mod in built.items()}
            base_call = base.prepare(x, v, m, h)
            for thr in args.threads:
                def whole(k):
                    return lambda: built[k].compiled.evaluate_columns(cols, threads=thr, outputs=outs[k])

                def forces(k):
                    return lambda: built[k].compiled.evaluate_columns(cols, threads=thr, stage="forces",
                                                                      outputs=outs[k])
                timed = {"sca": whole("sca"), "vec": whole("vec"), "old": whole("old"),
                         **({"mix": whole("mix")} if "mix" in built else {}), "base": lambda: base_call(thr)}
                res = timeit_rounds(timed, args.repeat)
                res_f = timeit_rounds({"sca_f": forces("sca"), "vec_f": forces("vec"),
                                       **({"mix_f": forces("mix")} if "mix" in built else {})}, args.repeat)
                res.update(res_f)
                for impl, t in res.items():
                    f = force_flops if impl.endswith("_f") else flops
                    rate = pairs / t["median"]
                    gflops = rate * f / 1e9 if impl != "base" else float("nan")
                    pct = 100 * gflops * 1e9 / thr / ref_peak if ref_peak and impl != "base" else float("nan")
                    vs_sca = t["ratio"] if impl != "base" else float("nan")
                    vs_base = t["median"] / res["base"]["median"]
                    row = dict(dim=d, n=n, threads=thr, impl=impl, pairs=pairs, median_s=t["median"],
                               interactions_per_s=rate, interactions_per_s_core=rate / thr,
                               gflops=gflops, pct_peak=pct, time_over_scalar=vs_sca, time_over_base=vs_base,
                               flops_per_interaction=f if impl != "base" else None)
                    rows.append(row)
                    print(f"{n:>8} {thr:>3} {impl:>6} {t['median'] * 1e3:>10.2f} {rate / 1e6:>8.1f} "
                          f"{gflops:>8.2f} {pct:>6.1f} {vs_sca:>7.3f} {vs_base:>8.3f}", flush=True)
                if exe is not None:
                    t_tile, t_eval, agree = time_tiles(exe, x, v, m, h, thr, args.repeat, tmp)
                    _, t_sca, _ = time_tiles(exe_sca, x, v, m, h, thr, args.repeat, tmp_sca)
                    ok &= t_tile is not None and agree.startswith("agree")
                    print(f"    tile host: {agree}")
                    if t_tile is not None and t_sca is not None:
                        over = t_tile / t_eval
                        rate = pairs / t_tile
                        gflops = rate * flops / 1e9
                        pct = 100 * gflops * 1e9 / thr / ref_peak if ref_peak else float("nan")
                        row = dict(dim=d, n=n, threads=thr, impl="tile", pairs=pairs, best_s=t_tile,
                                   vec_in_host_best_s=t_eval, time_over_vec=over,
                                   interactions_per_s=rate, interactions_per_s_core=rate / thr, gflops=gflops,
                                   pct_peak=pct, time_over_scalar=t_tile / t_sca, sca_in_host_best_s=t_sca,
                                   time_over_base=t_tile / res["base"]["median"])
                        rows.append(row)
                        print(f"{n:>8} {thr:>3} {'tile':>6} {t_tile * 1e3:>10.2f} {rate / 1e6:>8.1f} "
                              f"{gflops:>8.2f} {pct:>6.1f} {row['time_over_scalar']:>7.3f} "
                              f"{row['time_over_base']:>8.3f}   (from C: tile/vec {over:.3f}, "
                              f"vec/sca {t_eval / t_sca:.3f})",
                              flush=True)
                v1 = res["vec"]["ratio"]
                print(f"    vec/sca time {v1:.3f} (speed-up {1 / v1:.2f}x), vs old {v1 / res['old']['ratio']:.3f}"
                      f", force stage "
                      f"{res_f['vec_f']['ratio']:.3f}; vec {pairs / res['vec']['median'] / thr:.2e} "
                      f"interactions/s per core (SWIFT: {SWIFT[0]:.0e}-{SWIFT[1]:.0e}, float32)")
                if "mix" in res:
                    m1 = res["mix"]["ratio"]
                    print(f"    mix (precision = \"mixed\"): mix/sca {m1:.3f}, mix/old {m1 / res['old']['ratio']:.3f}, "
                          f"mix/vec {m1 / v1:.3f}, force stage mix/sca {res_f['mix_f']['ratio']:.3f}; "
                          f"{pairs / res['mix']['median'] / thr:.2e} interactions/s per core")
                save(rows)
    print(f"\nagreement vec vs sca (<= {TOL}): {'OK' if ok else 'FAILED'}")
    print(f"wrote {save(rows)}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
