"""Property-based fuzzing of every input surface but valid spec formulas (issue 21).

Surfaces: spec TOML trees, scene TOML trees, state files, CLI arguments and
output paths.  Each case runs ``lagrange2c.cli.main(argv)`` in a forked child
(tests/fuzz_harness.py) with a time limit; the only allowed outcomes are
success or the project's own error, exit 2 with one line on stderr.

Two profiles per surface: ``test_<surface>`` is bounded (a dozen fixed
examples, no shrinking, one small model compiled once per module and no new
model compiled per case: the costly stages of `run`, `report`, `stability` and
`demo` are stubbed) and runs in the default suite; ``test_<surface>_long`` runs
under ``-m slow`` with hundreds of fresh examples, real runs and shrinking to a
minimal reproducer.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
import tomllib

import fuzz_inputs as fi
import numpy as np
import pytest
from fuzz_harness import (
    BOUNDED,
    LONG,
    PAYLOAD,
    check,
    check_devices_intact,
    check_emitted_c,
    run_case,
    stub_costly_stages,
)
from hypothesis import example, given, settings
from hypothesis import strategies as st

SPEC = """\
name = "fuzzgas"
dimension = 1
[lagrangian]
density = "rho*v2/2 - rho*u"
[lagrangian.definitions]
u = "A*rho**(gamma - 1)/(gamma - 1)"
[parameters]
gamma = 1.4
[particles]
fields = ["A"]
[kernel]
name = "cubic_spline"
"""
# Seconds per case, bounded and long profile.  Generous: a case that answers in a
# second can take ten on a loaded 2-core machine, and a false "hang" is worse than
# a slow true one; real runs of a scene (long profile) take a while.
TIMEOUT = {False: 30.0, True: float(os.environ.get("L2C_FUZZ_LONG_TIMEOUT", 120))}


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """Files the cases refer to, and the one model compiled before any case runs."""
    import h5py

    from lagrange2c.api import load
    from lagrange2c.simulate.driver import scene_model
    from lagrange2c.simulate.scenes import get
    from lagrange2c.simulate.snapshots import write_snapshot
    from lagrange2c.verify.check import random_state

    root = tmp_path_factory.mktemp("fuzz-world")
    (root / "fuzzgas.toml").write_text(SPEC)
    model = load(root / "fuzzgas.toml")
    model.compiled  # children find it in the cache
    state = random_state(model.spec, 8, seed=0)
    np.savez(root / "state.npz", x=state["x"], v=state["v"], m=state["m"], h=state["h"],
             A=np.ones(8))
    sod = get("sod")
    snap = dict(sod.initial(16), t=0.0)
    write_snapshot(root / "good.hdf5", snap)
    scene_model(sod, snap).compiled  # `run sod --out ...` in the output-path cases
    (root / "garbage.hdf5").write_bytes(b"\x89HDF\r\n\x1a\n" + os.urandom(200))
    (root / "empty.hdf5").write_bytes(b"")
    with h5py.File(root / "no_datasets.hdf5", "w") as f:
        f.create_group("Header").attrs["Time"] = 0.0
    return root


@contextlib.contextmanager
def case_dir(world):
    """A fresh directory holding links to the world's files and the path fixtures."""
    cwd = tempfile.mkdtemp(prefix="case-", dir=world)
    for name in os.listdir(world):
        if not name.startswith("case-"):
            os.symlink(world / name, os.path.join(cwd, name))
    fi.prepare_paths(cwd)
    try:
        yield cwd
    finally:
        shutil.rmtree(cwd, ignore_errors=True)


def surface(strategy, case, examples=()):
    """The bounded and the long test of one surface; ``case(world, drawn, long)`` runs one.
    ``examples``: inputs of issue 21 that the bounded test always tries first."""
    @given(drawn=strategy)
    def bounded(world, drawn):
        case(world, drawn, False)

    for drawn in examples:
        bounded = example(drawn=drawn)(bounded)

    @pytest.mark.slow
    @given(drawn=strategy)
    def long(world, drawn):
        case(world, drawn, True)

    return settings(BOUNDED)(bounded), settings(LONG)(long)


