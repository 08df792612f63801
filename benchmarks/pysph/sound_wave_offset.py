#!/usr/bin/env python
"""How much of PySPH's sound-wave error is its kernel's lattice sum: the rho L1 of the kept
final states of peer_report.py (--keep DIR) as run, and with the density divided by its
mean over the exact one's (the constant offset removed).

    python benchmarks/pysph/peer_report.py --mode quick --scenes sound_wave_2d --keep DIR
    python benchmarks/pysph/sound_wave_offset.py DIR [DIR ...] [--out FILE.json]
        [--check SCENE SCHEME N]   # and one PySPH run with the masses divided by that offset

With equal masses m = rho0 V / N, PySPH's shipped schemes sum a uniform lattice to
rho0 times their kernel's lattice sum (the Gaussian, truncated at 3h, at h = 1.2 dx: 1 -
1.27e-5 in 1D, 1 - 2.41e-4 in 2D), a constant offset at every n.  Their equations are
invariant under a constant factor on every mass (rho, P and the artificial terms scale
with it, accelerations and de/dt do not), so a run with the masses divided by that sum,
as our scenes divide theirs by our kernel's, would give the density divided by it: the
second column is that run's error up to the difference between the mean ratio and the
lattice sum (a diagnostic, not a measured run; --check measures one such run).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from lagrange2c.simulate.scenes import get  # noqa: E402
from lagrange2c.studies.peer import initial_for_peer, snapshot_norms, t_end_of  # noqa: E402

HERE = Path(__file__).resolve().parent
VENV_PYTHON = HERE.parent / ".venv-pysph" / "bin" / "python"


def offsets(dirs):
    rows = []
    for d in dirs:
        for f in sorted(Path(d).glob("out_sound_wave_*.npz")):
            scene, scheme, n = f.stem[len("out_"):].rsplit("_", 2)
            fin = dict(np.load(f))
            fin["t"] = float(fin["t"])
            exact = get(scene).exact(fin)["rho"]
            scale = float(np.mean(exact) / np.mean(fin["rho"]))
            rows.append({"scene": scene, "scheme": scheme, "n": int(n),
                         "rho_l1": snapshot_norms(scene, fin)["rho"],
                         "mean_offset": 1.0 / scale - 1.0,
                         "rho_l1_offset_removed": snapshot_norms(
                             scene, dict(fin, rho=fin["rho"] * scale))["rho"]})
    return sorted(rows, key=lambda r: (r["scene"], r["scheme"], r["n"]))


def check(rows, scene, scheme, n):
    """Run PySPH once with m_standard divided by (1 + the kept run's mean offset)."""
    kept = next(r for r in rows if (r["scene"], r["scheme"], r["n"]) == (scene, scheme, n))
    ic = initial_for_peer(scene, n)
    ic["m_standard"] = ic["m_standard"] / (1.0 + kept["mean_offset"])
    with tempfile.TemporaryDirectory(prefix="sw_offset_") as work:
        w = Path(work)
        np.savez(w / "ic.npz", **ic)
        subprocess.run([str(VENV_PYTHON), str(HERE / "peer_run.py"), scene, scheme,
                        str(t_end_of(scene, "quick")), str(w / "ic.npz"), str(w / "out.npz")],
                       env=dict(os.environ, OMP_NUM_THREADS="1", HOME=str(w)), check=True,
                       capture_output=True)
        fin = dict(np.load(w / "out.npz"))
    fin["t"] = float(fin["t"])
    return {"scene": scene, "scheme": scheme, "n": n, "mass_factor": 1.0 / (1.0 + kept["mean_offset"]),
            "rho_l1_run": snapshot_norms(scene, fin)["rho"],
            "rho_l1_offset_removed": kept["rho_l1_offset_removed"]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dirs", nargs="+", type=Path)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--check", nargs=3, action="append", default=[],
                    metavar=("SCENE", "SCHEME", "N"), help="repeatable")
    args = ap.parse_args(argv)
    rows = offsets(args.dirs)
    checked = [check(rows, sc, scheme, int(n)) for sc, scheme, n in args.check]
    print("| scene | scheme | n | rho L1 | mean offset | rho L1, offset removed |")
    print("|---|---|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['scene']} | {r['scheme']} | {r['n']} | {r['rho_l1']:.3e} | "
              f"{r['mean_offset']:+.3e} | {r['rho_l1_offset_removed']:.3e} |")
    for c in checked:
        print(f"check: {c}")
    if args.out:
        args.out.write_text(json.dumps({"command": "python benchmarks/pysph/sound_wave_offset.py "
                                        + " ".join(sys.argv[1:]), "rows": rows,
                                        "check": checked}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
