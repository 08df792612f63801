#!/usr/bin/env python
"""Bit-identity of the emitted C across a refactoring of the emitter.

    python benchmarks/compare_emitted.py                 # against `main`
    python benchmarks/compare_emitted.py --ref HEAD~3    # against any commit

The package and templates at REF are exported into a temporary directory and run
in a subprocess to emit every example spec (and pair-once variants) as that commit
did; this tree emits the same specs.  Both are compiled by the JIT and evaluated on
the same random states along every path of the C (the cell list with 1 and 2
threads, the host neighbour lists, the two stages one at a time); every output
must agree bit for bit.  Exit status 1 on the first difference.
"""

from __future__ import annotations

import argparse
import io
import json
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

ONCE = '\n[codegen]\npair_loop = "once"\n'
ONCE_VARIANTS = ("polytrope_2d", "polytrope_3d", "self_gravitating_blob_3d", "entropy_gas_1d")
# periodic boxes (no example has one): the cell walks' image shifts, the host lists' floor
PERIODIC = {"polytrope_1d": "[true]", "polytrope_2d": "[true, false]", "polytrope_3d": "[false, true, true]",
            "adaptive_polytrope_3d": "[true, true, true]"}

# Runs in the exported tree at REF: {case: {"files": {file name: text}, "cdef": its
# declarations for cffi}} of every case on stdin (the old code is built against its own
# declarations: a new function or return code is not in it).
EMIT_OLD = """
import json, sys
from lagrange2c.api import loads
out = {}
for case, (text, source) in json.load(sys.stdin).items():
    emitted = loads(text, source=source).source
    out[case] = {"files": emitted.files(), "cdef": emitted.cdef}
json.dump(out, sys.stdout)
"""


def cases():
    """{case: (spec text, source name)}: the golden examples and pair-once variants."""
    from lagrange2c.verify.golden import example_specs

    out = {}
    for spec in example_specs(ROOT):
        text, source = spec.read_text(), f"examples/{spec.name}"
        out[spec.stem] = (text, source)
        if spec.stem in ONCE_VARIANTS:
            out[spec.stem + "_once"] = (text + ONCE, source)
        if spec.stem in PERIODIC:
            flags = PERIODIC[spec.stem]
            box = f"\n[box]\nsize = [{', '.join(['1.0'] * flags.count(','))}{', ' if ',' in flags else ''}1.0]\n"
            out[spec.stem + "_periodic"] = (text + box + f"periodic = {flags}\n", source)
            if spec.stem == "polytrope_2d":
                out[spec.stem + "_periodic_once"] = (text + box + f"periodic = {flags}\n" + ONCE, source)
    return out


def emit_at(ref, specs):
    """The files and cffi declarations each case's spec emitted at commit ``ref``."""
    archive = subprocess.run(["git", "archive", ref, "lagrange2c", "templates", "pyproject.toml"],
                             cwd=ROOT, capture_output=True, check=True).stdout
    with tempfile.TemporaryDirectory(prefix="l2c-old-") as tmp:
        with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
            tar.extractall(tmp, filter="data")
        proc = subprocess.run([sys.executable, "-c", EMIT_OLD], cwd=tmp, input=json.dumps(specs),
                              capture_output=True, text=True, check=True)
    return json.loads(proc.stdout)


def all_pairs(n):
    """Host lists naming every particle for every i (valid for any reach)."""
    return np.arange(n + 1, dtype=np.uintp) * n, np.tile(np.arange(n, dtype=np.uintp), n)


def runs(compiled, cols):
    """{path: outputs} along every path through the C."""
    n = len(cols["m"])
    out = {f"cells, {t} threads": compiled.evaluate_columns(cols, threads=t, workspace=None)
           for t in (1, 2)}
    out["host lists"] = compiled.evaluate_columns(cols, threads=2, neighbours=all_pairs(n))
    staged = compiled.evaluate_columns(cols, stage="density")
    out["stages"] = compiled.evaluate_columns(cols, stage="forces", outputs=staged)
    return out


def compare(case, text, source, old, n=400, seeds=(1, 2)):
    from lagrange2c.api import loads
    from lagrange2c.run.jit import build
    from lagrange2c.run.runtime import CompiledModel, particle_state
    from lagrange2c.verify.check import random_state

    new = loads(text, source=source)
    eqs = new.equations
    old_lib = build(f"{new.name}_old", old["files"], old["cdef"], main=f"{new.name}.c")
    old = CompiledModel(eqs, old_lib)
    checked = 0
    for seed in seeds:
        st = random_state(new.spec, n, seed=seed)
        cols = particle_state(eqs, st["x"], st["v"], st["m"], st["h"], st["fields"] or None)
        before, after = runs(old, cols), runs(new.compiled, cols)
        for path, outputs in before.items():
            for k, ref in outputs.items():
                got = after[path][k]
                if not np.array_equal(ref, got, equal_nan=True):
                    bad = int(np.flatnonzero(~((ref == got) | (np.isnan(ref) & np.isnan(got))))[0])
                    raise SystemExit(f"{case}: {path}: {k} differs (seed {seed}, particle {bad}: "
                                     f"{ref[bad]!r} before, {got[bad]!r} now)")
                checked += ref.size
    return checked


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ref", default="main", help="the commit to compare with (default: main)")
    ap.add_argument("-n", type=int, default=400, help="particles per state")
    args = ap.parse_args(argv)
    specs = cases()
    old = emit_at(args.ref, specs)
    for case, (text, source) in specs.items():
        values = compare(case, text, source, old[case], n=args.n)
        print(f"{case}: bit-identical ({values} values)")
    print(f"all {len(specs)} cases bit-identical to {args.ref}")


if __name__ == "__main__":
    main()
