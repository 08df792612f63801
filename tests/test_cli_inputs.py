"""Hostile or careless command lines (issue 21): every one ends in exactly one line
``lagrange2c: error: ...`` with exit code 2, runs no user text as code, and leaves
no half-written output."""

import contextlib
import io
import json
import os

import numpy as np
import pytest
from conftest import example, run_cli

from lagrange2c.cli import main, one_line


def cli(*args):
    """The CLI in this process (no compile needed here): (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main([str(a) for a in args])
        except SystemExit as exit_:  # argparse's own checks (--threads -1...)
            code = exit_.code
    return code, out.getvalue(), err.getvalue()


def one_error_line(err):
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("lagrange2c: error: "), err
    return lines[0]


def devnull_or_skip():
    """/dev/null, if it is still the device (old code run as root replaced it by a file)."""
    import stat

    if not stat.S_ISCHR(os.stat("/dev/null").st_mode):
        pytest.skip("/dev/null is not a character device on this machine")
    return "/dev/null"


def leftovers(directory):
    return [p.name for p in directory.rglob("*") if p.name.startswith(".")]


def test_a_dissipation_alpha_that_is_python_code_is_refused_and_never_run(tmp_path):
    marker = tmp_path / "ran"
    code_text = f"__import__('os').system('touch {marker}') or 1"
    config = json.dumps({"viscosity": {"alpha": code_text}})
    code, _, err = run_cli("emit", example("polytrope_1d"), "-o", tmp_path / "c",
                           "--integrator", "--dissipation", config)
    assert code == 2 and "viscosity.alpha: must be a number, got a string" in \
        one_error_line(err)
    assert not marker.exists() and not (tmp_path / "c").exists()


def test_a_dissipation_alpha_that_would_hang_sympy_is_refused_at_once(tmp_path):
    code, _, err = cli("emit", example("polytrope_1d"), "-o", tmp_path, "--integrator",
                       "--dissipation", '{"viscosity": {"alpha": "x**99999999999"}}')
    assert code == 2 and "must be a number" in one_error_line(err)


@pytest.mark.parametrize("config, problem", [
    ("1", "must be a table"), ("[1, 2]", "must be a table"), ("{nonsense", "not JSON"),
    ('"viscosity"', "must be a table"), ('{"viscosity": 1}', "viscosity: must be a table"),
    ('{"viscosity": {"alpha": [1, 2]}}', "alpha: must be a number, got an array"),
    ('{"viscosity": {"alpha": true}}', "alpha: must be a number, got a boolean"),
    ('{"viscosity": {"alpha": NaN}}', "alpha: must be finite"),
    ('{"viscosity": {"alpha": Infinity}}', "alpha: must be finite"),
    ('{"viscosity": {"alpha": -1}}', "alpha: must be at least 0"),
    ('{"viscosity": {"alpah": 1}}', "unknown key(s) 'alpah'"),
    ('{"switch": {"alpha_min": 0.1}}', "a viscosity switch needs a viscosity"),
    ('{"viscosity": {}, "switch": {"kind": "other"}}', "unknown switch 'other'"),
    ('{"viscosity": {}, "switch": {"alpha_min": 2}}', "alpha_min must not exceed alpha_max"),
    ("[" * 100000, "not JSON"),
    ('{"viscosity": {"alpha": ' + "9" * 5000 + "}}", "not JSON"),
    ('{"viscosity": {"alpha": ' + "9" * 400 + "}}", "must be at most 100, got 999"),
])
def test_emit_dissipation_json_that_is_not_a_table_of_numbers_is_one_line(tmp_path, config,
                                                                          problem):
    code, _, err = cli("emit", example("polytrope_1d"), "-o", tmp_path / "c", "--integrator",
                       "--dissipation", config)
    assert code == 2 and problem in one_error_line(err)
    assert not (tmp_path / "c").exists()


def test_dissipation_numbers_become_exact_rationals():
    import sympy as sp

    from lagrange2c.simulate.driver import dissipation_from

    d = dissipation_from({"viscosity": {"alpha": 1.4}, "switch": {"alpha_min": 0.05}})
    assert d.viscosity_alpha == sp.Rational(7, 5) and d.viscosity_beta == 2
    assert d.switch_alpha_min == sp.Rational(1, 20) and d.switch_alpha_max == sp.Rational(7, 5)


@pytest.mark.parametrize("target", ["file", "under_file", "proc", "devnull"])
def test_an_emit_output_that_cannot_be_a_directory_is_one_line(tmp_path, target):
    regular = tmp_path / "f"
    regular.write_text("keep")
    out = {"file": regular, "under_file": regular / "c", "proc": "/proc/l2c/c",
           "devnull": None}[target] or devnull_or_skip()
    code, _, err = cli("emit", example("polytrope_1d"), "-o", out)
    assert code == 2 and str(out) in one_error_line(err)
    assert regular.read_text() == "keep" and leftovers(tmp_path) == []


@pytest.mark.parametrize("target", ["directory", "under_file", "proc", "devnull"])
def test_an_eval_output_that_cannot_be_a_file_is_refused_before_any_work(tmp_path, target):
    regular = tmp_path / "f"
    regular.write_text("keep")
    out = {"directory": tmp_path, "under_file": regular / "o.npz", "proc": "/proc/o.npz",
           "devnull": None}[target] or devnull_or_skip()
    # the state does not exist: the output is checked first, before compiling
    code, _, err = cli("eval", example("polytrope_1d"), "--state", tmp_path / "none.npz",
                       "--out", out)
    assert code == 2 and str(out) in one_error_line(err)
    assert regular.read_text() == "keep" and leftovers(tmp_path) == []


def test_a_derive_output_that_is_a_directory_is_one_line(tmp_path):
    code, _, err = cli("derive", example("polytrope_1d"), "-o", tmp_path)
    assert code == 2 and "is a directory" in one_error_line(err)


def _fsize_limit(limit):
    """preexec_fn of a child whose files may not exceed ``limit`` bytes: a full disk
    (SIGXFSZ ignored, so writes fail with EFBIG instead of killing it)."""
    def apply():
        import resource
        import signal

        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return apply


def test_an_output_on_a_full_disk_is_one_line_and_leaves_nothing(tmp_path):
    import subprocess
    import sys

    from conftest import ROOT

    out = tmp_path / "c"
    proc = subprocess.run([sys.executable, "-m", "lagrange2c.cli", "emit",
                           str(example("polytrope_1d")), "-o", str(out)],
                          capture_output=True, text=True, cwd=ROOT,
                          preexec_fn=_fsize_limit(1000),
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 2 and "File too large" in one_error_line(proc.stderr)
    assert list(out.iterdir()) == []  # neither file, no temporaries


def test_save_npz_leaves_the_old_file_when_writing_fails(tmp_path):
    from lagrange2c.errors import OutputError
    from lagrange2c.fileio import save_npz

    path = tmp_path / "o.npz"
    path.write_bytes(b"old")

    class Unsaveable:
        def __array__(self, *a, **k):
            raise OSError(28, "No space left on device")

    with pytest.raises(OutputError, match="No space left on device"):
        save_npz(path, {"x": Unsaveable()})
    assert path.read_bytes() == b"old" and leftovers(tmp_path) == []


@pytest.mark.parametrize("threads", ["-1", "-3000000000"])
def test_a_negative_thread_count_is_one_line(tmp_path, threads):
    code, _, err = cli("eval", example("polytrope_1d"), "--state", tmp_path / "s.npz",
                       "--out", tmp_path / "o.npz", "--threads", threads)
    assert code == 2 and "--threads" in one_error_line(err)


@pytest.mark.parametrize("threads", [100000, 3000000000])
def test_a_huge_thread_count_is_clamped_with_a_note(threads):
    import argparse

    from lagrange2c.cli import _threads

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        got = _threads(argparse.Namespace(threads=threads))
    assert got == 4 * os.cpu_count() and "note: --threads" in err.getvalue()


def test_a_huge_thread_count_runs_an_eval(tmp_path):
    from lagrange2c.front.spec import load_spec
    from lagrange2c.verify.check import random_state

    st = random_state(load_spec(example("polytrope_1d")), 20, seed=1)
    np.savez(tmp_path / "s.npz", **{k: st[k] for k in ("x", "v", "m", "h")})
    code, _, err = run_cli("eval", example("polytrope_1d"), "--state", tmp_path / "s.npz",
                           "--out", tmp_path / "o.npz", "--threads", "3000000000")
    assert code == 0 and "note: --threads" in err, err
    assert (tmp_path / "o.npz").exists()


def test_a_spec_name_with_a_newline_is_still_one_error_line(tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text('name = "x\\n"\ndimension = 1\n')
    code, _, err = cli("emit", spec, "-o", tmp_path / "c")
    assert code == 2 and "\\n" in one_error_line(err)


def test_every_control_character_is_escaped_in_an_error_line():
    assert one_line("a\nb\r\x1b[31mc\u2028d") == "a\\nb\\r\\x1b[31mc\\u2028d"
    assert one_line("ρ 𝑟 ok") == "ρ 𝑟 ok"


def test_a_compile_error_is_one_line_with_the_log_written_to_a_file(monkeypatch):
    from lagrange2c import api
    from lagrange2c.errors import CompileError

    gcc = "\n".join(f"x.c:{k}: error: something" for k in range(20))

    def failing_load(*a, **k):
        raise CompileError(f"compiling x.c for module m failed: exit 1\n{gcc}")
    monkeypatch.setattr(api, "load", failing_load)
    code, _, err = cli("check", example("polytrope_1d"))
    line = one_error_line(err)
    assert code == 2 and "compiling x.c for module m failed" in line
    log = line.rsplit("compiler output in ", 1)[1].rstrip(")")
    try:
        assert "x.c:19: error" in open(log).read()
    finally:
        os.unlink(log)


@pytest.mark.parametrize("kind", ["fifo", "dev_zero", "directory", "huge"])
def test_a_spec_that_is_not_a_small_regular_file_is_refused_without_blocking(tmp_path, kind):
    spec = tmp_path / "s.toml"
    if kind == "fifo":
        os.mkfifo(spec)
    elif kind == "dev_zero":
        spec.symlink_to("/dev/zero")
    elif kind == "directory":
        spec.mkdir()
    else:
        spec.write_text("# " + "x" * (2 << 20) + "\n")
    for command in (["emit", spec, "-o", tmp_path / "c"], ["derive", spec]):
        code, _, err = cli(*command)
        assert code == 2 and "cannot read spec" in one_error_line(err), command


def test_an_oserror_from_a_user_path_is_one_line_with_a_hint(monkeypatch):
    import argparse

    from lagrange2c import cli as cli_module

    def broken(args):
        raise PermissionError(13, "Permission denied", "/some/where")

    class Parser:
        def parse_args(self, argv):
            return argparse.Namespace(func=broken)
    monkeypatch.setattr(cli_module, "parser", Parser)
    code, _, err = cli("scenes")
    assert code == 2 and "/some/where: Permission denied" in one_error_line(err)


@pytest.mark.parametrize("argv", [["eval", "s.toml", "--state", "a", "--out", "b", "--threads",
                                   "many"], ["run", "--t-end", "soon"], ["nonsense"], []])
def test_a_malformed_command_line_is_one_error_line_too(argv):
    err = io.StringIO()
    with contextlib.redirect_stderr(err), pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2 and "--help" in one_error_line(err.getvalue())
