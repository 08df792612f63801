#!/usr/bin/env python
"""Which emitted cases differ from REF's, and by how much (a change meant to move
only the rounding, e.g. session 17's f'(q)/q in vector builds).

    python benchmarks/rounding_vs_ref.py --ref main

compare_emitted.py's cases, states and paths (the cell list with 1 and 2 threads, host
lists, the stages one at a time), and its advance scenes; where compare_emitted.py stops
at the first difference, this prints every case: bit-identical, or the largest
norm-wise relative difference over its outputs (max |new - old| / max |old| per
output, as common.rel_err and tests/test_vectorise_equivalence.py), the output and the
path.  Exit status 1 if any exceeds --tol (default 1e-13, issue #15's bound).
"""

from __future__ import annotations

import argparse
import sys

import compare_emitted as ce
import numpy as np


def rel(ref: np.ndarray, got: np.ndarray) -> float:
    scale = float(np.max(np.abs(ref))) if ref.size else 0.0
    diff = float(np.max(np.abs(got - ref))) if ref.size else 0.0
    return diff / scale if scale > 0 else diff


def case_difference(text, source, old, n=400, seeds=(1, 2)):
    """(largest relative difference, output, path) of one spec case against REF's build."""
    from lagrange2c.api import loads
    from lagrange2c.run.runtime import particle_state
    from lagrange2c.verify.check import random_state

    new = loads(text, source=source)
    built = ce.built_old(new, old)
    worst = (0.0, "", "")
    for seed in seeds:
        st = random_state(new.spec, n, seed=seed)
        cols = particle_state(new.equations, st["x"], st["v"], st["m"], st["h"], st["fields"] or None)
        before, after = ce.runs(built, cols), ce.runs(new.compiled, cols)
        for path, outputs in before.items():
            for k, ref in outputs.items():
                got = after[path][k]
                if not np.array_equal(ref, got, equal_nan=True):
                    worst = max(worst, (rel(ref, got), k, path))
    return worst


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ref", default="main")
    ap.add_argument("-n", type=int, default=400)
    ap.add_argument("--tol", type=float, default=1e-13)
    args = ap.parse_args(argv)
    specs = ce.cases()
    old = ce.emit_at(args.ref, {case: ("spec", *spec) for case, spec in specs.items()})
    bad = 0
    for case, (text, source) in specs.items():
        d, k, path = case_difference(text, source, old[case], n=args.n)
        print(f"{case}: " + ("bit-identical" if (d, k) == (0.0, "") else f"differs: {d:.2e} ({k}, {path})"),
              flush=True)
        bad += d > args.tol
    for name, n in ce.ADVANCE.items():  # (scenes: bit-identity, or compare_emitted's message)
        scene_old = ce.emit_at(args.ref, {"s": ("scene", name, n)})["s"]
        try:
            values, steps = ce.compare_advance(name, n, scene_old)
            print(f"advance {name}: bit-identical after {steps} steps ({values} values)", flush=True)
        except SystemExit as e:
            print(f"advance {name}: {e}", flush=True)
    print(f"{bad} case(s) beyond {args.tol:g}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
