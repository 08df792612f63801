"""Snapshots open unchanged in the field's readers (h5py, swiftsimio, yt) with the
values that were written, for every built-in scene; restarts and user initial
conditions.  Each scene runs two steps at the smallest size it builds (one run per
scene, shared by every reader's test) and its last snapshot goes through the run's
writer; one short Sod run covers restarts."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lagrange2c.simulate.driver import load_scene_file, run_scene
from lagrange2c.simulate.scene_inputs import dissipation_from
from lagrange2c.simulate.scenes import SCENES, get
from lagrange2c.simulate.snapshot_layout import layout_of
from lagrange2c.simulate.snapshots import read_snapshot, write_snapshot

pytestmark = pytest.mark.xdist_group("test_snapshot_readers")  # one worker builds the scenes' runs once

h5py = pytest.importorskip("h5py")
SMALL = {1: 32, 2: 12, 3: 8}  # particles per axis: the smallest every scene builds


def two_steps(name):
    """The scene's state after two fixed steps of 1e-4 of its t_end (a run's fields:
    rho, pressure, a, the switch's alpha... beside the initial ones)."""
    dt = 1e-4 * SCENES[name].t_end
    scene = dataclasses.replace(get(name), t_end=2 * dt, n_outputs=1)
    run = run_scene(scene, n=SMALL[scene.dimension], dt_fixed=dt, write_files=False, threads=1)
    assert run["steps"] == 2 and "failed" not in run, run
    return run["_snapshots"][-1]


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """{scene: (path, state written, layout)}: each scene's snapshot after two steps."""
    root = tmp_path_factory.mktemp("snapshots")
    out = {}
    for name, scene in SCENES.items():
        state = two_steps(name)
        layout = layout_of(scene.model_spec(), dissipation_from(scene.dissipation))
        out[name] = write_snapshot(root / f"{name}.hdf5", state, layout), state, layout
    return out


def padded(a):
    a = np.asarray(a, dtype=float)
    return np.hstack([a, np.zeros((len(a), 3 - a.shape[1]))])


def in_file(state, layout):
    """What Coordinates should hold: x with the box's lower corner at 0, 3 columns."""
    lower, _ = layout.box(np.asarray(state["x"]))
    return padded(state["x"] - lower)


@pytest.mark.parametrize("name", SCENES)
def test_h5py_sees_the_swift_header_and_plural_datasets(written, name):
    path, state, _ = written[name]
    d = SCENES[name].dimension
    with h5py.File(path) as f:
        header = f["Header"].attrs
        assert isinstance(header["Code"], bytes)  # fixed length, as SWIFT writes it
        for key in ("Time", "Dimension", "NumFilesPerSnapshot"):
            assert np.shape(header[key]) == (1,)
        assert header["Dimension"][0] == d and len(header["MassTable"]) == 6
        assert f["PartType0/Coordinates"].shape == (len(state["m"]), 3)
        x = f["PartType0/Coordinates"][()]
        assert (x >= 0).all() and (x < header["BoxSize"]).all()
        np.testing.assert_allclose(x[:, :d] - header["Shift"][:d], state["x"], atol=1e-15)
        for ds in f["PartType0"].values():
            assert "U_L exponent" in ds.attrs and "Conversion factor to CGS (not including "\
                "cosmological corrections)" in ds.attrs
        hydro = f["HydroScheme"].attrs
        assert hydro["Kernel function"] and hydro["Kernel gamma"][0] in (2.0, 3.0)
        assert b"code units" in f["Code"].attrs["Units"]
    assert "FixedParticles" in h5py.File(path)["PartType0"] or "fixed" not in state


@pytest.mark.parametrize("name", SCENES)
def test_read_snapshot_gives_back_what_was_written(written, name):
    path, state, _ = written[name]
    back = read_snapshot(path)
    per_run = {"total_energy", "total_momentum"}  # totals: in summary.json, not per particle
    assert set(back) == set(state) - per_run and {"rho", "a", "t", "steps"} <= set(back)
    assert back["t"] > 0 and back["steps"] == 2
    for key, value in state.items():
        if key not in per_run:
            np.testing.assert_allclose(back[key], value, rtol=0,
                                       atol=1e-15 if key == "x" else 0, err_msg=key)