def run_checked(argv, cwd, long, ok_codes=(0,), label="", **kw):
    prepare = None if long else stub_costly_stages
    return check(run_case(argv, cwd, timeout=TIMEOUT[long], prepare=prepare, label=label, **kw),
                 ok_codes)


# --- spec TOML trees -----------------------------------------------------------------

def spec_tree_case(world, drawn, long):
    command, doc = drawn
    with case_dir(world) as cwd:
        with open(os.path.join(cwd, "spec.toml"), "w") as f:
            f.write(fi.toml_text(doc))
        argv = ["emit", "spec.toml", "-o", "out"] if command == "emit" else ["derive", "spec.toml"]
        outcome = run_checked(argv, cwd, long, label=fi.toml_text(doc))
        if command == "emit" and outcome.rc == 0:
            check_emitted_c(os.path.join(cwd, "out"), outcome)


def spec_with(**changes):
    """The fuzz model's spec tree with some tables or keys replaced."""
    doc = tomllib.loads(SPEC)
    for key, value in changes.items():
        table, _, sub = key.partition("__")
        if sub:
            doc[table] = {**doc.get(table, {}), sub: value}
        else:
            doc[table] = value
    return doc


test_spec_trees, test_spec_trees_long = surface(
    st.tuples(st.sampled_from(["emit", "derive"]), fi.spec_trees()), spec_tree_case, examples=[
        ("emit", spec_with(particles={"fields": ["A", "NULL"]})),
        ("emit", spec_with(parameters={"gamma": 1.4, "M_PI": 1.0})),
        ("emit", spec_with(name="stdlib")),
        ("emit", spec_with(lagrangian__density=PAYLOAD)),
        ("derive", spec_with(parameters={"gamma": -9223372036854775809})),
        ("emit", spec_with(codegen={"runtime_parameters": "all"})),
        ("emit", spec_with(codegen={"runtime_parameters": ["gamma", "u", 3]})),
    ])


# --- scene TOML trees ----------------------------------------------------------------

def scene_doc():
    """Mostly {"scene": tree}; sometimes another top-level shape."""
    return st.one_of(fi.scene_trees().map(lambda t: {"scene": t}),
                     fi.scene_trees().map(lambda t: {"scene": t, "extra": {"a": 1}}),
                     fi.values().map(lambda v: {"scene": v}))


def scene_tree_case(world, doc, long):
    with case_dir(world) as cwd:
        with open(os.path.join(cwd, "scene.toml"), "w") as f:
            f.write(fi.toml_text(doc))
        argv = ["run", "scene.toml", "--out", "out"]
        scene = doc.get("scene") if isinstance(doc.get("scene"), dict) else {}
        if long:  # real runs, kept short unless the tree itself asks for more
            argv += [] if "particles" in scene else ["--particles", "16"]
            argv += [] if "t_end" in scene else ["--t-end", "0.001"]
        # 1: the scene failed (documented)
        run_checked(argv, cwd, long, ok_codes=(0, 1), label=fi.toml_text(doc))


test_scene_trees, test_scene_trees_long = surface(scene_doc(), scene_tree_case, examples=[
    {"scene": {"base": "sod", "dissipation": {"viscosity": {"alpha": PAYLOAD}}}},
    {"scene": {"base": "sod", "dissipation": {"viscosity": {"alpha": "x**99999999999"}}}},
    {"scene": {"base": ["sod"]}},
    {"scene": {"base": "sod", "model": 123}},
    {"scene": {"base": "sod", "snapshot": "garbage.hdf5"}},
    {"scene": {"base": "sod", "dissipation": {"viscosity": 1}}},
])


# --- state files ---------------------------------------------------------------------

