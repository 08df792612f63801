"""Typed scene models: a variant made with dataclasses.replace on a scene's SpecBuilder
is the spec the edited TOML text gave (the same ModelSpec, text hash included, so the
same emitted C), and no scene or study edits model text."""

import ast
import dataclasses
from pathlib import Path

import pytest

from lagrange2c.errors import SpecError
from lagrange2c.front.builder import SpecBuilder
from lagrange2c.front.spec import loads_spec
from lagrange2c.simulate.scenes import dam_break, get
from lagrange2c.studies.report import sound_wave_variant
from lagrange2c.studies.stability import dam_break_c0

PACKAGE = Path(__file__).resolve().parent.parent / "lagrange2c"


def same_spec(scene, text):
    """The scene's spec is the one parsed from ``text`` (the pre-builder route)."""
    assert scene.model.toml() == text
    assert scene.model_spec() == loads_spec(text, source=f"<scene {scene.name}>")


def test_kernel_and_smoothing_variant_is_the_edited_text():
    base = get("sound_wave_1d").model.toml()
    assert 'name = "cubic_spline"' in base  # (the scene's kernel: the edit below changes it)
    text = base.replace('name = "cubic_spline"', 'name = "quintic_spline"').replace(
        'mode = "fixed"', 'mode = "adaptive"\neta = 1.0')
    same_spec(sound_wave_variant(1, "quintic_spline", eta=1.0), text)


def test_parameter_variant_is_the_edited_text():
    scene = dam_break_c0(100, 10, 0.1)
    B = dict(scene.model.parameters)["B"]
    assert B != dam_break.B
    same_spec(scene, dam_break.model().toml().replace(f"B = {dam_break.B!r}", f"B = {B!r}"))


def test_builder_spec_is_validated_and_cached():
    gas = SpecBuilder("gas", 1, "rho*v2/2 - rho*u", {"u": "rho"}, {}, "cubic_spline")
    assert gas.spec() is gas.spec()
    assert dataclasses.replace(gas, eta=1.0).spec().smoothing.eta == 1
    with pytest.raises(SpecError, match="kernel"):
        dataclasses.replace(gas, kernel="no_such_kernel").spec()


def _text_edits(path):
    """`x.replace(...)` calls other than dataclasses.replace in one source file."""
    tree = ast.parse(path.read_text())
    return [ast.unparse(node) for node in ast.walk(tree)
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
            and node.func.attr == "replace"
            and not (isinstance(node.func.value, ast.Name) and node.func.value.id == "dataclasses")]


def test_scenes_and_studies_edit_no_model_text():
    allowed = {"str(v).replace('|', '\\\\|')"}  # (a markdown table cell in stability.md)
    sources = sorted((PACKAGE / "simulate" / "scenes").glob("*.py")) + sorted(
        (PACKAGE / "studies").glob("*.py"))
    edits = {str(p.relative_to(PACKAGE)): e for p in sources
             if (e := [c for c in _text_edits(p) if c not in allowed])}
    assert not edits
    assert not [p for p in PACKAGE.rglob("*.py") if "model_toml" in p.read_text()]
