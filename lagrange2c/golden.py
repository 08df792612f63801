"""Golden emitted C for every example spec.

    python -m lagrange2c.golden           # regenerate generated/<name>/ (review the diff!)
    python -m lagrange2c.golden --check   # exit 1 if any file differs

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

from .api import Model
from .codegen import RUNTIME_HEADER
from .spec import loads_spec

ROOT = Path(__file__).resolve().parent.parent


def example_specs(root=ROOT):
    """The particle-model examples (a [continuum] spec has no C to emit)."""
    from .continuum_spec import has_continuum_section

    return sorted(p for p in (root / "examples").glob("*.toml") if not has_continuum_section(p))


def golden_files(spec_path, root=ROOT):
    """{path under generated/: expected text} for one example spec."""
    rel = spec_path.relative_to(root).as_posix()
    model = Model(loads_spec(spec_path.read_text(), source=rel))
    return {Path("generated") / (name if name == RUNTIME_HEADER else f"{model.name}/{name}"): text
            for name, text in model.source.files().items()}


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m lagrange2c.golden", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", action="store_true", help="compare only; exit 1 on a difference")
    args = ap.parse_args(argv)
    different = []
    for spec in example_specs():
        for rel, text in golden_files(spec).items():
            path = ROOT / rel
            if not path.exists() or path.read_text() != text:
                different.append(rel)
                if not args.check:
                    path.parent.mkdir(parents=True, exist_ok=True)
                    path.write_text(text)
    verb = "differ" if args.check else "rewritten"
    for rel in different:
        print(f"{verb}: {rel}")
    print(f"{len(different)} golden file(s) {verb}")
    return 1 if (args.check and different) else 0


if __name__ == "__main__":
    sys.exit(main())
