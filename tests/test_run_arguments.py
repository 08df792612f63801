"""`lagrange2c run`'s arguments (issue 19): each mistake is one line, exit 2, found before
any derivation or compilation and with nothing written; what --particles counts is said
per scene; --out refuses to mix a new run with a previous one unless --overwrite, which
removes only the files that run wrote."""

import contextlib
import io
import json

import h5py
import numpy as np
import pytest

from lagrange2c.cli import main, parser
from lagrange2c.simulate import rundir
from lagrange2c.simulate.scenes import SCENES, get
from lagrange2c.simulate.scenes import sedov as SEDOV


@pytest.fixture
def no_derivation(monkeypatch):
    """Any derivation (hence any compilation) fails the test."""
    from lagrange2c.api import Model

    def derived(self):
        raise AssertionError("a mistake in the arguments reached the derivation")
    monkeypatch.setattr(Model, "equations", property(derived))


def refused(*argv):
    """(exit code, the one stderr line) of `lagrange2c` with argv."""
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        try:
            code = main([str(a) for a in argv])
        except SystemExit as exit_:  # argparse's own errors
            code = exit_.code
    lines = err.getvalue().strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("lagrange2c: error: "), err.getvalue()
    return code, lines[0]


@pytest.mark.parametrize("option, value, message", [
    ("--particles", "0", "--particles: must be at least 1, got 0"),
    ("--particles", "-5", "--particles: must be at least 1, got -5"),
    ("--particles", "ten", "--particles: must be an integer, got 'ten'"),
    ("--particles", "2.5", "--particles: must be an integer"),
    ("--t-end", "-1", "--t-end: must be above 0, got -1"),
    ("--t-end", "0", "--t-end: must be above 0, got 0"),
    ("--t-end", "nan", "--t-end: must be finite"),
    ("--t-end", "inf", "--t-end: must be finite"),
    ("--t-end", "soon", "--t-end: must be a number, got 'soon'"),
    ("--threads", "-1", "--threads: must be at least 0, got -1"),
    ("--threads", "many", "--threads: must be an integer"),
    ("--snapshots", "0", "--snapshots: must be from 1 to 100000, got 0"),
    ("--snapshots", "100001", "--snapshots: must be from 1 to 100000"),
    ("--snapshots", "1e3", "--snapshots: must be an integer"),
])
def test_each_bad_run_argument_is_one_line_exit_2_and_writes_nothing(tmp_path, no_derivation,
                                                                     option, value, message):
    out = tmp_path / "o"
    code, line = refused("run", "sod", option, value, "--out", out)
    assert code == 2 and message in line
    assert not out.exists()


def test_too_few_particles_for_the_scenes_box_names_the_scenes_minimum(tmp_path, no_derivation):
    out = tmp_path / "o"
    code, line = refused("run", "sod", "--particles", "8", "--out", out)
    assert code == 2 and "particles: must be at least 9 for sod" in line
    assert "dense side" in line and "kernel reach exceeds half its periodic box" in line
    assert not out.exists()
    code, line = refused("run", "gresho", "--particles", "7", "--out", out)
    assert code == 2 and "at least 8 for gresho (particles per side" in line


def _fits_the_box(scene, state):
    """The C's condition (ERR_BOX_TOO_SMALL): each periodic side >= 2 support max(h)."""
    spec = scene.model_spec()
    reach = float(spec.kernel.support) * float(np.max(state["h"]))
    return all(not p or side >= 2 * reach for side, p in zip(spec.box.size, spec.box.periodic))


def _initial(name, n):
    if name.startswith("sedov"):  # the lattice control: the glass's h to 1e-2, no compile
        return SEDOV.initial(n, get(name).dimension, lattice="square")
    return get(name).initial(n)


@pytest.mark.parametrize("name", [n for n in SCENES if n not in ("dam_break", "kelvin_helmholtz")])
def test_a_scenes_minimum_particles_is_the_least_that_fits_its_periodic_box(name):
    scene = get(name)
    assert _fits_the_box(scene, _initial(name, scene.min_particles))
    assert not _fits_the_box(scene, _initial(name, scene.min_particles - 1))


def test_every_subcommand_help_has_a_description():
    import argparse

    sub = next(a for a in parser()._actions if isinstance(a, argparse._SubParsersAction))
    for name, command in sub.choices.items():
        assert command.description and len(command.description) > 40, name


def test_the_scene_listing_and_run_help_say_what_particles_counts():
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        assert main(["scenes"]) == 0
    for name, scene in SCENES.items():
        assert f"--particles N: {scene.particles}; default {scene.default_n}, at least " \
               f"{scene.min_particles}" in text.getvalue(), name
    assert "particles per side" in text.getvalue() and "dense side" in text.getvalue()
    help_text = io.StringIO()
    with contextlib.redirect_stdout(help_text), pytest.raises(SystemExit):
        main(["run", "--help"])
    help_text = " ".join(help_text.getvalue().split())
    assert "lagrange2c scenes" in help_text and "--overwrite" in help_text
    for name, scene in SCENES.items():  # the same per scene in `run --help`
        assert f"{name}: {scene.particles}; default {scene.default_n}, at least " \
               f"{scene.min_particles}" in help_text, name


