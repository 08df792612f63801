"""Golden emitted C for every example spec.

    python -m lagrange2c.verify.golden           # regenerate generated/<name>/ (review the diff!)
    python -m lagrange2c.verify.golden --check   # exit 1 if any file differs

The spec is loaded under its repository-relative path (``examples/NAME.toml``)
so the header comment, and hence the files, do not depend on the checkout.

``emit`` writes ``l2c_runtime.h`` beside every model; it depends on no model, so the
golden files hold it once, as ``generated/l2c_runtime.h`` (one diff to review when
it changes; compile a golden model with ``-I generated``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from lagrange2c.api import Model
from lagrange2c.emit.codegen import RUNTIME_HEADER
from lagrange2c.fileio import write_text
from lagrange2c.front.spec import loads_spec

ROOT = Path(__file__).resolve().parents[2]

# What users emit beyond a plain spec, kept golden too: `lagrange2c emit SPEC --integrator
# --dissipation JSON` as {folder under generated/: (example, dissipation table)}.
INTEGRATOR_VARIANTS = {
    "entropy_gas_1d_integrator": ("entropy_gas_1d", {
        "viscosity": {"alpha": 1.0, "beta": 2.0},
        "conductivity": {"alpha": 1.0},
        "switch": {"alpha_min": 0.1, "alpha_max": 1.0},
    }),
    "polytrope_2d_integrator": ("polytrope_2d", {}),
}


# Specs with [codegen] runtime_parameters, kept golden: {folder: (example, the run-time
# parameters, None or the dissipation of `emit --integrator` with its run-time
# coefficients)} (an example file with the key would not parse at older commits, which
# benchmarks/compare_emitted.py emits the examples with).
RUNTIME_VARIANTS = {
    "adaptive_polytrope_3d_runtime": ("adaptive_polytrope_3d", ("K", "gamma"), None),
    "entropy_gas_1d_integrator_runtime": ("entropy_gas_1d", ("gamma",), {
        **INTEGRATOR_VARIANTS["entropy_gas_1d_integrator"][1], "runtime_parameters": "all"}),
}


def example_specs(root=ROOT):
    """The particle-model examples (a [continuum] spec has no C to emit)."""
    from lagrange2c.continuum.spec import has_continuum_section

    return sorted(p for p in (root / "examples").glob("*.toml") if not has_continuum_section(p))


def _model(spec_path, root):
    rel = spec_path.relative_to(root).as_posix()
    return Model(loads_spec(spec_path.read_text(), source=rel))


def _under(folder, files):
    """The model's files under generated/folder/, the shared runtime header once beside them."""
    return {Path("generated") / (name if name == RUNTIME_HEADER else f"{folder}/{name}"): text
            for name, text in files.items()}


def golden_files(spec_path, root=ROOT):
    """{path under generated/: expected text} for one example spec."""
    model = _model(spec_path, root)
    return _under(model.name, model.source.files())


def variant_files(folder, root=ROOT):
    """{path under generated/: expected text} for one of INTEGRATOR_VARIANTS."""
    from lagrange2c.simulate.driver import with_integrator

    example, dissipation = INTEGRATOR_VARIANTS[folder]
    model = with_integrator(_model(root / "examples" / f"{example}.toml", root), dissipation)
    return _under(folder, model.source.files())


def runtime_variant_files(folder, root=ROOT):
    """{path under generated/: expected text} for one of RUNTIME_VARIANTS."""
    import dataclasses

    from lagrange2c.simulate.driver import with_integrator

    example, names, dissipation = RUNTIME_VARIANTS[folder]
    model = _model(root / "examples" / f"{example}.toml", root)
    model = Model(dataclasses.replace(model.spec, runtime_parameters=names), model.build_options)
    if dissipation is not None:
        model = with_integrator(model, dissipation)
    return _under(folder, model.source.files())


def all_golden_files(root=ROOT):
    files = {}
    for spec in example_specs(root):
        files.update(golden_files(spec, root))
    for folder in INTEGRATOR_VARIANTS:
        files.update(variant_files(folder, root))
    for folder in RUNTIME_VARIANTS:
        files.update(runtime_variant_files(folder, root))
    return files


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m lagrange2c.verify.golden", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", action="store_true", help="compare only; exit 1 on a difference")
    args = ap.parse_args(argv)
    different = []
    for rel, text in all_golden_files().items():
        path = ROOT / rel
        if not path.exists() or path.read_text() != text:
            different.append(rel)
            if not args.check:
                path.parent.mkdir(parents=True, exist_ok=True)
                write_text(path, text)
    verb = "differ" if args.check else "rewritten"
    for rel in different:
        print(f"{verb}: {rel}")
    print(f"{len(different)} golden file(s) {verb}")
    return 1 if (args.check and different) else 0


if __name__ == "__main__":
    sys.exit(main())