@pytest.mark.parametrize("name", SCENES)
def test_swiftsimio_loads_every_scene_with_the_values_written(written, name):
    swiftsimio = pytest.importorskip("swiftsimio")
    import unyt

    path, state, layout = written[name]
    data = swiftsimio.load(str(path))
    assert data.metadata.dimension == SCENES[name].dimension
    assert float(data.metadata.time.value) == state["t"] > 0
    gas = data.gas
    np.testing.assert_array_equal(gas.coordinates.value, in_file(state, layout))
    np.testing.assert_array_equal(gas.velocities.value, padded(state["v"]))
    np.testing.assert_array_equal(gas.masses.value, state["m"])
    np.testing.assert_array_equal(gas.smoothing_lengths.value, state["h"])
    assert gas.masses.units == unyt.g and gas.velocities.units == unyt.cm / unyt.s
    np.testing.assert_array_equal(gas.densities.value, state["rho"])
    np.testing.assert_array_equal(gas.accelerations.value, padded(state["a"]))
    for key, attr in (("A", "entropies"), ("alpha", "viscosity_parameters"),
                      ("fixed", "fixed_particles"), ("pressure", "pressures"),
                      ("u", "internal_energies")):
        if key in state:
            np.testing.assert_array_equal(getattr(gas, attr).value, state[key])


def _yt_numpy24_shim(monkeypatch):
    """yt 4.4's SWIFT reader calls int()/float() on length-1 array attributes (SWIFT's
    own Time, Dimension, Units: numpy >= 2.4 refuses) and hands 1D/2D datasets a
    periodicity of 1 or 2 entries where its index needs 3: both patched here the way
    yt's GADGET reader already reduces 1-element arrays, leaving the files as written."""
    from yt.frontends.swift.data_structures import SwiftDataset

    get_info, parse = SwiftDataset._get_info_attributes, SwiftDataset._parse_parameter_file

    def info(self, group):
        return {k: v.item() if isinstance(v, np.ndarray) and v.size == 1 else v
                for k, v in get_info(self, group).items()}

    def parameters(self):
        parse(self)
        self._periodicity = tuple(self._periodicity) + (False,) * (3 - len(self._periodicity))
    monkeypatch.setattr(SwiftDataset, "_get_info_attributes", info)
    monkeypatch.setattr(SwiftDataset, "_parse_parameter_file", parameters)


def _yt_values(path):
    import yt

    ds = yt.load(str(path))
    ad = ds.all_data()
    order = np.argsort(ad["PartType0", "ParticleIDs"].d)
    got = {key: ad["PartType0", field].to(unit).d[order] for key, field, unit in (
        ("x", "Coordinates", "code_length"), ("v", "Velocities", "code_velocity"),
        ("m", "Mass", "code_mass"), ("h", "SmoothingLengths", "code_length"))}
    if ("PartType0", "Densities") in ds.field_list:  # (code units: every conversion is 1)
        got["rho"] = ad["PartType0", "Densities"].d[order]
    return ds, got


@pytest.mark.parametrize("name", SCENES)
def test_yt_loads_every_scene_with_the_values_written(written, name, monkeypatch):
    pytest.importorskip("yt")
    _yt_numpy24_shim(monkeypatch)
    path, state, layout = written[name]
    ds, got = _yt_values(path)
    assert type(ds).__name__ == "SwiftDataset" and ds.dimensionality == SCENES[name].dimension
    with h5py.File(path) as f:
        np.testing.assert_array_equal(ds.domain_right_edge.d, f["Header"].attrs["BoxSize"])
    np.testing.assert_array_equal(got["x"], in_file(state, layout))
    np.testing.assert_array_equal(got["v"], padded(state["v"]))
    np.testing.assert_array_equal(got["m"], state["m"])
    np.testing.assert_array_equal(got["h"], state["h"])
    np.testing.assert_array_equal(got["rho"], state["rho"])
    assert float(ds.current_time.to("code_time")) == state["t"] > 0


