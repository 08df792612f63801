"""Hypothesis strategies for hostile inputs: TOML trees, state files, paths, CLI values.

Used by tests/test_fuzz_surfaces.py.  Formulas are a fixed handful on purpose:
random *valid* formulas are the spec-formula fuzzer's job (tests/test_spec_fuzz.py).
"""

from __future__ import annotations

import datetime
import json
import math
import os
import re
import warnings
import zipfile

import numpy as np
from fuzz_harness import PAYLOAD
from hypothesis import strategies as st

# --- scalar values ---------------------------------------------------------------

ODD_TEXT = ["", " ", "x\n", "*/", "/* */ int x;", "\\", "'", '"', "𝑟", "ρ", "\x7f", "a" * 300,
            "NULL", "inv_h", "stdlib", "math", "-rf", "x**99999999999", PAYLOAD, "nan", "1e999"]
NUMBERS = [0, 1, -1, 2, 3, 10**9, 10**12, 2**63, -2**63 - 1, 10**400, 0.5, -0.0, 1e-320, 5e-324,
           1.7e308, 1e300, math.inf, -math.inf, math.nan, 1.4, 0.3]


def scalars():
    return st.one_of(
        st.sampled_from(NUMBERS), st.sampled_from(ODD_TEXT), st.booleans(),
        st.integers(), st.floats(allow_nan=True, allow_infinity=True),
        st.text(max_size=12),
        st.just(datetime.datetime(1979, 5, 27, 7, 32)), st.just(datetime.date(1979, 5, 27)))


def values(leaf=None):
    """Any TOML value: scalars, arrays and nested tables (``leaf`` adds plausible values)."""
    base = st.one_of(leaf, scalars()) if leaf is not None else scalars()
    return st.recursive(base, lambda inner: st.one_of(
        st.lists(inner, max_size=4),
        st.dictionaries(st.text(max_size=6), inner, max_size=3)), max_leaves=8)


def tree(schema, extra_keys=("unknown",)):
    """A table whose keys are drawn from ``schema`` (key -> strategy of its value) and a few
    unknown ones, each with a plausible value or a random one."""
    keys = list(schema) + list(extra_keys)

    @st.composite
    def build(draw):
        chosen = draw(st.lists(st.sampled_from(keys), unique=True, max_size=len(keys)))
        return {k: draw(st.one_of(schema[k], values()) if k in schema else values())
                for k in chosen}
    return build()


# --- TOML text -----------------------------------------------------------------------

def _toml_string(s):
    # JSON escapes are TOML escapes, but TOML forbids a raw DEL and \u of surrogates.
    return json.dumps(s, ensure_ascii=False).replace("\x7f", "\\u007F")


def _toml_key(k):
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else _toml_string(k)


def toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return _toml_string(v)
    if isinstance(v, (datetime.date, datetime.datetime)):
        return v.isoformat()
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return "{" + ", ".join(f"{_toml_key(k)} = {toml_value(x)}" for k, x in v.items()) + "}"


