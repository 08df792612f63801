"""Outputs go through one atomic writer (lagrange2c.fileio), and TOML is written by
tomli-w, so any string survives the round trip through tomllib."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest

from lagrange2c.fileio import write_text
from lagrange2c.front.builder import SpecBuilder

PACKAGE = Path(__file__).resolve().parent.parent / "lagrange2c"

NASTY = ['say "hi"', "back\\slash", "two\nlines", "tab\there", "quote ' and \"\"\" triple",
         "unicode ρ and \x7f", "\\u0041 is not A", "ends with \\"]


@pytest.mark.parametrize("text", NASTY)
def test_a_builder_string_with_quotes_newlines_or_backslashes_round_trips_through_tomllib(text):
    gas = SpecBuilder("gas", 1, text, {"u": text}, {"K": 1.5}, text, weight=text)
    doc = tomllib.loads(gas.toml())
    assert doc["lagrangian"]["density"] == text and doc["lagrangian"]["weight"] == text
    assert doc["lagrangian"]["definitions"] == {"u": text} and doc["kernel"]["name"] == text
    assert doc["parameters"] == {"K": 1.5}


def test_the_hand_written_quoting_it_replaces_did_not_round_trip():
    """The control: quoting by '"' + value + '"' (the writer before tomli-w)."""
    broken = 0
    for text in NASTY:
        try:
            broken += tomllib.loads(f'a = "{text}"\n')["a"] != text
        except tomllib.TOMLDecodeError:
            broken += 1
    assert broken >= 5


def test_builder_numbers_and_booleans_are_read_back_exactly():
    gas = SpecBuilder("gas", 2, "rho", {}, {"a": 0.1, "b": 1e-300, "c": 2.0 / 3.0}, "cubic_spline",
                      box=((0.0, -0.5), (1.0, 2.0), (True, False)), energy_output=False)
    doc = tomllib.loads(gas.toml())
    assert doc["parameters"] == {"a": 0.1, "b": 1e-300, "c": 2.0 / 3.0}
    assert doc["box"] == {"lower": [0.0, -0.5], "size": [1.0, 2.0], "periodic": [True, False]}
    assert doc["codegen"] == {"energy": False} and doc["smoothing"]["eta"] == 1.2


# Writes that bypass fileio: each is allowed for the reason given, and nothing else.
ALLOWED = {
    ("run/jit.py", "os.replace"): "moves cffi's finished build (not a write) into the cache",
    ("run/jit.py", "tempfile"): "the build's private directory and the compiler's captured output",
    ("run/jit.py", ".write_text("): "sources into that private directory (moved into place whole)",
    ("cli.py", "tempfile"): "a compile log's name in /tmp when the cache has none",
    ("fileio.py", "os.replace"): "the atomic writer itself",
    ("fileio.py", "tempfile"): "the writability probe",
    ("parallel/launch.py", 'open(os.devnull, "w"'): "silences the output of MPI ranks other than 0",
    ("studies/report_cold.py", "tempfile"): "an empty compile cache for a cold-compile run, removed after it",
}
WRITES = re.compile(r"\bos\.replace\(|\bos\.rename\(|\btempfile\.\w+\(|\.write_text\(|"
                    r"\.write_bytes\(|\bopen\([^)]*['\"][wax]b?['\"]")


def _kind(match):
    text = match.group(0)
    return "tempfile" if text.startswith("tempfile") else "os.replace" if "replace" in text \
        else text


def test_every_output_of_the_package_goes_through_the_one_atomic_writer():
    found = set()
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE).as_posix()
        for line in path.read_text().splitlines():
            code = line.split("#")[0]
            for m in WRITES.finditer(code):
                found.add((rel, _kind(m), code.strip()))
    stray = sorted(f"{rel}: {line}" for rel, kind, line in found if (rel, kind) not in ALLOWED)
    assert stray == [], "\n".join(stray)
    assert {(rel, kind) for rel, kind, _ in found} >= {("fileio.py", "os.replace")}  # it sees


def test_write_text_replaces_a_file_atomically_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "a" / "out.md"
    write_text(target, "first")
    write_text(target, "second ρ")
    assert target.read_text(encoding="utf-8") == "second ρ"
    assert [p.name for p in target.parent.iterdir()] == ["out.md"]
