#!/usr/bin/env python
"""One PySPH Sod run for benchmarks/pysph/sod_accuracy.py (run inside benchmarks/.venv-pysph).

    benchmarks/.venv-pysph/bin/python benchmarks/pysph/sod_peer.py SCHEME NL [T_END]

PySPH's own example pysph.examples.gas_dynamics.sod_shocktube (SodShockTube), unchanged
except t_final: domain [-0.5, 0.5] with mirror walls, NL particles in [-0.5, 0) and NL/8 in
[0, 0.5] (equal masses), hdx 1.2, fixed dt 1e-4 (2000 steps to t = 0.2), the scheme as the
example configures it (tsph: grad-h SPH, Hopkins 2013's "traditional" form; adke: the
example's default; magma2: Rosswog 2020).  L1 errors as lagrange2c's sod diagnostics: mean
|q - exact| over the particles with |x| <= 0.4, against lagrange2c's exact Riemann solver
(numpy only, loaded by path so nothing else of lagrange2c is imported here).

Prints one JSON object: errors, the end time, steps, and the wall times split into
start-up (interpreter and imports, from the process's start), compile (app.setup(): the
particles and PySPH's code generation and Cython compile, or the load of its cache in
~/.pysph when warm) and integration (solver.solve()).
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import json
import sys
import tempfile
import time
from pathlib import Path

T_IMPORT0 = time.perf_counter()
import numpy as np  # noqa: E402
from pysph.examples.gas_dynamics import sod_shocktube as st  # noqa: E402

REPO = Path(__file__).resolve().parents[2]


def _riemann():
    path = REPO / "lagrange2c" / "simulate" / "exact" / "riemann.py"
    spec = importlib.util.spec_from_file_location("_l2c_exact_riemann", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def run(scheme, nl, t_end):
    class Sod(st.SodShockTube):
        def consume_user_options(self):
            super().consume_user_options()
            self.tf = t_end

    tmp = tempfile.mkdtemp(prefix="pysph_sod_")
    with contextlib.redirect_stdout(io.StringIO()):
        app = Sod(output_dir=tmp)
        t0 = time.perf_counter()
        app.setup(["--scheme", scheme, "--nl", str(nl), "--disable-output", "-q", "-d", tmp])
        t1 = time.perf_counter()
        app.solver.solve(show_progress=False)
        t2 = time.perf_counter()
    pa = app.particles[0]
    t = float(app.solver.t)
    x = np.asarray(pa.x)
    ex = _riemann().solve((1.0, 0.0, 1.0), (0.125, 0.0, 0.1), 1.4, x, t, x0=0.0)
    w = np.abs(x) <= 0.4
    errs = {k: float(np.mean(np.abs(np.asarray(got)[w] - ex[e][w])))
            for k, got, e in (("rho", pa.rho, "rho"), ("v", pa.u, "u"), ("P", pa.p, "p"))}
    return {"code": "pysph", "scheme": scheme, "n": nl, "particles": int(len(x)),
            "t_end": t, "steps": int(app.solver.count), "errors": errs,
            "seconds": {"compile": t1 - t0, "integration": t2 - t1}}


if __name__ == "__main__":
    scheme, nl = sys.argv[1], int(sys.argv[2])
    t_end = float(sys.argv[3]) if len(sys.argv) > 3 else 0.2
    row = run(scheme, nl, t_end)
    row["seconds"]["imports"] = time.perf_counter() - T_IMPORT0 - sum(row["seconds"].values())
    print(json.dumps(row))
