"""Scene files and run arguments that are wrong (issue 21): each is one SpecError line
(exit 2 from the CLI) found before anything is compiled or allocated, and a snapshot
that cannot be written ends the run with its failure recorded in summary.json."""

import contextlib
import io
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT

from lagrange2c.cli import main
from lagrange2c.errors import SpecError
from lagrange2c.simulate.driver import load_scene_file, run_scene
from lagrange2c.simulate.scenes import get


def cli(*args):
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        code = main([str(a) for a in args])
    lines = err.getvalue().strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("lagrange2c: error: "), err.getvalue()
    return code, lines[0]


def scene_file(tmp_path, body, base='"sod"'):
    path = tmp_path / "scene.toml"
    path.write_text(f"[scene]\nbase = {base}\n{body}\n")
    return path


def refused(path, match):
    with pytest.raises(SpecError, match=match) as info:
        load_scene_file(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_a_scene_dissipation_alpha_that_is_python_code_is_refused_and_never_run(tmp_path):
    marker = tmp_path / "ran"
    path = scene_file(tmp_path, "[scene.dissipation]\nviscosity = { alpha = "
                      f"\"__import__('os').system('touch {marker}') or 1\" }}")
    code, line = cli("run", path, "--out", tmp_path / "o")
    assert code == 2 and "viscosity.alpha: must be a number, got a string" in line
    assert not marker.exists() and not (tmp_path / "o").exists()


@pytest.mark.parametrize("body, match", [
    ('alpha = "x**99999999999"', "alpha: must be a number, got a string"),
    ("alpha = nan", "alpha: must be finite"),
    ("alpha = [1, 2]", "alpha: must be a number, got an array"),
    ("alpha = true", "alpha: must be a number, got a boolean"),
    ("alpha = 1, alpah = 2", "unknown key.*'alpah'"),
])
def test_a_scene_viscosity_value_that_is_not_a_number_is_refused(tmp_path, body, match):
    refused(scene_file(tmp_path, f"[scene.dissipation]\nviscosity = {{ {body} }}"), match)


@pytest.mark.parametrize("body, match", [
    ("viscosity = 1", "viscosity: must be a table"),
    ("switch = { alpha_min = 0.1 }", "a viscosity switch needs a viscosity"),
    ("visc = { alpha = 1 }", "unknown dissipation term"),
])
def test_a_scene_dissipation_table_of_the_wrong_shape_is_refused(tmp_path, body, match):
    refused(scene_file(tmp_path, f"[scene.dissipation]\n{body}"), match)


@pytest.mark.parametrize("body, base, match", [
    ("", '["sod"]', r"\[scene\] base: must be a string, got an array"),
    ("model = 123", '"sod"', r"\[scene\] model: must be a string, got an integer"),
    ("snapshot = 5", '"sod"', r"\[scene\] snapshot: must be a string"),
    ("dissipation = 1", '"sod"', r"\[scene\] dissipation: must be a table"),
    ("particles = true", '"sod"', r"particles: must be an integer, got a boolean"),
    ("particles = 0", '"sod"', r"particles: must be at least 1"),
    ("particles = " + "9" * 5000, '"sod"', r"invalid TOML"),
    ("[scene.dissipation]\nviscosity = { alpha = " + "9" * 400 + " }", '"sod"',
     r"alpha: must be at most 100, got 9+\.\.\.$"),
    ("n_outputs = 0.5", '"sod"', r"n_outputs: must be an integer, got a float"),
    ("n_outputs = 1e9", '"sod"', r"n_outputs: must be an integer, got a float"),
    ("n_outputs = 1000000000", '"sod"', r"n_outputs: must be at most 100000"),
    ("courant = nan", '"sod"', r"courant: must be finite"),
    ("courant = inf", '"sod"', r"courant: must be finite"),
    ("courant = 1e6", '"sod"', r"courant: must be at most 1"),
    ("t_end = inf", '"sod"', r"t_end: must be finite"),
    ("t_end = -1", '"sod"', r"t_end: must be above 0"),
    ("t_end = true", '"sod"', r"t_end: must be a number, got a boolean"),
])
def test_a_scene_key_of_the_wrong_type_or_range_is_one_line(tmp_path, body, base, match):
    refused(scene_file(tmp_path, body, base=base), match)


def test_a_scene_file_that_is_not_a_regular_file_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    refused(fifo, "not a regular file")
    model = tmp_path / "m.toml"
    model.symlink_to("/dev/zero")
    refused(scene_file(tmp_path, 'model = "m.toml"'), "not a regular file")


def _snapshot(tmp_path, drop=()):
    from lagrange2c.simulate.snapshots import write_snapshot

    n = 8
    snap = {"t": 0.0, "x": np.linspace(0, 1, n)[:, None], "v": np.zeros((n, 1)),
            "m": np.full(n, 0.125), "h": np.full(n, 0.2), "A": np.ones(n)}
    write_snapshot(tmp_path / "ic.hdf5", {k: v for k, v in snap.items() if k not in drop})


@pytest.mark.parametrize("kind, match", [
    ("missing", "no such file"), ("text", "not an HDF5 file"),
    ("directory", "not a regular file"), ("no_masses", "PartType0 lacks Masses"),
])
def test_a_snapshot_that_is_not_initial_conditions_is_refused(tmp_path, kind, match):
    snap = tmp_path / "ic.hdf5"
    if kind == "text":
        snap.write_text("x = 1\n")
    elif kind == "directory":
        snap.mkdir()
    elif kind == "no_masses":
        _snapshot(tmp_path, drop=("m",))
    refused(scene_file(tmp_path, 'snapshot = "ic.hdf5"'), rf"\[scene\] snapshot: .*{match}")


def test_a_snapshot_without_its_header_is_refused(tmp_path):
    import h5py

    with h5py.File(tmp_path / "ic.hdf5", "w") as f:
        f.create_dataset("PartType0/Masses", data=np.ones(3))
    refused(scene_file(tmp_path, 'snapshot = "ic.hdf5"'), "no Header/Time")


def test_a_valid_snapshot_gives_the_initial_conditions(tmp_path):
    _snapshot(tmp_path)
    scene, _ = load_scene_file(scene_file(tmp_path, 'snapshot = "ic.hdf5"'))
    state = scene.initial(None)
    # the snapshot's time comes along: a run from a snapshot continues from it (restart)
    assert state["x"].shape == (8, 1) and state["m"][0] == 0.125 and state["t"] == 0.0


@pytest.mark.parametrize("scene, n", [("sod", 10**9), ("gresho", 10**5)])
def test_a_run_too_large_for_memory_is_refused_before_allocating(scene, n):
    with pytest.raises(SpecError, match="more than the memory budget"):
        run_scene(get(scene), n=n, write_files=False)


# the command line's own mistakes (--t-end, --particles...): tests/test_run_arguments.py


def test_a_run_output_that_is_a_file_is_refused_before_compiling(tmp_path):
    (tmp_path / "f").write_text("keep")
    code, line = cli("run", "sod", "--out", tmp_path / "f")
    assert code == 2 and "exists and is not a directory" in line


def test_a_full_disk_while_a_snapshot_is_written_is_one_line_and_recorded(tmp_path):
    """ulimit -f (SIGXFSZ ignored, as on a full disk the write just fails): a snapshot
    of 256 particles (~29 kB) exceeds the limit; summary.json and the compiler's
    OpenMP probe (~16 kB) do not."""
    run_scene(get("sound_wave_1d"), n=32, t_end=0.01, write_files=False)  # compile outside

    def limit():
        import resource
        import signal

        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000))
    out = tmp_path / "o"
    proc = subprocess.run([sys.executable, "-m", "lagrange2c.cli", "run", "sound_wave_1d",
                           "--particles", "256", "--t-end", "0.01", "--out", str(out)],
                          capture_output=True, text=True, cwd=ROOT, preexec_fn=limit,
                          env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=120)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert "snapshot_0000.hdf5: cannot write: File too large" in lines[0]
    assert sorted(p.name for p in out.iterdir()) == ["summary.json"]  # no .tmp left
    summary = json.loads((out / "summary.json").read_text())
    assert "File too large" in summary["failed"] and summary["last_good_snapshot"] is None
