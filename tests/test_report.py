"""The report sweep and the stability battery in their tiny modes (a few seconds)."""

import json
import math

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from lagrange2c.studies import report_compare as RC  # noqa: E402
from lagrange2c.studies.report import DEFAULT_SW1, PeerJSONError, fit_order, run_report  # noqa: E402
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


def test_loglog_interpolation_is_exact_on_a_power_law_and_bounds_outside_it():
    xs = [1.0, 10.0, 100.0]
    ys = [x**-0.5 for x in xs]
    y, op = RC.loglog_at(xs, ys, 3.7)
    assert op == "" and y == pytest.approx(3.7**-0.5, rel=1e-12)
    # a kink: each segment its own power law (linear interpolation would give 0.1 at x = 5.5)
    y, _ = RC.loglog_at([1.0, 10.0], [1.0, 0.01], 10**0.5)
    assert y == pytest.approx(0.1, rel=1e-12)
    assert RC.loglog_at(xs, ys, 0.5) == (1.0, "≥")  # no extrapolation: the cheapest run bounds it
    assert RC.loglog_at(xs, ys, 1e3) == (pytest.approx(0.1), "≤")


def _row(code, scheme, n, err, wall, cold=False):
    return {"code": code, "scene": "sound_wave_1d", "scheme": scheme, "n": n, "t_end": 1.0,
            "steps": 10, "cold": cold, "errors": {"rho": err},
            "seconds": {"start_up": 0.0, "compile": 0.0, "integration": wall}}


def test_equal_wall_and_equal_error_ratios_on_synthetic_curves_with_known_answers():
    # ours: e = 1e-2 / w on w = 1, 2, 4, 8; PySPH: e = 2e-2 / w on w = 1, 10, 100 (twice ours)
    ours = [_row("lagrange2c", "us", n, 1e-2 / w, w) for n, w in ((8, 1.0), (16, 2.0), (32, 4.0),
                                                                   (64, 8.0))]
    peers = [_row("pysph", "p", n, 2e-2 / w, w) for n, w in ((8, 1.0), (16, 10.0), (32, 100.0))]
    cmp = RC.compare(ours, peers, ("rho",))
    wall = {r["n"]: r for r in cmp["equal_wall"] if r["cost"] == "integration"}
    assert wall[16]["ratio"] == pytest.approx(0.5) and wall[16]["ratio_op"] == ""
    eq_n = {r["n"]: r["ratio"] for r in cmp["equal_n"]}
    assert eq_n == pytest.approx({8: 0.5, 16: (1e-2 / 2) / (2e-2 / 10), 32: (1e-2 / 4) / 2e-4})
    err = {r["n"]: r for r in cmp["equal_error"] if r["cost"] == "integration"}
    # PySPH n=16 reaches 2e-3 in 10 s; we reach 2e-3 at w = 5 s: half the time
    assert err[16]["ratio"] == pytest.approx(0.5) and err[16]["ratio_op"] == ""
    # PySPH n=32 (2e-4) is below our finest error: only a bound, our finest 8 s / 100 s
    assert err[32]["ratio_op"] == "≥" and err[32]["ratio"] == pytest.approx(0.08)
    assert "lower at rho n=8" in RC.verdict("sound_wave_1d", cmp)


def test_a_better_peer_gives_ratios_above_one_and_a_losing_verdict():
    ours = [_row("lagrange2c", "us", n, 1e-2 / n, 1.0 * n) for n in (8, 16, 32)]
    peers = [_row("pysph", "p", n, 1e-3 / n, 1.0 * n) for n in (8, 16, 32)]
    cmp = RC.compare(ours, peers, ("rho",))
    assert all(r["ratio"] == pytest.approx(10.0) for r in cmp["equal_n"])
    assert all(r["ratio"] > 1 for r in cmp["equal_wall"])
    text = RC.verdict("sound_wave_1d", cmp)
    assert "lower nowhere" in text and "higher at rho n=8, rho n=16, rho n=32" in text


