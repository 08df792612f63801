#!/usr/bin/env python
"""Where NAME_evaluate's time goes, phase by phase, with 1 and 2 threads (CPU time).

    python benchmarks/profile_phases.py --dim 3 --sizes 1e4 1e5 1e6 --threads 1 2
    python benchmarks/profile_phases.py --dim 3 --sizes 1e4 1e6 --threads 1 2 --ref main --rounds 5

(The second: no profile; this tree's C against the C that commit REF emits for the same
spec, timed in alternating rounds, medians and the rounds' median ratio.)

For examples/polytrope_{1,2,3}d.toml (the default build: vector in 3D) and each N, the
state of bench_simd.py (common.make_state, shuffled) is evaluated by a C driver
(-O3 -march=native -fopenmp and the vector flags, a workspace kept between calls):
the best process CPU time of --reps calls, and, where ``perf`` runs, a cpu-clock
profile (OMP_WAIT_POLICY=passive: a thread waiting at a barrier sleeps and is not
sampled) split by function and thread.  The outlined OpenMP functions are the
parallel phases (the passes, the copies into cell order, l2c_scatter: the copies
back); l2c_cells_build and the driver's own body run on one thread.  The kernel's
samples, mostly the driver reading the state and the first call faulting in the
workspace, are listed but not counted as serial (the timed calls reuse the workspace).  The serial share s of a one-thread profile predicts two threads' speed-up as
1 / (s + (1 - s) / 2) (Amdahl), which on a machine shared with other jobs is a fairer
figure than a two-thread wall time: two threads there are time-sliced onto one core.
What the prediction leaves out is contention between the cores (memory bandwidth,
shared cache), which only a quiet machine's wall time shows (bench_simd.py).
"""

from __future__ import annotations

import argparse
import io
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tarfile
import tempfile
from collections import defaultdict
from pathlib import Path

import common
import numpy as np

DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include "@NAME@.h"
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
static double cpu(void)
{
    struct timespec t;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}
