"""Property-based fuzzing of the fit file of `lagrange2c fit` (issue 18), as
tests/test_fuzz_surfaces.py fuzzes the other input surfaces: random trees of the fit
file's tables with plausible and hostile values (file names that are missing,
directories, devices, garbage or of another size; names that are code; numbers out of
range), each case `lagrange2c fit` in a forked child (tests/fuzz_harness.py).  Allowed:
exit 0 with fit.json written, or one `lagrange2c: error:` line, exit 2, nothing
written; never a traceback, a hang, or user text run as code (the payload would
create a marker file).

The models are compiled once in the module's world; in the child the fit is capped
(a few steps; the bounded profile evaluates the misfit and its gradient once), so that
a valid drawn file costs a second, while every check before it stays real.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import fuzz_inputs as fi
import numpy as np
import pytest
from fit_fuzz_stubs import capped_fit, capped_fit_long
from fuzz_harness import BOUNDED, LONG, PAYLOAD, check, run_case
from hypothesis import example, given, settings
from hypothesis import strategies as st

pytest.importorskip("scipy.optimize")

EXAMPLES = Path(__file__).resolve().parent.parent / "examples" / "fit_sound_wave"
TIMEOUT = {False: 60.0, True: float(os.environ.get("L2C_FUZZ_LONG_TIMEOUT", 120))}
# the example's model spec where it is: the same path as tests/test_fit.py and
# tests/test_calibrate.py load it from, so that the session compiles it once
MODEL = str(EXAMPLES / "fit_sound_wave_model.toml")
FILES = ["initial.npz", "target.npz", "short.npz", "target.hdf5", "garbage.hdf5", "missing.npz",
         "a_dir", "dev_null", MODEL, "existing_file", PAYLOAD, "", "loop/x"]


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    from lagrange2c.differentiate.fitspec import load_fit
    from lagrange2c.simulate.snapshots import write_snapshot
    from lagrange2c.studies.fit import prepare

    root = tmp_path_factory.mktemp("fit-fuzz-world")
    shutil.copy(EXAMPLES / "fit_sound_wave_initial.npz", root / "initial.npz")
    shutil.copy(EXAMPLES / "fit_sound_wave_target.npz", root / "target.npz")
    target = dict(np.load(root / "target.npz"))
    start = dict(np.load(root / "initial.npz"))
    np.savez(root / "short.npz", x=target["x"][:5], v=target["v"][:5])
    write_snapshot(root / "target.hdf5", {"x": np.mod(target["x"], 1.0), "v": target["v"],
                                          "m": start["m"], "h": start["h"], "t": 0.1})
    (root / "garbage.hdf5").write_bytes(b"\x89HDF\r\n\x1a\n" + os.urandom(100))
    fi.prepare_paths(root)  # a_dir, dev_null, existing_file, loop
    (root / "fit.toml").write_text(fi.toml_text(good()))
    prepare(load_fit(root / "fit.toml"))  # the children find the models compiled
    return root


def good(**changes):
    """The example's fit file as a tree (the world's file names), some tables replaced."""
    doc = {"model": {"spec": MODEL}, "initial": {"file": "initial.npz"},
           "run": {"steps": 3, "dt": 0.0034},
           "unknown": [{"parameter": "K", "start": 1.3, "bounds": [0.2, 5.0]},
                       {"velocity": "sin", "start": 0.03, "bounds": [-1.0, 1.0]}],
           "target": {"file": "target.npz", "fields": ["x", "v"]},
           "method": {"name": "lbfgsb-adjoint"}}
    return {**doc, **changes}


def fit_trees():
    number = st.one_of(st.sampled_from(fi.NUMBERS), st.floats())
    files = st.sampled_from(FILES)
    count = st.sampled_from([1, 2, 3, 0, -1, 10**9, 2.5, "3", True])
    unknown = fi.tree({
        "parameter": st.sampled_from(["K", "gamma", "nope", "x", "rho", PAYLOAD, "", "a" * 70]),
        "velocity": st.sampled_from(["sin", "cos", "tan", PAYLOAD]),
        "component": st.sampled_from(["x", "y", "z", "w", 0]), "along": st.sampled_from(["x", "y", 1]),
        "wavelength": number, "start": number, "bounds": st.lists(number, max_size=3),
        "name": st.sampled_from(["K", "a", "", PAYLOAD, "x\ny", "ρ"])})
    return fi.tree({
        "model": fi.tree({"spec": st.sampled_from([MODEL, "missing.toml", "a_dir", "dev_null",
                                                   "target.npz", PAYLOAD]),
                          "scene": st.sampled_from(["sound_wave_1d", "sod", "nope", PAYLOAD, ""]),
                          "particles": count}),
        "initial": fi.tree({"file": files}),
        "run": fi.tree({"steps": count, "dt": number, "t_end": number,
                        "checkpoint": st.sampled_from(["all", "revolve", "uniform", "binomial"]),
                        "snapshots": count, "interval": count}),
        "unknown": st.one_of(st.lists(unknown, max_size=3), fi.values()),
        "target": fi.tree({"file": files, "fields": st.lists(
            st.sampled_from(["x", "v", "rho", "pressure", PAYLOAD]), max_size=3)}),
        "method": fi.tree({"name": st.sampled_from(["lbfgsb-adjoint", "lbfgsb-fd", "nelder-mead", "bfgs"]),
                           "max_iterations": count, "plot": st.one_of(st.booleans(), fi.values())}),
    }, extra_keys=("unknown_table",))


def fit_case(world, doc, long):
    """The case's fit file beside the world's files (a model spec read from another path
    would be compiled anew: its path is in the C header), run from a fresh directory."""
    import tempfile

    cwd = tempfile.mkdtemp(prefix="case-", dir=world)
    path = os.path.join(cwd + ".toml")
    try:
        with open(path, "w") as f:
            f.write(fi.toml_text(doc))
        outcome = check(run_case(["fit", path, "--out", "out"], cwd, timeout=TIMEOUT[long],
                                 prepare=capped_fit_long if long else capped_fit, label=fi.toml_text(doc)))
        out = os.path.join(cwd, "out")
        if outcome.rc == 0:
            assert json.load(open(os.path.join(out, "fit.json")))["forward_runs"] >= 1, outcome
        else:
            assert not os.path.exists(out), f"exit {outcome.rc} but {out} was written: {outcome}"
    finally:
        shutil.rmtree(cwd, ignore_errors=True)
        os.unlink(path)


@settings(BOUNDED, max_examples=4)  # (each case is a child of ~2 s on a loaded machine)
@given(doc=fit_trees())
@example(doc=good())
@example(doc=good(unknown=[{"parameter": PAYLOAD, "start": 1, "bounds": [0, 2]}]))
@example(doc=good(unknown=[{"parameter": "gamma", "start": 1.4, "bounds": [1.1, 2]},
                           {"velocity": "cos", "component": "y", "start": 0, "bounds": [-1, 1]}]))
@example(doc=good(target={"file": "short.npz"}))
@example(doc=good(target={"file": "garbage.hdf5"}))
@example(doc=good(run={"steps": 3, "checkpoint": "revolve", "snapshots": 2}, target={"file": "target.hdf5"}))
def test_fit_files(world, doc):
    fit_case(world, doc, False)


@pytest.mark.slow
@settings(LONG)
@given(doc=fit_trees())
@example(doc=good(target={"file": "target.hdf5", "fields": ["x", "rho"]}))
@example(doc=good(target={"file": "dev_null"}))
@example(doc=good(model={"scene": "sod"}))
@example(doc=good(unknown=[{"parameter": "K", "start": 1, "bounds": [2, 1]}]))
@example(doc=good(method={"name": PAYLOAD}))
def test_fit_files_long(world, doc):
    fit_case(world, doc, True)