def state_case(world, drawn, long):
    arrays, fmt, junk = drawn
    with case_dir(world) as cwd:
        fi.write_state(os.path.join(cwd, "in.npz"), fmt, arrays, junk)
        run_checked(["eval", "fuzzgas.toml", "--state", "in.npz", "--out", "out.npz",
                     "--threads", "1"], cwd, long, label=repr((fmt, arrays, junk)))


def good_state(**changes):
    n = 4
    arrays = {"x": np.linspace(0, 1, n, endpoint=False)[:, None], "v": np.zeros((n, 1)),
              "m": np.full(n, 0.25), "h": np.full(n, 0.3), "A": np.ones(n)}
    return {**arrays, **changes}


test_state_files, test_state_files_long = surface(
    st.tuples(fi.state_arrays(), st.sampled_from(fi.STATE_FORMATS), st.binary(max_size=64)),
    state_case, examples=[
        (good_state(), "npy_as_npz", b""),
        (good_state(), "truncated", b""),
        (good_state(), "huge_header", b""),
        (good_state(), "random_bytes", b"\x80\x04K\x01."),  # a pickle, not "pickled data"
        (good_state(h=np.full(4, 1e-320)), "npz", b""),
        (good_state(x=np.array([[-1.7e308], [0.0], [0.5], [1.7e308]])), "npz", b""),
        (good_state(), "fifo", b""),
    ])


# --- CLI arguments -------------------------------------------------------------------

WORDS = ["", "0", "1", "-1", "2", "100000", "3000000000", "1e9", "nan", "inf", "-inf", "1e-300",
         "abc", PAYLOAD, "--", "-", "x" * 5000, "𝑟", "fuzzgas.toml", "state.npz", "a_dir",
         "dev_null", "existing_file", "good.hdf5", "sod", "-O2", "-O3", "-fplugin=x"]
WORD = st.one_of(st.sampled_from(WORDS), st.integers().map(str), st.floats().map(repr),
                 st.text(max_size=8).map(fi.confined))
DISSIPATION_JSON = st.one_of(
    st.sampled_from(['{"viscosity": {"alpha": 1, "beta": 2}}', "1", "[1, 2]", "nonsense", "{}",
                     json.dumps({"viscosity": {"alpha": PAYLOAD}}),
                     '{"viscosity": {"alpha": "x**99999999999"}}', '{"switch": {}}']),
    fi.dissipation_trees().map(lambda d: json.dumps(d, default=str)))
# run --set NAME=VALUE (a run-time parameter): well formed, malformed, and random words
ASSIGNMENT = st.one_of(
    st.sampled_from(["gamma=1.4", "viscosity_alpha=0.5", "=1", "gamma=", "gamma=nan", "K=1e999",
                     f"{PAYLOAD}=1", "a=b=c", "gamma"]),
    st.tuples(WORD, WORD).map("=".join), WORD)
FLAG = None  # a store_true option: no value
# subcommand -> (the positional arguments of a run that works, {option: value strategy})
COMMANDS = {
    "emit": (["fuzzgas.toml"], {"-o": WORD, "--integrator": FLAG, "--dissipation": DISSIPATION_JSON,
                                "--build": st.sampled_from(["cmake", "make,pkgconfig", "x", ","])}),
    "derive": (["fuzzgas.toml"], {"--beyond": FLAG, "-o": WORD}),
    "eval": (["fuzzgas.toml", "--state", "state.npz", "--out", "out.npz"],
             {"--repeat": WORD, "--threads": WORD, "--timing": FLAG, "--state": WORD,
              "--out": WORD, "--opt": st.just("-O3")}),
    "check": (["fuzzgas.toml", "--particles", "10", "--explicit-particles", "0"],
              {"--particles": WORD, "--explicit-particles": WORD, "--seed": WORD,
               "--tolerance": WORD}),
    "cache": ([], {}),
    "run": (["sod"], {"--out": WORD, "--particles": WORD, "--threads": WORD, "--t-end": WORD,
                      "--set": ASSIGNMENT}),
    "scenes": ([], {}),
    "report": ([], {"--quick": FLAG, "--out": WORD}),
    "stability": ([], {"--quick": FLAG, "--out": WORD}),
    "demo": ([], {"--out": WORD}),
}