int main(int argc, char **argv)
{
    FILE *f = fopen(argv[1], "rb");
    const int reps = atoi(argv[2]), threads = atoi(argv[3]);
    double count = 0.0;
    if (!f || fread(&count, sizeof count, 1, f) != 1) return 2;
    const size_t n = (size_t)count;
    double *col[@COLUMNS@];
    for (int a = 0; a < @COLUMNS@; ++a) {
        col[a] = malloc(n * sizeof(double));
        if (!col[a] || fread(col[a], sizeof(double), n, f) != n) return 2;
    }
    fclose(f);
    double *out[@OUTPUTS@];
    for (int a = 0; a < @OUTPUTS@; ++a) out[a] = calloc(n, sizeof(double));
    @NAME@_particles p;
    memset(&p, 0, sizeof p);
    p.n = n;
@ASSIGN@
    @NAME@_options opt;
    memset(&opt, 0, sizeof opt);
    opt.num_threads = threads;
    opt.workspace = @NAME@_workspace_new();
    size_t bad = 0;
    double best = 1e300;
    for (int r = 0; r <= reps; ++r) { /* (the first call grows the workspace) */
        const double t0 = cpu();
        const int status = @NAME@_evaluate(&p, &opt, &bad);
        const double t = cpu() - t0;
        if (status) return 3;
        if (r > 0 && t < best) best = t;
    }
    printf("cpu %.6e\n", best);
    return 0;
}
"""

SERIAL = ("l2c_cells_build", "l2c_h_sum", "l2c_search_blocks", "l2c_first_flagged")


def phase(sym):
    """A readable phase name of a profiled symbol, and whether it runs on one thread."""
    if "_omp_fn" in sym:
        base = sym.split("._omp_fn")[0]
        for key, name in (("density_pass", "density pass"), ("force_pass", "force pass"),
                          ("particle_pass", "per-particle pass"), ("l2c_scatter", "copies back (l2c_scatter)"),
                          ("l2c_gather", "copies in (l2c_gather)"),
                          ("evaluate_with", "input checks (and copies in, before l2c_gather)"), ("l2c_h_max", "h max")):
            if key in base:
                return name, False
        return base, False
    if sym.startswith("[k]"):  # (mostly the driver's reading of the state and the first call's
        return "kernel (setup: reading the state, page faults)", False  # page faults: not timed)
    if any(s in sym for s in SERIAL):
        return "cell list build", True
    if sym.endswith("_evaluate_with") or sym.endswith("_evaluate"):
        return "driver body", True
    return "libm and other calls from the passes", False


def profile(exe, state, reps, threads):
    """{(phase, thread rank): share}, serial share, or None without perf."""
    if not shutil.which("perf"):
        return None
    with tempfile.TemporaryDirectory(prefix="l2c-perf-") as tmp:
        data = Path(tmp, "perf.data")
        env = dict(os.environ, OMP_WAIT_POLICY="passive")
        rec = subprocess.run(["perf", "record", "-q", "-e", "cpu-clock", "-F", "999", "-o", str(data), "--",
                              str(exe), str(state), str(reps), str(threads)], capture_output=True, env=env)
        if rec.returncode != 0:
            return None
        rep = subprocess.run(["perf", "report", "-i", str(data), "--sort", "pid,sym", "--stdio"],
                             capture_output=True, text=True)
    rows = []
    for line in rep.stdout.splitlines():
        m = re.match(r"\s*([\d.]+)%\s+(\d+):\S+\s+(\[.\])\s+(.*)$", line)
        if m:
            share, tid, kind, sym = float(m[1]), int(m[2]), m[3], m[4].strip()
            rows.append((share, tid, ("[k] " + sym) if kind == "[k]" else sym))
    if not rows:
        return None
    main_tid = min(tid for _, tid, _ in rows)  # (the process's first thread: OpenMP's master)
    tids = sorted({tid for _, tid, _ in rows})
    shares, serial = defaultdict(float), 0.0
    for share, tid, sym in rows:
        name, one = phase(sym)
        one = one and tid == main_tid
        shares[name, tids.index(tid)] += share
        serial += share if one else 0.0
    return shares, serial


EMIT_AT_REF = """
import sys
from lagrange2c.api import loads
loads(open(sys.argv[1]).read(), source=sys.argv[1]).write_c(sys.argv[2])
"""


def build(d, model, spec, tmp, ref=None):
    """The C driver of the spec's model, emitted by this tree (ref None) or by the
    package at commit ``ref`` (git archive, as compare_emitted.py), compiled in tmp."""
    from lagrange2c.run.jit import VECTOR_FLAGS

    name, arrays = model.name, model.equations.arrays
    columns = [*"xyz"[:d], *("v" + a for a in "xyz"[:d]), "m", "h"]
    outputs = [a.name for a in arrays if a.role in ("output", "inout") and a.name not in columns]
    assign = [f"    p.{c} = col[{k}];" for k, c in enumerate(columns)]
    assign += [f"    p.{o} = out[{k}];" for k, o in enumerate(outputs)]
    src = (DRIVER.replace("@NAME@", name).replace("@COLUMNS@", str(len(columns)))
           .replace("@OUTPUTS@", str(len(outputs))).replace("@ASSIGN@", "\n".join(assign)))
    tmp.mkdir(parents=True, exist_ok=True)
    if ref is None:
        model.write_c(tmp)
    else:
        tree = tmp / "tree"
        tree.mkdir()
        archive = subprocess.run(["git", "archive", ref, "lagrange2c", "templates", "pyproject.toml"],
                                 cwd=common.HERE.parent, capture_output=True, check=True).stdout
        with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
            tar.extractall(tree, filter="data")
        subprocess.run([sys.executable, "-c", EMIT_AT_REF, str(spec), str(tmp)], cwd=tree, check=True)
    Path(tmp, "driver.c").write_text(src)
    exe = tmp / "driver"
    cmd = [*common._cc(), "-std=c99", "-O3", "-g", "-march=native", "-fopenmp", *VECTOR_FLAGS, f"-I{tmp}",
           str(tmp / "driver.c"), str(tmp / f"{name}.c"), "-o", str(exe), "-lm"]
    subprocess.run(cmd, check=True)
    return exe


def best_cpu(exe, state, reps, thr):
    """The best CPU time of reps calls (seconds), or None if the driver failed."""
    run = subprocess.run([str(exe), str(state), str(reps), str(thr)], capture_output=True, text=True)
    return float(run.stdout.split()[1]) if run.returncode == 0 else None


def compare(exes, states, args):
    """This tree's C against REF's, alternating in each round (a slow spell hits both):
    per N and thread count, the median of the rounds' best-of CPU times, per particle."""
    print(f"{'N':>8} {'thr':>3} {'this us/p':>9} {'ref us/p':>9} {'this/ref':>8}   (medians of {args.rounds} "
          f"rounds of best-of-{args.reps} CPU times; rounds' ratios: median)")
    rows = []
    for n, state in states:
        for thr in args.threads:
            t = {"this": [], "ref": []}
            for _ in range(args.rounds):
                for key, exe in exes.items():
                    t[key].append(best_cpu(exe, state, args.reps, thr))
            ratio = statistics.median(a / b for a, b in zip(t["this"], t["ref"]))
            this, ref = (statistics.median(t[k]) / n * 1e6 for k in ("this", "ref"))
            rows.append(dict(n=n, threads=thr, this_us=this, ref_us=ref, ratio=ratio, times=t))
            print(f"{n:>8} {thr:>3} {this:>9.3f} {ref:>9.3f} {ratio:>8.3f}", flush=True)
    for thr in args.threads:  # time per particle, largest N over smallest, each build
        mine = [r for r in rows if r["threads"] == thr]
        if len(mine) > 1:
            print(f"  {thr} thread(s): time per particle N = {mine[-1]['n']} over N = {mine[0]['n']}: this "
                  f"{mine[-1]['this_us'] / mine[0]['this_us']:.3f}x, ref {mine[-1]['ref_us'] / mine[0]['ref_us']:.3f}x")
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dim", type=int, default=3)
    ap.add_argument("--sizes", type=float, nargs="+", default=[1e4, 1e5, 1e6])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--ref", default=None,
                    help="no profile: time this tree's C against the C emitted at commit REF (e.g. main)")
    ap.add_argument("--rounds", type=int, default=5, help="with --ref: alternating rounds")
    ap.add_argument("--out", default=None, help="with --ref: a JSON file of the rounds")
    ap.add_argument("--periodic", action="store_true",
                    help="the state's unit cube as a periodic box: every particle has a full neighbourhood, so "
                         "the work per particle is the same at every N (in the open cube the surface's "
                         "particles, a larger share at small N, have fewer candidates)")
    args = ap.parse_args(argv)
    from lagrange2c.api import loads

    d = args.dim
    text = common.SPECS[d].read_text()
    if args.periodic:
        assert "[box]" not in text
        text += f"\n[box]\nsize = {[1.0] * d}\nperiodic = true\n"
    tmp = Path(tempfile.mkdtemp(prefix="l2c-phases-"))
    spec = tmp / common.SPECS[d].name
    spec.write_text(text)
    model = loads(text, source=str(spec))
    exe = build(d, model, spec, tmp)
    info = common.machine_info()
    print(f"{d}D {common.SPECS[d].name}{' in a periodic box' if args.periodic else ''} "
          f"(vector = {model.equations.vector}); {info['cpu']}, "
          f"{info['cores']} cores; load average {os.getloadavg()[0]:.1f}")
    states = []
    for n_target in args.sizes:
        x, v, m, h = common.make_state(d, int(n_target), seed=d)
        n = len(m)
        state = tmp / f"state_{n}.bin"
        np.concatenate([[n], *(x[:, k] for k in range(d)), *(v[:, k] for k in range(d)), m, h]).tofile(state)
        states.append((n, state))
    if args.ref:
        exes = {"this": exe, "ref": build(d, model, spec, tmp / "ref", args.ref)}
        rows = compare(exes, states, args)
        print(f"load average {os.getloadavg()[0]:.1f}; C in {tmp}")
        if args.out:
            Path(args.out).write_text(json.dumps({"machine": info, "args": vars(args), "rows": rows}, indent=1))
        return 0
    for n, state in states:
        for thr in args.threads:
            t = best_cpu(exe, state, args.reps, thr)
            if t is None:
                print(f"  N={n} threads={thr}: the driver failed")
                continue
            print(f"\nN = {n}, {thr} thread(s): best CPU time {t * 1e3:.1f} ms, {t / n * 1e6:.3f} us per particle "
                  f"(all threads' CPU)")
            prof = profile(exe, state, args.reps, thr)
            if prof is None:
                print("  (no perf profile)")
                continue
            shares, serial = prof
            for (ph, rank), share in sorted(shares.items(), key=lambda kv: -kv[1]):
                if share >= 0.3:
                    print(f"  {share:6.2f} %  thread {rank}  {ph}")
            s = serial / 100.0
            print(f"  on one thread: {serial:.2f} % of the samples"
                  + (f"; Amdahl: 2 threads {1 / (s + (1 - s) / 2):.2f}x one" if thr == 1 else ""))
    print(f"\n(C and driver in {tmp})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
