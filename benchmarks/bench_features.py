"""Leave out what a scene does not need, measured: flops per interaction and lines of
emitted C for every example and built-in scene, and the code each feature adds.

    python benchmarks/bench_features.py            # prints both tables, writes results/features.json

A feature is "removed entirely" when none of its identifiers occur in the C with
the feature switched off (checked below, not just counted).
"""

from __future__ import annotations

import os

# numpy's BLAS threads would spin on the cores being timed
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import dataclasses
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from lagrange2c.api import Model, load, loads  # noqa: E402
from lagrange2c.emit.costs import c_lines, interaction_cost  # noqa: E402
from lagrange2c.simulate.driver import scene_model  # noqa: E402
from lagrange2c.simulate.scenes import SCENES  # noqa: E402
from lagrange2c.verify.golden import example_specs  # noqa: E402

BASE = """
name = "feature_{tag}"
dimension = {d}
[lagrangian]
density = "rho*v2/2 - rho*u{potential}"
[lagrangian.definitions]
u = "{u}"
[parameters]
g = 1.0
gamma = 1.4
{fields}
[kernel]
name = "cubic_spline"
[smoothing]
{smoothing}
{codegen}
"""


def variant(tag, d=2, potential=False, fields=False, adaptive=False, energy=True):
    text = BASE.format(tag=tag, d=d, potential=" - rho*g*y" if potential else "",
                       u="A*rho**(gamma - 1)/(gamma - 1)" if fields else "rho**(gamma - 1)/(gamma - 1)",
                       fields='[particles]\nfields = ["A"]' if fields else "",
                       smoothing='mode = "adaptive"\neta = 1.2' if adaptive else 'mode = "fixed"',
                       codegen="" if energy else "[codegen]\nenergy = false")
    return loads(text, source=f"<{tag}>")


def with_dissipation(model):
    from lagrange2c.ir.model import Simulation
    from lagrange2c.simulate.driver import dissipation_from

    diss = dissipation_from({"viscosity": {"alpha": 1.0, "beta": 2.0}})
    return Model(dataclasses.replace(model.spec, simulation=Simulation(dissipation=diss)))


def _gravity_term():
    """The C of the potential's force, -dPhi/dy = -g: the end of the ay_i line."""
    on = variant("potential", potential=True).source.source
    line = next(ln for ln in on.splitlines() if "const double ay_i" in ln)
    return line.strip().split("=", 1)[1].rsplit("+", 1)[-1].strip()  # e.g. "... - 1;"


def row(name, model):
    per_pass, (flops, calls) = interaction_cost(model.equations)
    return {"model": name, "flops_per_interaction": flops, "calls_per_interaction": calls,
            "passes": {k: v[0] for k, v in per_pass.items()}, "c_lines": c_lines(model.source)}


def main():
    rows = [row(p.stem, load(p)) for p in example_specs(ROOT)]
    for name, scene in SCENES.items():
        rows.append(row(f"scene:{name}", scene_model(scene, scene.initial(scene.default_n))))
    print(f"{'model':<34s} {'flops/int':>9s} {'calls':>5s} {'C lines':>8s}  per pass")
    for r in rows:
        print(f"{r['model']:<34s} {r['flops_per_interaction']:9d} {r['calls_per_interaction']:5d} "
              f"{r['c_lines']:8d}  {r['passes']}")

    base = variant("base")
    toggles = [  # (feature, model with it, identifiers that must vanish without it, model without)
        ("dimension 3 (vs 2)", variant("threed", d=3), ["dz", "vz", "az", "z_i"], base),
        ("adaptive h", variant("adaptive", adaptive=True), ["omega", "h_residual", "drho_dh"], base),
        ("dissipation", with_dissipation(base), ["viscosity", "vsig", "heating"], base),
        ("external potential", variant("potential", potential=True), [_gravity_term()], base),
        ("per-particle field", variant("fields", fields=True), ["A_i", "->A["], base),
        ("energy output", base, ["energy_i", "->energy"], variant("noenergy", energy=False)),
    ]
    print(f"\n{'feature':<22s} {'C lines off':>11s} {'on':>6s} {'flops off':>9s} {'on':>5s}  "
          "identifiers absent when off")
    toggle_rows = []
    for feature, model, idents, without in toggles:
        on = model.source.source + model.source.header
        off = (without.source.source + without.source.header).replace(without.name, "")
        absent = [i for i in idents if i not in off]
        present = [i for i in idents if i in on]
        f_off, f_on = interaction_cost(without.equations)[1][0], interaction_cost(model.equations)[1][0]
        toggle_rows.append({"feature": feature, "lines_off": c_lines(without.source),
                            "lines_on": c_lines(model.source), "flops_off": f_off,
                            "flops_on": f_on, "absent_when_off": absent,
                            "present_when_on": present})
        print(f"{feature:<22s} {c_lines(without.source):11d} {c_lines(model.source):6d} {f_off:9d} "
              f"{f_on:5d}  {', '.join(absent)} (present when on: {', '.join(present)})")
        assert absent, f"{feature}: its code is still there when switched off"
    out = ROOT / "benchmarks" / "results" / "features.json"
    out.write_text(json.dumps({"models": rows, "toggles": toggle_rows}, indent=2) + "\n")
    print(f"\nwrote {out}")


if __name__ == "__main__":
    main()
