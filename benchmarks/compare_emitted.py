#!/usr/bin/env python
"""Bit-identity of the emitted C across a refactoring of the emitter.

    python benchmarks/compare_emitted.py                 # against `main`
    python benchmarks/compare_emitted.py --ref HEAD~3    # against any commit
    python benchmarks/compare_emitted.py --only advance  # the integrator's scenes alone

The package and templates at REF are exported into a temporary directory and run
in a subprocess to emit every example spec (and pair-once variants) as that commit
did; this tree emits the same specs.  Both are compiled by the JIT and evaluated on
the same random states along every path of the C (the cell list with 1 and 2
threads, the host neighbour lists, the two stages one at a time); every output
must agree bit for bit.  The ``advance`` cases emit scenes with their integrator
(walls, periodic boxes, adaptive h, dissipation, 1 to 3 dimensions) and take the
same steps of NAME_advance from the scene's initial state with both: every array
of the state, t and the step count must agree bit for bit.  Exit status 1 on the
first difference.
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

# the integrator's scenes: {scene: its resolution (Scene.initial's n)}, between them walls
# (dam_break, hydrostatic), periodic and open axes, adaptive and fixed h, with and without
# dissipation, 1 to 3 dimensions (225, 632, 128 and 512 particles)
ADVANCE = {"sod": 100, "dam_break": 10, "hydrostatic": 8, "sound_wave_3d": 8}
ADVANCE_STEPS = 24  # past a re-sort into cell order (every 16 steps)

# Runs in the exported tree at REF: {case: {"files": {file name: text}, "cdef": its
# declarations for cffi}} of every case on stdin, a spec ["spec", text, source] or a
# scene ["scene", name, n] (the old code is built against its own declarations: a new
# function or return code is not in it).
EMIT_OLD = """
import json, sys
from lagrange2c.api import loads
from lagrange2c.simulate.driver import scene_model
from lagrange2c.simulate.scenes import get
out = {}
for case, (kind, a, b) in json.load(sys.stdin).items():
    emitted = (loads(a, source=b) if kind == "spec" else scene_model(get(a), get(a).initial(b))).source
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


def built_old(new, old):
    """The model emitted at REF, compiled, with this tree's interface to it."""
    from lagrange2c.run.jit import build
    from lagrange2c.run.runtime import CompiledModel

    lib = build(f"{new.name}_old", old["files"], old["cdef"], main=f"{new.name}.c")
    return CompiledModel(new.equations, lib)


def compare(case, text, source, old, n=400, seeds=(1, 2)):
    from lagrange2c.api import loads
    from lagrange2c.run.runtime import particle_state
    from lagrange2c.verify.check import random_state

    new = loads(text, source=source)
    eqs = new.equations
    old = built_old(new, old)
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


def scene_columns(scene, state, eqs):
    """The scene's initial state as the C's columns, its switch at alpha_max (as
    simulate.driver.run_scene starts it)."""
    from lagrange2c.run.runtime import particle_state

    names = {a.name for a in eqs.arrays}
    fields = {k: np.asarray(v, dtype=float) for k, v in state.items() if k in names - {"x", "v", "m", "h"}}
    if "alpha" in names and "alpha" not in fields:
        fields["alpha"] = np.full(len(state["m"]), float(eqs.simulation.dissipation.switch_alpha_max))
    return particle_state(eqs, state["x"], state["v"], state["m"], state["h"], fields or None)


def compare_advance(name, n, old, steps=ADVANCE_STEPS):
    """ADVANCE_STEPS steps of NAME_advance (2 threads) with both builds of the scene
    (fewer where it reaches its t_end first); (values compared, steps taken)."""
    from lagrange2c.run.runtime import Integrator
    from lagrange2c.simulate.driver import scene_model
    from lagrange2c.simulate.scenes import get

    scene = get(name)
    state = scene.initial(n)
    new = scene_model(scene, state)
    cols = scene_columns(scene, state, new.equations)
    ends = []
    for compiled in (built_old(new, old), new.compiled):
        run = Integrator(compiled, cols, threads=2, courant=scene.courant, dt_min=1e-12 * scene.t_end)
        run.advance(scene.t_end, max_steps=steps)
        ends.append(run)
    before, after = ends
    if (before.t, before.steps) != (after.t, after.steps):
        raise SystemExit(f"{name}: advance: t, steps {before.t!r}, {before.steps} before, "
                         f"{after.t!r}, {after.steps} now")
    if after.steps != steps and not after.t >= scene.t_end:
        raise SystemExit(f"{name}: advance took {after.steps} steps, not {steps}, short of t_end")
    checked = 0
    for k, ref in {**before.arrays, "ids": before.ids}.items():
        got = after.ids if k == "ids" else after.arrays[k]
        if not np.array_equal(ref, got, equal_nan=True):
            bad = int(np.flatnonzero(~((ref == got) | (np.isnan(ref) & np.isnan(got))))[0])
            raise SystemExit(f"{name}: advance: {k} differs after {steps} steps (particle {bad}: "
                             f"{ref[bad]!r} before, {got[bad]!r} now)")
        checked += ref.size
    return checked, after.steps


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ref", default="main", help="the commit to compare with (default: main)")
    ap.add_argument("-n", type=int, default=400, help="particles per state")
    ap.add_argument("--only", choices=("evaluate", "advance"), help="one kind of case (default: both)")
    args = ap.parse_args(argv)
    specs = {} if args.only == "advance" else cases()
    scenes = {} if args.only == "evaluate" else ADVANCE
    old = emit_at(args.ref, {**{case: ("spec", *spec) for case, spec in specs.items()},
                             **{f"advance_{name}": ("scene", name, n) for name, n in scenes.items()}})
    for case, (text, source) in specs.items():
        values = compare(case, text, source, old[case], n=args.n)
        print(f"{case}: bit-identical ({values} values)")
    for name, n in scenes.items():
        values = compare_advance(name, n, old[f"advance_{name}"])
        print(f"advance {name}: bit-identical after {values[1]} steps ({values[0]} values)")
    print(f"all {len(specs) + len(scenes)} cases bit-identical to {args.ref}")


if __name__ == "__main__":
    main()
