"""The installed package, not the checkout: the CLI run from a directory outside the tree.

Several features once worked in a checkout and failed after ``pip install .`` (files
read relative to the source tree).  These tests run the ``lagrange2c`` entry point
that pip installed, with the working directory in a temporary folder and no
PYTHONPATH, after checking that it is this checkout's code (CI installs it with
``pip install '.[test,mpi,cuda]'``, the README's test command).
"""

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SOURCE = ROOT / "lagrange2c"


def _same_code(installed: Path) -> bool:
    """Every module of the checkout is installed with the same bytes (the installed
    package also holds the templates and examples, which the checkout keeps apart)."""
    for path in SOURCE.rglob("*.py"):
        copy = installed / path.relative_to(SOURCE)
        if not copy.is_file() or hashlib.sha256(copy.read_bytes()).digest() != \
                hashlib.sha256(path.read_bytes()).digest():
            return False
    return True


def _clean_env(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["LAGRANGE2C_CACHE_DIR"] = os.environ.get("LAGRANGE2C_CACHE_DIR", str(tmp_path / "cache"))
    return env


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """The installed package's folder, if it is this checkout's code; else skip (or fail in CI)."""
    where = tmp_path_factory.mktemp("outside")
    env = _clean_env(where)
    proc = subprocess.run([sys.executable, "-c", "import lagrange2c; print(lagrange2c.__file__)"],
                          cwd=where, env=env, capture_output=True, text=True)
    problem = None
    if proc.returncode != 0:
        problem = "lagrange2c is not installed (pip install '.[test,mpi,cuda]')"
    else:
        package = Path(proc.stdout.strip()).parent
        if package == SOURCE:
            problem = "lagrange2c is installed in editable mode: the checkout is what runs"
        elif not _same_code(package):
            problem = "the installed lagrange2c is not this checkout's code (pip install . again)"
    if problem:
        if os.environ.get("CI"):
            pytest.fail(problem)
        pytest.skip(problem)
    exe = shutil.which("lagrange2c", path=os.path.dirname(sys.executable) + os.pathsep + env["PATH"])
    assert exe, "pip installed no lagrange2c entry point"
    return {"exe": exe, "cwd": where, "env": env, "package": package}


def cli(installed, *args, timeout=300):
    return subprocess.run([installed["exe"], *args], cwd=installed["cwd"], env=installed["env"],
                          capture_output=True, text=True, timeout=timeout)


def test_the_installed_package_ships_its_templates_and_the_seed_example(installed):
    package = installed["package"]
    assert (package / "templates" / "model.c.j2").is_file()
    assert (package / "examples" / "beyond_monaghan.toml").is_file()


def test_installed_emit_writes_c_that_compiles(installed, tmp_path):
    spec = tmp_path / "polytrope.toml"
    shutil.copy(ROOT / "examples" / "polytrope_2d.toml", spec)
    proc = cli(installed, "emit", str(spec), "-o", str(tmp_path / "out"))
    assert proc.returncode == 0, proc.stderr
    sources = sorted((tmp_path / "out").glob("*.c"))
    assert sources
    cc = subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-c", *map(str, sources),
                         "-I", str(tmp_path / "out")], cwd=tmp_path, capture_output=True, text=True)
    assert cc.returncode == 0, cc.stderr


def test_installed_derive_beyond_prints_the_field_equations(installed):
    proc = cli(installed, "derive", "--beyond")
    assert proc.returncode == 0, proc.stderr
    assert "Euler" in proc.stdout and len(proc.stdout) > 1000


def test_installed_report_help_describes_the_report(installed):
    proc = cli(installed, "report", "--help")
    assert proc.returncode == 0, proc.stderr
    assert "usage:" in proc.stdout


def test_installed_run_integrates_the_default_scene_and_writes_its_summary(installed, tmp_path):
    out = tmp_path / "run"
    proc = cli(installed, "run", "--particles", "50", "--t-end", "0.05", "--out", str(out),
               "--threads", "1")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["steps"] > 0
    assert list(out.glob("*.hdf5"))


def test_installed_bad_input_is_one_line_and_exit_2(installed, tmp_path):
    spec = tmp_path / "bad.toml"
    spec.write_text('name = "bad"\ndimension = 2\n[lagrangian]\ndensity = "rho*nosuch"\n')
    proc = cli(installed, "emit", str(spec), "-o", str(tmp_path / "o"))
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and "bad.toml" in proc.stderr


def test_installed_fit_recovers_the_sound_wave_of_the_example_fit_file(installed, tmp_path):
    for name in ("fit_sound_wave.toml", "fit_sound_wave_model.toml", "fit_sound_wave_initial.npz",
                 "fit_sound_wave_target.npz"):
        shutil.copy(ROOT / "examples" / "fit_sound_wave" / name, tmp_path / name)
    proc = cli(installed, "fit", str(tmp_path / "fit_sound_wave.toml"), "--out", str(tmp_path / "fit"))
    assert proc.returncode == 0, proc.stderr
    values = json.loads((tmp_path / "fit" / "fit.json").read_text())["values"]
    assert abs(values["K"] - 1.0) < 1e-6 and abs(values["vx_sin_x"] - 0.05) < 1e-6, values