def toml_text(doc):
    """A TOML document; tables at the top become [headers], deeper ones inline tables."""
    lines = [f"{_toml_key(k)} = {toml_value(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    for k, v in doc.items():
        if isinstance(v, dict):
            lines.append(f"[{_toml_key(k)}]")
            lines += [f"{_toml_key(kk)} = {toml_value(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"


# --- spec trees (lagrange2c/front/spec.py's _KEYS) ----------------------------------------

FORMULAS = ["rho*v2/2 - rho*u", "A*rho**(gamma - 1)/(gamma - 1)", "K*rho**(gamma - 1)",
            "A**(1/gamma)", "(1 - q)**3", "Piecewise(((1 - q)**3, q < 1), (0, True))",
            "m_i*m_j/r", "rho*g*y", "1", PAYLOAD, "x**99999999999"]
NAMES = ["A", "K", "gamma", "u", "g", "inv_h", "NULL", "errno", "M_PI", "x", "rho", "h", "lambda",
         "a" * 70, "stdlib", "math", "fuzz", "n", "i", "_l2c"]


def _one_of(*items):
    return st.sampled_from(items)


def spec_trees():
    formula = st.sampled_from(FORMULAS)
    names = st.sampled_from(NAMES)
    number = st.one_of(st.sampled_from(NUMBERS), st.floats())
    return tree({
        "name": st.one_of(names, st.sampled_from(ODD_TEXT)),
        "dimension": st.one_of(_one_of(1, 2, 3), st.sampled_from(NUMBERS)),
        "lagrangian": tree({"density": formula, "weight": formula,
                            "definitions": st.dictionaries(names, formula, max_size=3)}),
        "parameters": st.dictionaries(names, number, max_size=3),
        "particles": tree({"fields": st.lists(st.one_of(names, values()), max_size=3)}),
        "kernel": tree({"name": _one_of("cubic_spline", "quintic_spline", "wendland_c2", "nope"),
                        "expression": formula, "support": number}),
        "smoothing": tree({"mode": _one_of("fixed", "adaptive", "x"), "eta": number,
                           "tolerance": number}),
        "box": tree({"size": st.lists(number, max_size=4), "lower": st.lists(number, max_size=4),
                     "periodic": st.one_of(st.booleans(), st.lists(st.booleans(), max_size=4))}),
        "pair_potentials": st.lists(tree({"name": names, "potential": formula,
                                          "range": st.one_of(number, st.just("unbounded"))}),
                                    max_size=2),
        "codegen": tree({"pair_loop": _one_of("gather", "symmetric", "x"),
                         "energy": st.booleans(),
                         "vector": st.one_of(st.booleans(), values()),
                         "precision": st.one_of(_one_of("double", "mixed", "single", "half", ""), values()),
                         "runtime_parameters": st.one_of(
                             _one_of("all", "none", ""), st.lists(st.one_of(names, values()), max_size=3),
                             values())}),
        "continuum": values(),
    })


# --- scene trees (lagrange2c/simulate/driver.py SCENE_KEYS) --------------------------------

SCENE_NAMES = ["sod", "sound_wave", "sedov", "gresho", "nope", ""]
SNAPSHOT_FILES = ["good.hdf5", "garbage.hdf5", "empty.hdf5", "no_datasets.hdf5", "a_dir",
                  "missing.hdf5", "dev_null"]


def dissipation_trees():
    alpha = st.one_of(st.sampled_from(NUMBERS), st.sampled_from(ODD_TEXT), values())
    term = tree({"alpha": alpha, "beta": alpha})
    runtime = st.one_of(_one_of("all", "viscosity_alpha"),
                        st.lists(_one_of("viscosity_alpha", "switch_alpha_min", "gamma", ""), max_size=3),
                        values())
    return tree({"viscosity": term, "conductivity": term,
                 "switch": tree({"kind": _one_of("morris_monaghan", "x"), "alpha_min": alpha,
                                 "alpha_max": alpha}),
                 "runtime_parameters": runtime})


def scene_trees(bases=SCENE_NAMES):
    number = st.one_of(st.sampled_from(NUMBERS), st.floats())
    return tree({
        "base": st.one_of(st.sampled_from(bases), values()),
        "model": _one_of("fuzzgas.toml", "missing.toml", "a_dir", "dev_null", "garbage.hdf5"),
        "t_end": number, "n_outputs": number, "courant": number, "particles": number,
        "dissipation": dissipation_trees(),
        "snapshot": st.sampled_from(SNAPSHOT_FILES),
        "description": st.sampled_from(ODD_TEXT),
    })


# --- state files ---------------------------------------------------------------------

DTYPES = ["f8", "f4", "i8", "i1", "u1", "?", "c16", "g", "U3", "M8[s]"]
FILL = [None, 0.0, -1.0, 1e-320, 5e-324, 1.7e308, -1.7e308, 1e200, math.nan, math.inf]


@st.composite
def state_arrays(draw, dimension=1, fields=("A",)):
    """Arrays for x, v, m, h and fields: each right, missing, misshapen, of an odd dtype or
    filled with an extreme value; a plausible state otherwise."""
    n = draw(st.integers(0, 6))
    arrays = {}
    for name in ("x", "v", "m", "h", *fields, "extra"):
        shape = (n, dimension) if name in ("x", "v") else (n,)
        good = {"x": np.linspace(0, 1, n, endpoint=False)[:, None] * np.ones(shape),
                "h": np.full(shape, 0.3), "m": np.full(shape, 1.0 / max(n, 1))}.get(
                    name, np.ones(shape))
        kind = draw(st.sampled_from(["good"] * 4 + ["missing", "shape", "dtype", "fill"]))
        if kind == "missing" or (name == "extra" and kind == "good"):
            continue
        if kind == "shape":
            good = np.ones(draw(st.lists(st.integers(0, 3), max_size=3)))
        elif kind == "dtype":
            good = good.astype(draw(st.sampled_from(DTYPES)))
        elif kind == "fill":
            good = np.full(shape, draw(st.sampled_from(FILL)))
        arrays[name] = good
    return arrays


STATE_FORMATS = ["npz", "npz_compressed", "npy_as_npz", "truncated", "random_bytes", "empty",
                 "a_dir", "fifo", "dev_zero", "missing", "huge_header"]


def write_state(path, fmt, arrays, rng_bytes=b"\x93NUMPY garbage"):
    """Write ``arrays`` at ``path`` in one of STATE_FORMATS (some are broken on purpose)."""
    if fmt == "npz":
        np.savez(path, **arrays)
    elif fmt == "npz_compressed":
        np.savez_compressed(path, **arrays)
    elif fmt == "npy_as_npz":
        np.save(open(path, "wb"), arrays.get("x", np.zeros(3)))
    elif fmt == "truncated":
        np.savez(path, **arrays)
        data = open(path, "rb").read()
        open(path, "wb").write(data[:len(data) // 2])
    elif fmt == "random_bytes":
        open(path, "wb").write(rng_bytes)
    elif fmt == "empty":
        open(path, "wb").close()
    elif fmt == "a_dir":
        os.mkdir(path)
    elif fmt == "fifo":
        os.mkfifo(path)
    elif fmt == "dev_zero":
        os.symlink("/dev/zero", path)
    elif fmt == "huge_header":  # an .npy member whose header claims 10**12 rows
        np.savez(path, **arrays)
        header = "{'descr': '<f8', 'fortran_order': False, 'shape': (1000000000000, 1), }"
        member = b"\x93NUMPY\x01\x00" + len(header + "\n").to_bytes(2, "little") + \
            (header + "\n").encode() + b"\0" * 64
        # a second x.npy on purpose: the zip's last member of a name is the one read
        with warnings.catch_warnings(), zipfile.ZipFile(path, "a") as z:
            warnings.filterwarnings("ignore", "Duplicate name", UserWarning)
            z.writestr("x.npy", member)
    # "missing": nothing is written


# --- paths ------------------------------------------------------------------------------

# Every path stays inside the case directory: the tests may run as root, and an
# output written by rename onto /dev/null would replace the machine's /dev/null
# (`eval --out /dev/null` did).  `dev_null` is a symlink to it: replacing the link is
# harmless and detected (fuzz_harness.check_devices_intact).
PATHS = ["out", "existing_file", "a_dir", "dev_null", "existing_file/below", "/proc/self/x",
         "deep/er/still", "x" * 300, "y" * 200 + "/z" * 2100, "odd\nname", "*/ int evil;",
         "sp ace", "ρ.npz", "-dash", ".", "", "loop/x", "/proc/self/mem"]


def confined(text):
    """Random text as a path inside the case directory (no leading '/', no '..')."""
    return text.replace("..", "__").lstrip("/")


def prepare_paths(cwd):
    """The fixtures the PATHS refer to, inside the case directory ``cwd``."""
    open(os.path.join(cwd, "existing_file"), "w").write("keep me\n")
    os.makedirs(os.path.join(cwd, "a_dir"), exist_ok=True)
    os.symlink("loop", os.path.join(cwd, "loop"))
    os.symlink(os.devnull, os.path.join(cwd, "dev_null"))
