"""The CUDA target against the C target on the same machine, 3D, fixed and adaptive h.

    python benchmarks/gpu/bench.py [--sizes 1e5 1e6 4e6] [--repeat 5]

The case is bench_step.py's: examples/polytrope_3d.toml (Wendland C4), a jittered unit-cube
lattice with h = 1.3 dx, masses varied by 5 %, shuffled in memory; adaptive h is the same spec
with [smoothing] mode = "adaptive" (eta = 1.3), started from its converged h.  Per size:

* eval: one evaluation (cell list, reorder, every pass), GPU against the C on every core;
* force: the force kernel alone, its interactions per second and its share of the card's
  FP64 (non-tensor) peak, from the flops per interaction of emit/costs.py (the pair
  count within the kernel reach from the C baseline's counter, pairs counted from both sides);
* step: one leapfrog step (kick, drift, evaluation, kick) on the device against the C's;
* diff: the largest relative difference (verify.check.relative_difference) between the
  GPU's and the C's results (adaptive h: both h solves run to 1e-14 for this check).

Medians of --repeat timed calls after one warm-up, in the same process.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # benchmarks/: common, bench_step

import common  # noqa: E402
import numpy as np  # noqa: E402
from bench_step import models  # noqa: E402
from common import Baseline, make_state  # noqa: E402

#: FP64 flops per clock and multiprocessor (FMA = 2) of the non-tensor units, by compute capability
CHECK_TOLERANCE = 1e-14
FP64_PER_CLOCK_AND_SM = {(9, 0): 128, (8, 0): 64, (7, 0): 64, (10, 0): 128}


def median_time(fn, calls):
    fn()
    times = []
    for _ in range(calls):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


#: the data sheets' FP64 (non-tensor) peaks, where the attributes do not give the clock
DATASHEET_FP64 = {"H100 PCIe": 25.6e12, "H100": 33.5e12, "H200": 33.5e12, "A100": 9.7e12}


def fp64_peak(device):
    """(FP64 peak in flop/s, compute capability, SMs, clock in Hz) of a CudaDevice: SMs x
    boost clock x the FP64 lanes' flops per clock, else the data sheet's figure."""
    if not hasattr(device, "attribute"):  # (--emulate)
        return float("nan"), (0, 0), 0, 0.0
    cc = (device.attribute("CU_DEVICE_ATTRIBUTE_COMPUTE_CAPABILITY_MAJOR"),
          device.attribute("CU_DEVICE_ATTRIBUTE_COMPUTE_CAPABILITY_MINOR"))
    sms = device.attribute("CU_DEVICE_ATTRIBUTE_MULTIPROCESSOR_COUNT")
    try:
        clock_hz = device.attribute("CU_DEVICE_ATTRIBUTE_CLOCK_RATE") * 1e3  # (kHz: the boost clock)
    except Exception:  # (deprecated attribute: CUDA 13 may refuse it)
        clock_hz = 0.0
    per = FP64_PER_CLOCK_AND_SM.get(cc)
    if per and clock_hz > 0:
        return sms * clock_hz * per, cc, sms, clock_hz
    sheet = next((v for k, v in DATASHEET_FP64.items() if k in device.description), float("nan"))
    return sheet, cc, sms, clock_hz


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=float, nargs="+", default=[1e5, 1e6, 4e6])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--cpu-repeat", type=int, default=3)
    ap.add_argument("--emulate", action="store_true",
                    help="the kernels as host C (run/cuda.EmulatedDevice): checks this script without "
                         "a GPU, at small --sizes; its times mean nothing")
    args = ap.parse_args(argv)

    from lagrange2c.emit.costs import interaction_cost
    from lagrange2c.emit.cuda import cuda_source
    from lagrange2c.run.cuda import CudaDevice, DeviceIntegrator, DeviceModel, EmulatedDevice, spec_tolerance
    from lagrange2c.run.runtime import Integrator, particle_state
    from lagrange2c.verify.check import relative_difference

    built = models(3)
    base = Baseline(3, common.kernel_of_spec(3))
    cores = os.cpu_count()
    print(f"{'smoothing':>9} {'N':>8} | {'CPU eval ms':>11} {'GPU eval ms':>11} {'ratio':>6} | "
          f"{'force ms':>8} {'Gint/s':>7} {'FP64 %':>6} | {'CPU step ms':>11} {'GPU step ms':>11} "
          f"{'ratio':>6} | {'max rel diff':>12}", flush=True)
    for mode, model in built.items():
        eqs = model.equations
        src = cuda_source(eqs)
        device = EmulatedDevice(src) if args.emulate else CudaDevice(src)
        peak, cc, sms, clock = fp64_peak(device)
        per_pass, _ = interaction_cost(eqs)
        force = [ps.name for ps in eqs.passes if ps.neighbours and ps is not eqs.passes[0]][-1]
        if mode == "fixed":
            print(f"# {device.description}: compute capability {cc[0]}.{cc[1]}, {sms} SMs at "
                  f"{clock / 1e9:.2f} GHz, FP64 peak {peak / 1e12:.1f} TFLOP/s; CPU: {cores} cores "
                  f"(the C with OpenMP, all of them)", flush=True)
        print(f"# {mode}: flops per interaction {dict((k, v[0]) for k, v in per_pass.items())}", flush=True)
        for n_target in args.sizes:
            x, v, m, h = make_state(3, n_target, seed=3)
            n = len(m)
            cols = particle_state(eqs, x, v, m, h)
            compiled = model.compiled
            if eqs.adaptive:  # start from converged h, as every step after the first
                cols["h"] = compiled.evaluate_columns(cols, threads=0)["h"]
            pairs = base.count_pairs(x, cols["h"], threads=cores)
            outs = {a.name: np.empty(n) for a in eqs.arrays_with_role("output")}

            def cpu_eval():
                return compiled.evaluate_columns(cols, threads=0, outputs=dict(
                    outs, **{a.name: cols[a.name].copy() for a in eqs.arrays_with_role("inout")}))
            t_cpu = median_time(cpu_eval, args.cpu_repeat)
            ref = cpu_eval()

            dm = DeviceModel(eqs, n, device, src)
            dm.upload(cols)
            dm.clear_status()

            def gpu_eval():
                dm.evaluate()
                device.synchronize()
            t_gpu = median_time(gpu_eval, args.repeat)
            dm.check("evaluation")
            if eqs.adaptive:  # both h solves to 1e-14: the spec's 1e-8 would be the difference
                ref = compiled.evaluate_columns(cols, threads=0, h_tolerance=CHECK_TOLERANCE)
                dm.set_h_tolerance(CHECK_TOLERANCE)
                dm.evaluate()
                dm.set_h_tolerance(spec_tolerance(eqs))
            got = dm.download(list(ref))
            diff = max(relative_difference(got, ref).values())

            def force_alone():
                dm.launch(force)
                device.synchronize()
            t_force = median_time(force_alone, args.repeat)
            rate = pairs / t_force
            fp64 = rate * per_pass[force][0] / peak

            integ = DeviceIntegrator(dm, cols, dt_fixed=1e-7)
            integ.advance(0.0)  # the first evaluation
            integ.set_stop(np.inf)
            k = 10

            def gpu_steps():
                integ.queue_steps(k)
                device.synchronize()
            t_gpu_step = median_time(gpu_steps, max(3, args.repeat // 2)) / k
            dm.check("steps")

            def cpu_steps():  # (advance ends with an evaluation at the final state: not a step)
                c = Integrator(compiled, cols, threads=0, dt_fixed=1e-7)
                c.advance(0.0)
                t0 = time.perf_counter()
                c.advance(np.inf, max_steps=3)
                return (time.perf_counter() - t0 - t_cpu) / 3
            t_cpu_step = statistics.median(cpu_steps() for _ in range(args.cpu_repeat))
            print(f"{mode:>9} {n:>8} | {t_cpu * 1e3:>11.2f} {t_gpu * 1e3:>11.2f} {t_cpu / t_gpu:>6.1f} | "
                  f"{t_force * 1e3:>8.2f} {rate / 1e9:>7.2f} {100 * fp64:>6.1f} | {t_cpu_step * 1e3:>11.2f} "
                  f"{t_gpu_step * 1e3:>11.2f} {t_cpu_step / t_gpu_step:>6.1f} | {diff:>12.2e}", flush=True)
        getattr(device, "close", lambda: None)()
    print("# ratio: CPU time / GPU time (higher: the GPU is faster); Gint/s: pair interactions of the "
          "force kernel per second, each pair once per side")


if __name__ == "__main__":
    from lagrange2c.run.cuda import CudaUnavailable

    try:
        main()
    except CudaUnavailable as exc:
        sys.exit(f"bench.py: {exc} (--emulate checks this script without one)")
