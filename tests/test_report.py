"""The report sweep and the stability battery in their tiny modes (a few seconds)."""

import json
import math

import pytest

pytest.importorskip("matplotlib")

from lagrange2c.studies.report import fit_order, run_report  # noqa: E402
from lagrange2c.studies.stability import COLUMNS, run_battery  # noqa: E402


def _numbers(x):
    if isinstance(x, dict):
        for v in x.values():
            yield from _numbers(v)
    elif isinstance(x, list):
        for v in x:
            yield from _numbers(v)
    elif isinstance(x, float):
        yield x


def test_fit_order():
    assert fit_order([0.1, 0.05, 0.025], [1e-2, 2.5e-3, 6.25e-4]) == pytest.approx(2.0)


def test_report_tiny(tmp_path):
    path = run_report(str(tmp_path), quick=True, tiny=True)
    assert path == tmp_path / "report.md" and path.exists()
    for name in ("results.json", "work_precision_sound_wave_1d.png",
                 "convergence_sound_wave_1d.png", "energy_vs_dt.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    res = json.loads((tmp_path / "results.json").read_text())
    assert res["runs"] and all(math.isfinite(v) for r in res["runs"] for v in _numbers(r))
    order = res["convergence_orders"]["sound_wave_1d / quintic h=dx"]
    assert order > 1.5
    assert res["energy_vs_dt"]["fitted_order"] > 1.5
    assert "lagrange2c report" in path.read_text() or "run_report" in path.read_text()


def test_battery_tiny(tmp_path):
    rows = run_battery(str(tmp_path), quick=True, tiny=True)
    assert (tmp_path / "stability.md").exists() and (tmp_path / "stability.json").exists()
    for r in rows:
        assert set(COLUMNS) <= set(r)
    r123 = next(r for r in rows if r["case"].startswith("123"))
    assert not r123["any_nan"]
    assert r123["survived"] == "yes" or r123["guard"]
    assert math.isfinite(r123["rho_min"]) and math.isfinite(r123["rho_max"])