@st.composite
def cli_argv(draw):
    command = draw(st.sampled_from(sorted(COMMANDS) + ["--version", "bogus", "-h"]))
    if command not in COMMANDS:
        return [command] + draw(st.lists(WORD, max_size=2))
    positional, options = COMMANDS[command]
    argv = [command] + list(positional)
    if command == "cache":
        argv += draw(st.lists(st.sampled_from(["show", "clear", "bogus", ""]), max_size=2))
    for option in draw(st.lists(st.sampled_from(sorted(options)), unique=True)) if options else []:
        value = options[option]
        argv += [option] if value is FLAG else [option, draw(value)]
    if draw(st.integers(0, 4)) == 0:  # a stray token somewhere
        argv.insert(draw(st.integers(0, len(argv))), draw(WORD))
    return argv


def cli_case(world, argv, long):
    with case_dir(world) as cwd:
        # `cache clear` must not empty the cache the other cases share
        env = {"LAGRANGE2C_CACHE_DIR": os.path.join(cwd, "cache")} if "cache" in argv else {}
        if "run" in argv and long and "--t-end" not in argv:
            argv = [*argv, "--t-end", "0.001"]
        outcome = run_checked(argv, cwd, long, ok_codes=(0, 1), env=env)  # 1: check failed
        check_devices_intact(cwd, outcome)


EVAL = ["eval", "fuzzgas.toml", "--state", "state.npz", "--out", "out.npz"]
test_cli_arguments, test_cli_arguments_long = surface(cli_argv(), cli_case, examples=[
    EVAL + ["--threads", "100000"],
    EVAL + ["--threads", "3000000000"],
    ["emit", "fuzzgas.toml", "--integrator", "--dissipation", "[1, 2]"],
    ["emit", "fuzzgas.toml", "--integrator", "--dissipation",
     json.dumps({"viscosity": {"alpha": PAYLOAD}})],
    ["eval", "fuzzgas.toml"],  # a required option missing: argparse's own message
    ["run", "sod", "--set", "gamma=1.4"],  # sod's model has no run-time parameters
])


# --- output paths --------------------------------------------------------------------

OUTPUT_COMMANDS = {
    "emit": ["emit", "fuzzgas.toml", "-o"],
    "derive": ["derive", "fuzzgas.toml", "-o"],
    "eval": ["eval", "fuzzgas.toml", "--state", "state.npz", "--threads", "1", "--out"],
    "run": ["run", "sod", "--particles", "16", "--t-end", "0.001", "--threads", "1", "--out"],
}


def output_path_case(world, drawn, long):
    command, path = drawn
    with case_dir(world) as cwd:
        before = open(os.path.join(cwd, "existing_file")).read()
        # `run` for real even in the bounded profile: its model is compiled in `world`
        outcome = check(run_case(OUTPUT_COMMANDS[command] + [path], cwd, timeout=TIMEOUT[long]))
        check_devices_intact(cwd, outcome)
        if not (path == "existing_file" and command in ("eval", "derive")):  # their own output
            assert open(os.path.join(cwd, "existing_file")).read() == before, "clobbered"


test_output_paths, test_output_paths_long = surface(
    st.tuples(st.sampled_from(sorted(OUTPUT_COMMANDS)),
              st.one_of(st.sampled_from(fi.PATHS), st.text(min_size=1, max_size=20).map(fi.confined))),
    output_path_case, examples=[("eval", "existing_file"), ("eval", "a_dir"),
                                ("emit", "existing_file/below"), ("eval", "dev_null"),
                                ("derive", "/proc/self/x")])
