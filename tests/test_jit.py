"""Tests of the cffi JIT and its on-disk cache (lagrange2c.run.jit)."""

import os
import pathlib
import subprocess
import sys
import textwrap

import pytest

from lagrange2c.errors import CompileError
from lagrange2c.run import jit

ROOT = pathlib.Path(__file__).resolve().parents[1]

HEADER = "int l2c_add(int a, int b);\n"
CDEF = "int l2c_add(int a, int b);"
SOURCE = textwrap.dedent("""\
    #include "add.h"
    #ifndef L2C_OFFSET
    #define L2C_OFFSET 0
    #endif
    int l2c_add(int a, int b) { return a + b + L2C_OFFSET; }
    """)


def sources(body=SOURCE):
    return {"add.h": HEADER, "add.c": body}


def build(body=SOURCE, options=jit.BuildOptions(), name="add"):
    return jit.build(name, sources(body), CDEF, options, main="add.c")


@pytest.fixture(autouse=True)
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("LAGRANGE2C_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


def leftovers(cache):
    """Temp build dirs still in the cache."""
    return [p for p in cache.iterdir() if p.name.startswith(".tmp-")]


def test_build_and_call(cache):
    lib = build()
    assert lib.lib.l2c_add(2, 40) == 42
    assert not lib.was_cached
    assert lib.path == cache / (lib.module_name + jit._EXT_SUFFIX)
    assert lib.module_name.startswith("_l2c_add_") and len(lib.module_name) == len("_l2c_add_") + 16
    # The sources are kept next to the module for inspection.
    assert (cache / lib.module_name / "add.c").read_text() == SOURCE
    assert leftovers(cache) == []


def test_second_build_is_cached(cache):
    first = build()
    mtime = first.path.stat().st_mtime_ns
    second = build()
    assert second.was_cached and second.module_name == first.module_name
    assert second.lib.l2c_add(1, 2) == 3
    assert second.path.stat().st_mtime_ns == mtime


def test_source_or_flags_change_gives_new_module(cache):
    base = build()
    changed = build(SOURCE.replace("a + b", "a + b + 1"))
    flagged = build(options=jit.BuildOptions(extra_flags=("-DL2C_OFFSET=10",)))
    assert len({base.module_name, changed.module_name, flagged.module_name}) == 3
    assert changed.lib.l2c_add(1, 1) == 3
    assert flagged.lib.l2c_add(1, 1) == 12  # the flag reached the compiler
    assert len(jit.cache_entries()) == 3


WRAP_PROBE = textwrap.dedent("""\
    #include <limits.h>
    #include "add.h"
    /* a + 1 > a: folded to 1 where signed overflow is undefined (the JIT's -fno-wrapv),
     * 0 at INT_MAX where it wraps (-fwrapv, in Python's own CFLAGS that cffi puts first) */
    int l2c_add(int a, int b) { return b ? a + b : (a + 1 > a); }
    """)


def test_the_jit_compiles_without_pythons_fwrapv(cache):
    """Python's CFLAGS carry -fwrapv, which cffi passes before the JIT's own flags; the JIT's
    -fno-wrapv comes later and wins (session 18: the wrap cost the pair loops 2-5 %)."""
    assert build(WRAP_PROBE).lib.l2c_add(2**31 - 1, 0) == 1
    wrapping = build(WRAP_PROBE, options=jit.BuildOptions(extra_flags=("-fwrapv",)))
    assert wrapping.lib.l2c_add(2**31 - 1, 0) == 0  # (the control: the probe sees the wrap)


def test_compile_args():
    args = jit.BuildOptions(openmp=False).compile_args()
    assert "-std=c99" in args and "-O3" in args and "-march=native" not in args
    assert "-march=native" in jit.BuildOptions(march_native=True).compile_args()
    assert jit.BuildOptions(openmp=False).link_args() == []


def test_cache_dir_env(monkeypatch, tmp_path):
    monkeypatch.setenv("LAGRANGE2C_CACHE_DIR", str(tmp_path / "a"))
    assert jit.cache_dir() == tmp_path / "a"
    monkeypatch.delenv("LAGRANGE2C_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert jit.cache_dir() == tmp_path / "xdg" / "lagrange2c"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert jit.cache_dir() == tmp_path / "home" / ".cache" / "lagrange2c"


def test_xdg_cache_home_is_used_for_builds(monkeypatch, tmp_path):
    monkeypatch.delenv("LAGRANGE2C_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    lib = build(SOURCE.replace("a + b", "b + a"))
    assert lib.path.parent == tmp_path / "xdg" / "lagrange2c"
    assert lib.path.exists()


def test_two_processes_build_the_same_module(cache):
    script = textwrap.dedent(f"""\
        from lagrange2c.run import jit
        lib = jit.build("race", {sources()!r}, {CDEF!r}, main="add.c")
        print(lib.lib.l2c_add(20, 22), lib.was_cached)
        """)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    procs = [subprocess.Popen([sys.executable, "-c", script], env=env, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE) for _ in range(2)]
    results = [p.communicate(timeout=120) + (p.returncode,) for p in procs]
    for out, err, rc in results:
        assert rc == 0, err
    values = [out.split() for out, _, _ in results]
    assert [v[0] for v in values] == ["42", "42"]
    assert sorted(v[1] for v in values) == ["False", "True"]  # exactly one of them compiled
    modules = list(cache.glob("_l2c_race_*" + jit._EXT_SUFFIX))
    assert len(modules) == 1
    assert leftovers(cache) == []
    # This process loads the other processes' module without compiling.
    lib = jit.build("race", sources(), CDEF, main="add.c")
    assert lib.was_cached and lib.lib.l2c_add(1, 1) == 2


def test_syntax_error_raises_compile_error(cache):
    bad = "#include \"add.h\"\nint l2c_add(int a, int b) { return a + ; }\n"
    with pytest.raises(CompileError) as info:
        build(bad)
    message = str(info.value)
    assert "\n" not in message and "add.c" in message and "expected expression" in message
    (log,) = (cache / "logs").iterdir()  # the whole compiler output, named in the message
    assert str(log) in message and "expected expression" in log.read_text()
    assert list(cache.glob("_l2c_*")) == []
    assert leftovers(cache) == []
    assert list((cache / "locks").iterdir()) == []


def test_cache_entries_and_clear(cache):
    assert jit.clear_cache() == 0  # the cache dir does not exist yet
    assert jit.cache_entries() == []
    lib = build()
    (entry,) = jit.cache_entries()
    assert entry["module"] == lib.module_name and entry["path"] == lib.path
    assert entry["size"] == lib.path.stat().st_size > 0 and entry["mtime"] > 0
    (cache / f".tmp-{lib.module_name}-stale").mkdir()  # a crashed build's leftovers
    assert jit.clear_cache() == 1
    assert jit.cache_entries() == []
    assert sorted(p.name for p in cache.iterdir()) == ["locks", "logs"]
    assert list((cache / "locks").iterdir()) == []


def test_openmp_probe(cache, record_property):
    body = '#include "probe.h"\nint l2c_openmp(void) {\n#ifdef _OPENMP\n return 1;\n#else\n return 0;\n#endif\n}\n'
    srcs = {"probe.h": "int l2c_openmp(void);\n", "probe.c": body}
    on = jit.build("omp", srcs, "int l2c_openmp(void);", jit.BuildOptions(openmp=True), main="probe.c")
    off = jit.build("omp", srcs, "int l2c_openmp(void);", jit.BuildOptions(openmp=False), main="probe.c")
    enabled = on.lib.l2c_openmp()
    record_property("openmp", enabled)
    print(f"OpenMP enabled: {bool(enabled)}")
    assert enabled == ("-fopenmp" in jit.BuildOptions().compile_args())
    assert off.lib.l2c_openmp() == 0
    assert on.module_name != off.module_name