def test_a_peer_json_without_the_wall_split_is_refused(tmp_path):
    bad = tmp_path / "peer.json"
    row = _row("pysph", "p", 32, 1e-3, 1.0)
    del row["seconds"]["compile"]
    bad.write_text(json.dumps({"pysph_version": "x", "rows": [row]}))
    with pytest.raises(PeerJSONError, match="not a peer_report.json"):
        run_report(str(tmp_path / "out"), tiny=True, peer=True, peer_json=str(bad))
    with pytest.raises(PeerJSONError, match="no such file"):
        run_report(str(tmp_path / "out"), tiny=True, peer=True, peer_json=str(tmp_path / "none"))
    assert not (tmp_path / "out").exists()  # refused before anything was written


def test_report_tiny(tmp_path):
    # a synthetic PySPH curve for the tiny sweep's sound_wave_1d n = 32, 64, and a control
    # (fixed_h) far below it that the comparison must not take as the best PySPH scheme
    peer = tmp_path / "peer.json"
    rows = [dict(_row("pysph", scheme, n, e * f, w), particles=n)
            for scheme, f in (("tsph", 1.0), ("fixed_h", 1e-3))
            for n, e, w in ((32, 2e-6, 1.0), (64, 1e-7, 3.0))]
    peer.write_text(json.dumps({"pysph_version": "test", "machine": "m", "commands": ["c"],
                                "rows": rows, "failures": []}))
    path = run_report(str(tmp_path), quick=True, tiny=True, peer=True, peer_json=str(peer))
    assert path == tmp_path / "report.md" and path.exists()
    for name in ("results.json", "work_precision_sound_wave_1d.png",
                 "convergence_sound_wave_1d.png", "energy_vs_dt.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    res = json.loads((tmp_path / "results.json").read_text())
    assert res["runs"] and all(math.isfinite(v) for r in res["runs"] for v in _numbers(r))
    order = res["convergence_orders"][f"sound_wave_1d / {DEFAULT_SW1}"]
    assert order > 1.5
    text = path.read_text()
    assert "Against PySPH test" in text and "(tiny sweep)" in text
    mine = {r["n"]: r["norms"]["rho"] for r in res["runs"] if r.get("norms")}
    eq_n = {r["n"]: r["ratio"] for r in res["comparison"]["sound_wave_1d"]["equal_n"]}
    assert eq_n == pytest.approx({32: mine[32] / 2e-6, 64: mine[64] / 1e-7})
    assert "| PySPH fixed_h (control) | PySPH tsph |" in text
    assert (tmp_path / "peer_sound_wave_1d.png").stat().st_size > 0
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


def test_the_best_peer_at_a_wall_time_keeps_the_direction_of_its_bounds():
    assert RC.best_of([(1.0, "", "a"), (2.0, "≥", "b")]) == (1.0, "", "a")
    assert RC.best_of([(3.0, "", "a"), (2.0, "≥", "b")]) == (2.0, "≥", "b")
    # b's error is at most 4: it may be below a's 3, so the best is only known to be <= 3
    assert RC.best_of([(3.0, "", "a"), (4.0, "≤", "b")]) == (3.0, "≤", "a")


def test_the_cold_table_shows_our_empty_cache_run_beside_pysphs_cold_compiles():
    from lagrange2c.studies.report_cold import cold_row, cold_table

    mine = dict(_row("lagrange2c", "us", 32, 1e-6, 0.01), cold_run={
        "n": 32, "particles": 32, "steps": 110, "t_end": 1.0,
        "seconds": {"start_up": 0.5, "compile": 12.25, "integration": 0.01}})
    peers = [_row("pysph", p, 32, 1e-6, 1.0, cold=True) for p in ("a", "b", "c")]
    for p, c in zip(peers, (20.0, 30.0, 70.0), strict=True):
        p["seconds"]["compile"] = c
    peers.append(_row("pysph", "a", 64, 1e-7, 1.0))  # warm: not a cold compile
    lines = cold_table([mine], peers)
    row = next(x for x in lines if x.startswith("| sound_wave_1d"))
    assert row == "| sound_wave_1d | 32 | 0.50 | 12.25 | 0.01 | 12.8 | – | 30.0 (20.0–70.0, 3 runs) |"
    assert "12.25 (cold: empty cache)" in cold_row(mine)
    # a fresh process with a warm cache: its compile is what every n is charged end to end
    assert RC.compile_charges([mine])[("lagrange2c", "sound_wave_1d", "us")] == 0.0
    mine["warm_run"] = dict(mine["cold_run"], seconds=dict(mine["cold_run"]["seconds"], compile=0.75))
    assert RC.compile_charges([mine])[("lagrange2c", "sound_wave_1d", "us")] == 0.75
    assert "| 0.75 |" in next(x for x in cold_table([mine], peers) if x.startswith("| sound"))
    assert "0.75 (warm: fresh process, warm cache)" in cold_row(mine, "warm_run")
    assert cold_table([_row("lagrange2c", "us", 32, 1e-6, 0.01)], peers) == []  # no cold run


def test_a_cold_run_of_a_scene_that_does_not_exist_says_why_in_one_line():
    from lagrange2c.studies.report_cold import cold_run

    out = cold_run("no_such_scene", 8, 0.1)
    assert set(out) == {"failed"} and "no_such_scene" in out["failed"] and "\n" not in out["failed"]


@pytest.mark.slow
def test_a_cold_run_compiles_into_its_empty_cache_and_a_second_run_there_does_not(tmp_path):
    from lagrange2c.simulate.driver import run_scene
    from lagrange2c.simulate.scenes import get
    from lagrange2c.studies.report_cold import cold_run

    cold = cold_run("sound_wave_1d", 16, 0.1, cache=tmp_path)
    assert list(tmp_path.iterdir())  # the child compiled into the cache it was given
    warm = cold_run("sound_wave_1d", 16, 0.1, cache=tmp_path)  # the control: a warm cache
    here = run_scene(get("sound_wave_1d"), n=16, t_end=0.1, write_files=False, threads=1)
    assert cold["steps"] == warm["steps"] == here["steps"] and not cold["failed"]
    assert cold["seconds"]["compile"] > 3 * warm["seconds"]["compile"]
    assert cold["seconds"]["start_up"] > 0 and cold["seconds"]["integration"] > 0
    assert set(cold_run("sound_wave_1d", 16, 0.1)) == set(cold)  # (a temporary cache)


def test_wave_modes_give_back_the_amplitude_and_phase_lead_of_a_shifted_wave():
    from lagrange2c.simulate.scenes import get
    from lagrange2c.studies.report import wave_modes

    scene = get("sound_wave_1d")
    x = (np.arange(200) + 0.5) / 200
    k, A, t = 2 * np.pi, 1e-4, 0.3
    exact0 = {"x": x[:, None], "t": 0.0, "rho": 1 + A * np.sin(k * x)}
    # c_s = 1: the exact wave at t is sin(k (x - t)); this one leads by 0.05 rad, amplitude 0.97
    end = {"x": x[:, None], "t": t, "rho": 1 + 0.97 * A * np.sin(k * (x - t) + 0.05)}
    w = wave_modes(scene, [exact0, end])
    assert w["amplitude"] == pytest.approx(0.97, rel=1e-9) and w["phase"] == pytest.approx(0.05)
    assert w["rho_l1_t0"] < 1e-12 * A  # (the linear exact solution at t = 0 is this wave)
    lag = wave_modes(scene, [exact0, dict(end, rho=1 + A * np.sin(k * (x - t) - 0.02))])
    assert lag["phase"] == pytest.approx(-0.02) and lag["rho_l1_end"] > 0.01 * A


def test_equal_errors_within_one_percent_are_named_ties_not_losses():
    ours = [_row("lagrange2c", "us", n, e, 0.1) for n, e in ((8, 1.004e-3), (16, 2e-4), (32, 1e-4))]
    peers = [_row("pysph", "p", n, e, 1.0) for n, e in ((8, 1e-3), (16, 1e-4), (32, 1.2e-4))]
    text = RC.verdict("sound_wave_1d", RC.compare(ours, peers, ("rho",)))
    assert "lower at rho n=32 and higher at rho n=16, and the same within 1% at rho n=8" in text


def test_a_control_scheme_is_never_the_best_pysph_scheme_even_where_its_error_is_lowest():
    # fixed_h (our equations in PySPH) equals ours; tsph, a shipped scheme, has twice the error
    ours = [_row("lagrange2c", "us", n, 1e-3 / n, 0.1 * n) for n in (8, 16, 32)]
    control = [_row("pysph", "fixed_h", n, 1e-3 / n, 0.1 * n) for n in (8, 16, 32)]
    tsph = [_row("pysph", "tsph", n, 2e-3 / n, 0.1 * n) for n in (8, 16, 32)]
    cmp = RC.compare(ours, control + tsph, ("rho",), controls=("fixed_h",))
    for table in ("equal_n", "equal_wall", "equal_error"):
        assert cmp[table] and {r["scheme"] for r in cmp[table]} == {"tsph"}, table
    assert all(r["ratio"] == pytest.approx(0.5) for r in cmp["equal_n"])
    assert all(r["all"] == pytest.approx({"fixed_h": 1e-3 / r["n"], "tsph": 2e-3 / r["n"]})
               for r in cmp["equal_n"])  # the control is still shown beside it
    assert "lower at rho n=8, rho n=16, rho n=32" in RC.verdict("sound_wave_1d", cmp)
    # negative control: not marked as a control, fixed_h is the lowest and so the "best"
    plain = RC.compare(ours, control + tsph, ("rho",))
    assert {r["scheme"] for r in plain["equal_n"]} == {"fixed_h"}
    assert all(r["ratio"] == pytest.approx(1.0) for r in plain["equal_n"])


def test_where_only_a_control_ran_there_is_no_best_pysph_scheme_and_no_verdict():
    ours = [_row("lagrange2c", "us", n, 1e-3 / n, 0.1 * n) for n in (8, 16)]
    peers = [_row("pysph", "fixed_h", n, 1e-3 / n, 0.1 * n) for n in (8, 16)]
    peers.append(_row("pysph", "mpm", 16, 1e-3 / 8, 1.0))
    cmp = RC.compare(ours, peers, ("rho",), controls=("fixed_h",))
    at = {r["n"]: r for r in cmp["equal_n"]}
    assert at[8]["scheme"] is None and math.isnan(at[8]["ratio"]) and at[8]["all"] == {
        "fixed_h": pytest.approx(1e-3 / 8)}
    assert at[16]["scheme"] == "mpm" and at[16]["ratio"] == pytest.approx(0.5)
    assert RC._cell(cmp["equal_n"], "sound_wave_1d", "rho", 8) == "–"
    assert {r["n"] for r in cmp["equal_error"]} == {16}
    assert "lower at rho n=16 and higher nowhere" in RC.verdict("sound_wave_1d", cmp)


def test_the_sound_waves_compare_with_pysphs_shipped_schemes_and_mark_fixed_h_as_the_control():
    from lagrange2c.studies.peer import COMPARE

    # the gas schemes PySPH 1.0b2 ships (pysph.sph.scheme and pysph.sph.gas_dynamics)
    shipped = {"adke", "mpm", "gsph", "tsph", "psph", "magma2", "crksph"}
    for scene in ("sound_wave_1d", "sound_wave_2d"):
        c = COMPARE[scene]
        assert c.controls == ("fixed_h",)
        assert set(c.peer_schemes) - set(c.controls) <= shipped
        assert len(set(c.peer_schemes) - set(c.controls)) >= 3
    assert RC.scheme_label("sound_wave_2d", "fixed_h") == "fixed_h (control)"
    assert RC.scheme_label("sound_wave_2d", "tsph") == "tsph"
    assert all(not c.controls for s, c in COMPARE.items() if not s.startswith("sound_wave"))
