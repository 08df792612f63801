#!/usr/bin/env python
"""PySPH's fixed-h sound wave with and without the periodic ghosts' rho, p copy
(peer_run.py's fixed_h and fixed_h_stale_ghosts), against ours, on our initial particles:
rho L1 and the density and velocity modes (amplitude / A, phase lead) after 1 and 2 periods.

    python benchmarks/pysph/sound_wave_ghosts.py [--scene sound_wave_2d] [--n 24]

Without the copy the pressure gradient reads the ghosts' rho and p of the step before and
the wave grows by a fixed fraction per period (energy is not conserved), which lowers the
t = 1 error below the density sum's own error at t = 0; with it PySPH and lagrange2c agree.
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))
from lagrange2c.simulate.driver import run_scene  # noqa: E402
from lagrange2c.simulate.scenes import get  # noqa: E402
from lagrange2c.studies.peer import initial_for_peer  # noqa: E402
from lagrange2c.studies.report import wave_modes  # noqa: E402

VENV_PYTHON = HERE.parent / ".venv-pysph" / "bin" / "python"


def velocity_amplitude(snap):
    x, v, t = np.asarray(snap["x"])[:, 0], np.asarray(snap["v"])[:, 0], float(snap["t"])
    ph = 2 * math.pi * (x - t)  # c_s = 1, lambda = 1
    return math.hypot(2 * np.mean(v * np.sin(ph)), 2 * np.mean(v * np.cos(ph))) / 1e-4


def line(code, scheme, scene, snap0, snap):
    w = wave_modes(scene, [snap0, snap])  # (snap0: our t = 0 density sum, PySPH's the same)
    return (f"{code:10s} {scheme:20s} t={float(snap['t']):4.2f}  rho L1 {w['rho_l1_end']:.4e}  "
            f"rho amplitude {w['amplitude']:.5f}  phase {w['phase']:+.4f}  "
            f"v amplitude {velocity_amplitude(snap):.5f}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", default="sound_wave_2d", choices=["sound_wave_1d", "sound_wave_2d"])
    ap.add_argument("--n", type=int, default=24)
    args = ap.parse_args(argv)
    scene = get(args.scene)
    ours = run_scene(scene, n=args.n, t_end=2.0, write_files=False, threads=1)
    snaps = {round(float(s["t"]), 6): s for s in ours["_snapshots"]}
    for t in (1.0, 2.0):
        print(line("lagrange2c", "default", scene, snaps[0.0], snaps[t]), flush=True)
    with tempfile.TemporaryDirectory(prefix="ghosts_") as work:
        ic = Path(work) / "ic.npz"
        np.savez(ic, **initial_for_peer(args.scene, args.n))
        for scheme in ("fixed_h", "fixed_h_stale_ghosts"):
            for t in (1.0, 2.0):
                out = Path(work) / "out.npz"
                p = subprocess.run([str(VENV_PYTHON), str(HERE / "peer_run.py"), args.scene, scheme,
                                    str(t), str(ic), str(out)], capture_output=True, text=True,
                                   check=False)
                if p.returncode:
                    print(f"pysph {scheme} t={t} failed: {p.stderr.strip()[-300:]}")
                    continue
                fin = dict(np.load(out))
                fin["t"] = float(fin["t"])
                print(line("pysph", scheme, scene, snaps[0.0], fin), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