def test_yt_without_the_shim_fails_only_by_its_own_known_bugs(written):
    """Unpatched yt: either it opens the file (a fixed yt, or numpy < 2.4 for 3D), or
    it stops at exactly the bugs the shim stands in for; anything else is ours."""
    pytest.importorskip("yt")
    path, state, layout = written["sound_wave_3d"]
    try:
        _, got = _yt_values(path)
    except TypeError as exc:
        assert "0-dimensional arrays" in str(exc)
        pytest.xfail("yt 4.4 + numpy >= 2.4: int()/float() of SWIFT's length-1 attributes")
    np.testing.assert_array_equal(got["x"], in_file(state, layout))


@pytest.fixture(scope="module")
def sod_run(tmp_path_factory):
    """Sod to t = 0.02 in two outputs, and the scene file that made it."""
    root = tmp_path_factory.mktemp("sod")
    (root / "a.toml").write_text('[scene]\nbase = "sod"\nt_end = 0.02\nn_outputs = 2\n'
                                 'particles = 40\n')
    scene, n = load_scene_file(root / "a.toml")
    return root, run_scene(scene, n=n, out=root / "a", h_tolerance=1e-14)


def test_a_run_snapshot_holds_the_fields_a_run_computes(sod_run):
    swiftsimio = pytest.importorskip("swiftsimio")
    root, summary = sod_run
    final = summary["_snapshots"][-1]
    gas = swiftsimio.load(str(root / "a/snapshot_0002.hdf5")).gas
    for key, attr in (("rho", "densities"), ("pressure", "pressures"),
                      ("u", "internal_energies"), ("A", "entropies")):
        np.testing.assert_array_equal(getattr(gas, attr).value, final[key])
    assert str(gas.densities.units) == "g/cm"  # mass per length in 1D


def _compare(a, b, atol):
    for key in ("x", "v", "h", "A", "rho", "pressure"):
        np.testing.assert_allclose(a[key], b[key], rtol=0, atol=atol, err_msg=key)


def test_a_restart_from_a_snapshot_matches_the_uninterrupted_run_to_round_off(sod_run):
    root, whole = sod_run
    (root / "b.toml").write_text((root / "a.toml").read_text().replace(
        "particles = 40", 'snapshot = "a/snapshot_0001.hdf5"'))
    scene, _ = load_scene_file(root / "b.toml")
    rest = run_scene(scene, out=root / "b", h_tolerance=1e-14)
    assert rest["steps"] == whole["steps"] and rest["t_end"] == whole["t_end"]
    assert sorted(p.name for p in (root / "b").glob("*.hdf5")) == ["snapshot_0001.hdf5",
                                                                   "snapshot_0002.hdf5"]
    _compare(rest["_snapshots"][-1], whole["_snapshots"][-1], atol=1e-13)


def test_a_restart_keeps_the_walls_and_the_switch_alpha(tmp_path):
    """Dam break's wall mask and gresho_classic's per-particle alpha (its switch) come back
    from a snapshot."""
    for name, key in (("dam_break", "fixed"), ("gresho_classic", "alpha")):
        scene = dataclasses.replace(get(name), t_end=1e-3, n_outputs=1)
        first = run_scene(scene, n=SMALL[2] if name == "gresho_classic" else 8, out=tmp_path / name)
        snap = read_snapshot(tmp_path / name / "snapshot_0001.hdf5")
        np.testing.assert_array_equal(snap[key], first["_snapshots"][-1][key])
        assert snap["steps"] == first["steps"]