def _previous_run(out, snapshots=3, listed=True):
    """A previous run's files as a run writes them: snapshots with lagrange2c's Code
    group, a plot and summary.json listing them (or not)."""
    out.mkdir(parents=True, exist_ok=True)
    names = [rundir.snapshot_name(k) for k in range(snapshots)]
    for name in names:
        with h5py.File(out / name, "w") as f:
            f.create_group("Code").attrs["Code"] = np.bytes_("lagrange2c")
    (out / "sound_wave_1d.png").write_bytes(b"png")
    summary = {"scene": "sound_wave_1d", "n": 8}
    if listed:
        summary["files"] = names + ["sound_wave_1d.png", "summary.json", "../escape.txt"]
    (out / "summary.json").write_text(json.dumps(summary))
    return names


def test_a_previous_run_in_out_is_refused_naming_it(tmp_path, no_derivation):
    out = tmp_path / "o"
    _previous_run(out)
    before = sorted(p.name for p in out.iterdir())
    code, line = refused("run", "sound_wave_1d", "--out", out)
    assert code == 2 and f"{out} holds a previous run" in line and "--overwrite" in line
    assert sorted(p.name for p in out.iterdir()) == before


def test_previous_run_recognises_only_lagrange2c_files(tmp_path):
    out = tmp_path / "o"
    snaps = _previous_run(out, listed=False)
    (tmp_path / "escape.txt").write_text("the user's")
    (out / "snapshot_0099.hdf5").write_bytes(b"not HDF5: a user's file")  # not ours
    (out / "notes.txt").write_text("the user's")
    # without a files list, the snapshots are known by their Code group only
    assert rundir.previous_run(out) == sorted(snaps + ["summary.json"])
    _previous_run(out)
    assert rundir.previous_run(out) == sorted(snaps + ["sound_wave_1d.png", "summary.json"])


def test_overwrite_replaces_a_previous_run_and_keeps_the_users_files(tmp_path):
    out = tmp_path / "o"
    old = _previous_run(out, snapshots=8)  # more snapshots than the new run writes
    (out / "notes.txt").write_text("the user's")
    (tmp_path / "escape.txt").write_text("the user's")
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        code = main(["run", "sound_wave_1d", "--particles", "8", "--t-end", "0.01", "--snapshots",
                     "2", "--threads", "1", "--out", str(out), "--overwrite"])
    assert code == 0
    lines = text.getvalue().splitlines()  # the stages as they go, each with its time
    assert lines[0] == "lagrange2c run sound_wave_1d"
    for stage in ("loading the scene", "deriving the equations", "compiling the C",
                  "plotting"):
        assert any(stage in line and line.rstrip().endswith(" s") for line in lines), stage
    assert any("100%" in line and "ETA" in line for line in lines)
    names = sorted(p.name for p in out.iterdir())
    assert names == ["notes.txt", "snapshot_0000.hdf5", "snapshot_0001.hdf5",
                     "snapshot_0002.hdf5", "sound_wave_1d.png", "summary.json"]
    assert old[-1] not in names and (tmp_path / "escape.txt").exists()
    assert json.loads((out / "summary.json").read_text())["files"] == names[1:]
    # and the run now in `out` is itself a previous run
    code, line = refused("run", "sound_wave_1d", "--out", out)
    assert code == 2 and "holds a previous run" in line


@pytest.mark.parametrize("name, content", [("snapshot_0001.hdf5", b"the user's own snapshot"),
                                           ("summary.json", b'{"my": "summary"}')])
def test_a_users_file_a_run_would_replace_is_refused_even_with_overwrite(tmp_path, no_derivation,
                                                                         name, content):
    out = tmp_path / "o"
    out.mkdir()
    (out / name).write_bytes(content)
    code, line = refused("run", "sound_wave_1d", "--out", out, "--overwrite")
    assert code == 2 and f"{name} exists and is not a lagrange2c run's" in line
    assert (out / name).read_bytes() == content


def test_a_rerun_into_the_default_directory_replaces_the_previous_run(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "lagrange2c-run" / "sound_wave_1d"
    argv = ["run", "sound_wave_1d", "--particles", "8", "--t-end", "0.01", "--threads", "1"]
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(argv + ["--snapshots", "4"]) == 0
        (out / "notes.txt").write_text("the user's")
        assert main(argv + ["--snapshots", "2"]) == 0  # no --out: the tool's own directory
    names = sorted(p.name for p in out.iterdir())
    assert names == ["notes.txt", "snapshot_0000.hdf5", "snapshot_0001.hdf5",
                     "snapshot_0002.hdf5", "sound_wave_1d.png", "summary.json"]