def test_a_run_starts_from_a_users_npz_initial_conditions(tmp_path):
    """The docs' worked example: Sod from arrays a user wrote with numpy.savez."""
    n = 64  # dense side [-1, 0): spacing ratio 8, equal masses (docs/initial_conditions.md)
    dx = 1.0 / n
    x = np.concatenate([-1 + (np.arange(n) + 0.5) * dx, (np.arange(n // 8) + 0.5) * 8 * dx])
    m = np.full(len(x), 1.0 * dx)  # m = rho dx on the dense side
    h = 1.2 * m / np.where(x < 0, 1.0, 0.125)  # h = eta m / rho in 1D
    A = np.where(x < 0, 1.0 / 1.0**1.4, 0.1 / 0.125**1.4)  # P / rho^gamma
    np.savez(tmp_path / "ic.npz", x=x[:, None], v=np.zeros((len(x), 1)), m=m, h=h, A=A)
    (tmp_path / "s.toml").write_text('[scene]\nbase = "sod_classic"\nsnapshot = "ic.npz"\n'
                                     't_end = 0.01\nn_outputs = 1\n')
    scene, _ = load_scene_file(tmp_path / "s.toml")
    summary = run_scene(scene, out=tmp_path / "out")
    start = summary["_snapshots"][0]
    assert summary["n"] == len(x) and start["t"] == 0.0
    dense = (x < -0.6) & (x > -0.9)  # away from both interfaces: rho as intended
    np.testing.assert_allclose(start["rho"][dense], 1.0, rtol=2e-3)


def _old_layout(path, snap):
    """A snapshot as this project wrote them before the SWIFT layout: scalar Time,
    singular names, d-column vectors, no shift, no clock, drho_dt among the fields."""
    with h5py.File(path, "w") as f:
        f.create_group("Header").attrs.update({"Time": snap["t"], "Dimension": 1,
                                               "BoxSize": [2.0], "Code": "lagrange2c"})
        names = {"x": "Coordinates", "v": "Velocities", "m": "Masses", "rho": "Density",
                 "h": "SmoothingLength", "u": "InternalEnergy", "pressure": "Pressure",
                 "A": "A", "drho_dt": "drho_dt"}
        for key, name in names.items():
            f.create_dataset(f"PartType0/{name}", data=snap[key])


def test_a_snapshot_in_the_older_layout_still_starts_a_run(sod_run, tmp_path):
    root, whole = sod_run
    middle = whole["_snapshots"][1]
    _old_layout(tmp_path / "old.hdf5", middle)
    (tmp_path / "s.toml").write_text('[scene]\nbase = "sod"\nsnapshot = "old.hdf5"\n'
                                     't_end = 0.02\nn_outputs = 2\n')
    scene, _ = load_scene_file(tmp_path / "s.toml")
    rest = run_scene(scene, out=tmp_path / "out")
    np.testing.assert_array_equal(rest["_snapshots"][0]["x"], middle["x"])
    assert rest["t_end"] == 0.02 and rest["_snapshots"][0]["t"] == middle["t"]


def test_a_snapshot_at_or_after_t_end_is_refused_with_the_times(sod_run):
    from lagrange2c.errors import SpecError

    root, _ = sod_run
    (root / "late.toml").write_text('[scene]\nbase = "sod"\nt_end = 0.01\n'
                                    'snapshot = "a/snapshot_0002.hdf5"\n')
    scene, _ = load_scene_file(root / "late.toml")
    with pytest.raises(SpecError, match=r"at t = 0.02, not in \[0, t_end = 0.01\)"):
        run_scene(scene, write_files=False)


@pytest.mark.parametrize("arrays, match", [
    ({"x": np.zeros((4, 1)), "v": np.zeros((4, 1)), "m": np.ones(4)}, "missing array.*h"),
    ({"x": np.zeros((4, 1)), "v": np.zeros((4, 1)), "m": np.ones(4), "h": np.ones(3)},
     "h do not have one row per particle"),
])
def test_an_npz_that_is_not_initial_conditions_is_refused_by_name(tmp_path, arrays, match):
    from lagrange2c.errors import SpecError

    np.savez(tmp_path / "ic.npz", **arrays)
    (tmp_path / "s.toml").write_text('[scene]\nbase = "sod"\nsnapshot = "ic.npz"\n')
    with pytest.raises(SpecError, match=match):
        load_scene_file(tmp_path / "s.toml")
