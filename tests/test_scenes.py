"""Built-in scenes: specs derive, initial states are what they claim (density
from the compiled model's own summation, pressure balancing gravity, the sound
wave eigenmode), exact() matches at t = 0, plots are written. No time stepping."""

import importlib

import numpy as np
import pytest
import sympy as sp

import lagrange2c
from lagrange2c.errors import SpecError
from lagrange2c.simulate import scenes

NAMES = list(scenes.SCENES)
# small resolutions keep the evaluations fast
SMALL = {"sound_wave_1d": 128, "sound_wave_2d": 32, "sound_wave_3d": 12, "sod": 100, "sod_classic": 100,
         "gresho": 24, "gresho_classic": 24, "sedov_2d": 16, "sedov_3d": 8, "sedov_3d_weighted": 8, "square": 16, "square_pressure_entropy": 16,
         "dam_break": 12,
         "hydrostatic": 16, "kelvin_helmholtz": 16}
_MODELS = {}


def model(scene):
    if scene.model not in _MODELS:
        _MODELS[scene.model] = lagrange2c.Model(scene.model.spec(source=scene.name))
    return _MODELS[scene.model]


def module(scene):
    return importlib.import_module(scene.initial.__module__)


def evaluate(scene, st):
    fields = {k: a for k, a in st.items() if k not in ("x", "v", "m", "h", "fixed", "alpha")}
    return model(scene).evaluate(st["x"], st["v"], st["m"], st["h"], fields=fields)


def snapshot(scene, n, with_model=False):
    st = scene.initial(n)
    snap = {"t": 0.0, **st}
    snap.setdefault("fixed", np.zeros(len(st["m"]), bool))
    if with_model:
        out = evaluate(scene, st)
        snap.update(rho=out["rho"], pressure=out.get("pressure", np.zeros(len(st["m"]))))
    else:
        mod = module(scene)
        # (sedov_3d_weighted has no runner's exact, as its rho is a weighted sum: its module's)
        reference = scene.exact or (lambda s: mod.exact(s, scene.dimension))
        ref = mod.intended(n) if hasattr(mod, "intended") else reference(snap)
        snap.update(rho=ref["rho"], pressure=ref.get("pressure", np.ones(len(st["m"]))))
    snap["u"] = np.zeros(len(st["m"]))
    return snap


def test_registry():
    assert set(NAMES) == {"sound_wave_1d", "sound_wave_2d", "sound_wave_3d", "sod", "sod_classic", "gresho",
                          "gresho_classic", "sedov_2d", "sedov_3d", "sedov_3d_weighted", "square", "square_pressure_entropy",
                          "dam_break", "hydrostatic",
                          "kelvin_helmholtz"}
    assert scenes.get("sod") is scenes.SCENES["sod"]
    with pytest.raises(SpecError, match="known: sound_wave_1d"):
        scenes.get("nope")


@pytest.mark.parametrize("name", NAMES)
def test_model_derives_and_initial_state(name):
    scene = scenes.get(name)
    m = model(scene)
    assert m.equations is not None and m.dimension == scene.dimension == m.spec.dimension
    st = scene.initial(SMALL[name])
    n, d = st["x"].shape
    assert d == scene.dimension and st["v"].shape == (n, d)
    for k in ("m", "h") + m.spec.fields:
        assert st[k].shape == (n,) and st[k].dtype == np.float64 and np.all(st[k] > 0), k
    for k, a in st.items():
        assert np.all(np.isfinite(a)), k
        assert a.dtype == (bool if k == "fixed" else np.float64), k
    # a scene with a switch may start alpha itself (else the runner starts it at alpha_max)
    start_alpha = {"alpha"} if "switch" in scene.dissipation else set()
    assert set(st) - {"x", "v", "m", "h", "fixed"} - start_alpha == set(m.spec.fields)


@pytest.mark.parametrize("name", ["sod", "gresho", "square", "hydrostatic", "dam_break"])
def test_summed_density_is_the_intended_one(name):
    scene = scenes.get(name)
    n = {"square": 32}.get(name, SMALL[name])
    st = scene.initial(n)
    out = evaluate(scene, st)
    want = module(scene).intended(n)["rho"]
    rel = np.abs(out["rho"] / want - 1)
    if "fixed" in st:  # free surfaces and the outer wall rows lack neighbours
        fluid = ~st["fixed"]
        assert np.median(rel[fluid]) < 1e-3, np.median(rel[fluid])  # O(h^2) curvature
        assert np.mean(rel[fluid] < 2e-3) > 0.6
        return
    # away from discontinuities: every neighbour within 3h has the same intended density
    x, box = st["x"], model(scene).spec.box
    sep = x[:, None, :] - x[None, :, :]
    if box is not None:  # minimum image
        size = np.array(box.size)
        sep -= np.where(box.periodic, size * np.round(sep / size), 0.0)
    near = np.sqrt((sep**2).sum(axis=2)) < 3 * np.maximum(out["h"][:, None], out["h"][None, :])
    far = ~(near & (want[None, :] != want[:, None])).any(axis=1)
    assert far.sum() > len(x) // 4
    assert np.max(rel[far]) < 2e-3, np.max(rel[far])


def test_kelvin_helmholtz_initial_state_is_smooth_and_at_uniform_pressure():
    # one lattice, masses following McNally's smoothed density, A from the summed
    # density: P = 2.5 to 1e-9 everywhere (the former two-lattice density step gave
    # 1.91-3.66 at the contact), summed density = the profile smoothed by the kernel
    from lagrange2c.simulate.scenes import kelvin_helmholtz as KH

    scene = scenes.get("kelvin_helmholtz")
    st = scene.initial(32)
    assert len(st["m"]) == 32 * 32
    out = evaluate(scene, st)
    assert np.allclose(out["pressure"], KH.P, rtol=1e-9, atol=0)
    assert np.allclose(out["h"], st["h"], rtol=1e-8)  # h starts converged
    y = st["x"][:, 1]
    want = KH.intended(32)["rho"]
    rel = np.abs(out["rho"] / want - 1)
    far = np.minimum(np.abs(y - 0.25), np.abs(y - 0.75)) > 0.1
    assert rel[far].max() < 5e-3 and rel.max() < 0.07, (rel[far].max(), rel.max())
    assert np.allclose(st["m"] / st["m"].max(), want / want.max())  # masses follow the profile
    assert np.allclose(st["v"][:, 0], KH.profile(y)[1])


@pytest.mark.parametrize("name", ["sedov_2d", "sedov_3d"])
def test_sedov_energy_and_density(name):
    scene = scenes.get(name)
    st = scene.initial(SMALL[name])
    out = evaluate(scene, st)
    mod = module(scene)
    if mod.LATTICE[scene.dimension] == "glass":  # uniform to the relaxation's tolerance
        assert np.mean(out["rho"]) == pytest.approx(1.0, rel=1e-3)
        assert np.std(out["rho"]) < 1e-2 and np.ptp(out["rho"]) < 0.06
    else:
        assert np.allclose(out["rho"], 1.0, rtol=1e-10)
    gamma = 5 / 3
    u = st["A"] * 1.0 ** (gamma - 1) / (gamma - 1)
    assert np.sum(st["m"] * u) == pytest.approx(1.0, rel=1e-3)  # E = 1 (+ ambient 1e-6)
    one = mod.initial(SMALL[name], scene.dimension, deposit="particle")
    assert np.sum(one["A"] > 1e-5) == 1
    sq = mod.initial(SMALL[name], scene.dimension, lattice="square")
    assert np.allclose(evaluate(scene, sq)["rho"], 1.0, rtol=1e-10)


def test_glass_is_uniform_and_not_a_lattice():
    from lagrange2c.simulate.scenes import _util as U

    x, h, rho = U.glass(16, 2, "wendland_c4", 1.5, lower=[-0.5, -0.5])
    assert x.shape == (256, 2) and np.all((x >= -0.5) & (x < 0.5))
    assert np.std(rho) / np.mean(rho) < 1e-2  # jittered start: ~0.1
    # not the lattice it was jittered from: offsets from the cell centres are spread out
    off = np.mod(x + 0.5, 1 / 16) * 16 - 0.5
    assert np.std(off) > 0.15
    x2, _, _ = U.glass(16, 2, "wendland_c4", 1.5, lower=[-0.5, -0.5])
    assert np.array_equal(x, x2)  # seeded: the same glass every time
    # a tiled glass (2 x 2 copies of the 16^2 one): the model's summed density and h
    # on it are the tile's, particle by particle
    xt, ht, rhot = U.glass(32, 2, "wendland_c4", 1.5, lower=[-0.5, -0.5], tile=16)
    assert xt.shape == (1024, 2) and np.all((xt >= -0.5) & (xt < 0.5))
    sd = scenes.get("sedov_2d")
    out = model(sd).evaluate(xt, np.zeros_like(xt), np.full(1024, 1 / 32**2), ht,
                             fields={"A": np.ones(1024)})
    assert np.allclose(out["rho"], rhot, rtol=1e-10) and np.allclose(out["h"], ht, rtol=1e-10)
    assert np.allclose(np.sort(rhot), np.sort(np.tile(rho, 4)))
    with pytest.raises(ValueError, match="does not divide"):
        U.glass(30, 2, "wendland_c4", 1.5, tile=16)


@pytest.mark.parametrize("name", ["sound_wave_1d", "sound_wave_2d", "sound_wave_3d"])
def test_sound_wave_eigenmode(name):
    scene = scenes.get(name)
    st = scene.initial(SMALL[name])
    out = evaluate(scene, st)
    ex = scene.exact({"t": 0.0, **st})
    amp = 1e-4
    # lattice bias removed by the masses: mean density 1 to 1e-7
    assert abs(np.mean(out["rho"]) - 1) < 1e-7
    # the perturbation is the eigenmode (kernel smoothing lowers it by (kh)^2 terms)
    tol = {1: 1e-3, 2: 0.05, 3: 0.1}[scene.dimension]
    assert np.max(np.abs(out["rho"] - ex["rho"])) < tol * amp
    assert np.allclose(st["v"][:, 0], ex["vx"], atol=1e-3 * amp)
    # a travelling wave: v = c drho/rho0 with c = 1
    assert np.allclose(st["v"][:, 0], ex["rho"] - 1, atol=1e-3 * amp)


def test_hydrostatic_pressure_balances_gravity():
    scene = scenes.get("hydrostatic")
    st = scene.initial(16)
    out = evaluate(scene, st)
    a = out["a"][~st["fixed"]]
    assert np.max(np.abs(a)) < 0.01  # g = 1


def test_dam_break_interior_balances_gravity():
    from lagrange2c.simulate.scenes import dam_break as D

    n = SMALL["dam_break"]
    st = D.initial(n)
    out = evaluate(scenes.get("dam_break"), st)
    x, a = st["x"][~st["fixed"]], out["a"][~st["fixed"]]
    dx = 1.0 / n
    deep = (x[:, 1] < D.H - 4 * dx) & (x[:, 0] < D.WIDTH - 4 * dx)
    assert np.median(np.abs(a[deep, 1])) < 0.01 * D.G
    assert np.percentile(np.linalg.norm(a[deep], axis=1), 90) < 0.05 * D.G


def test_tait_energy_gives_tait_pressure():
    from lagrange2c.simulate.scenes import dam_break as D

    rho, B, rho0, gam = sp.symbols("rho B rho0 gam", positive=True)
    u = sp.parse_expr(D.U_TAIT.replace("**", "^"), transformations="all",
                      local_dict={"rho": rho, "B": B, "rho0": rho0, "gam": gam})
    assert sp.simplify(rho**2 * sp.diff(u, rho) - B * ((rho / rho0) ** gam - 1)) == 0
    assert sp.simplify(u.subs(rho, rho0)) == 0
    # the compiled model agrees (clamped branch included)
    st = D.initial(12)
    out = evaluate(scenes.get("dam_break"), st)
    assert np.allclose(out["pressure"], np.maximum(D.pressure(out["rho"]), 0.0), atol=1e-9)
    wet = ~st["fixed"] & (st["x"][:, 1] < 1.0) & (st["x"][:, 0] < 0.5)
    assert np.all(out["pressure"][wet] > 0)
    # hydrostatic profile: dP/dy = -rho g
    y = np.linspace(0, 2, 201)
    P = D.pressure(D.density(y))
    assert np.allclose(np.gradient(P, y), -D.density(y) * D.G, rtol=1e-4)


@pytest.mark.parametrize("name", [n for n in NAMES if scenes.SCENES[n].exact is not None])
def test_exact_at_t0(name):
    scene = scenes.get(name)
    n = SMALL[name]
    st = scene.initial(n)
    ex = scene.exact({"t": 0.0, **st})
    mod = module(scene)
    if hasattr(mod, "intended"):
        want = mod.intended(n)
        for k in set(ex) & set(want):
            assert np.allclose(ex[k], want[k]), k
    if "vx" in ex:
        assert np.allclose(ex["vx"], st["v"][:, 0], atol=1e-12)
    if "vy" in ex:
        assert np.allclose(ex["vy"], st["v"][:, 1], atol=1e-12)
    if "speed" in ex:
        assert np.allclose(ex["speed"], np.sqrt((st["v"] ** 2).sum(axis=1)), atol=1e-12)


def test_sod_exact_both_interfaces_and_window():
    from lagrange2c.simulate.scenes import sod

    x = np.linspace(-0.999, 0.999, 2001)
    s = sod.solution(x, 0.2)
    mirror = sod.solution((2.0 - x) % 2.0 - 1.0, 0.2)  # the periodic problem is symmetric about x = 0.5
    assert np.allclose(s["rho"], mirror["rho"]) and np.allclose(s["u"], -mirror["u"])
    calm = (np.abs(x + 0.5) < 0.25) | (np.abs(x - 0.5) < 0.14)  # no wave has arrived
    assert np.allclose(s["rho"][calm], np.where(x < 0, 1.0, 0.125)[calm])
    snap = {"t": 0.2, "x": x[:, None], "v": s["u"][:, None], "rho": s["rho"], "pressure": s["p"]}
    d = sod.diagnostics([snap])
    assert all(v == 0 for v in d.values())


def test_diagnostics_run():
    kh = scenes.get("kelvin_helmholtz")
    snap = snapshot(kh, 16)
    d = kh.diagnostics([snap, snap])
    assert d["mode_amplitude"][0] == pytest.approx(0.01, rel=0.15)  # the seeded vy = 0.01 sin
    t = np.linspace(0, 2, 21)  # transient dip, exponential growth at rate 3, saturation
    amp = np.minimum(np.maximum(0.01 * np.exp(-t), 0.004 * np.exp(3 * (t - 0.5))), 0.1)
    from lagrange2c.simulate.scenes import kelvin_helmholtz as KH
    assert KH.growth_rate(t, amp) == pytest.approx(3.0, rel=1e-9)
    assert KH.growth_rate(t, np.full_like(t, 0.01)) == pytest.approx(0.0, abs=1e-12)
    assert KH.fitted_rate(t, amp, (0.7, 1.5)) == pytest.approx(3.0, rel=1e-9)  # pure growth
    assert np.isnan(KH.fitted_rate(t[:5], amp[:5]))
    lin = KH.linear_amplitude(t)
    assert KH.amplitude_ratio(t, 0.5 * lin, lin) == pytest.approx(0.5)
    assert d["mode_amplitude_linear"] == pytest.approx([0.01, 0.01])  # both snapshots at t = 0
    sq = scenes.get("square")
    s0 = snapshot(sq, 16)
    d = sq.diagnostics([s0])
    assert d["pressure_scatter"] == pytest.approx(0.0, abs=1e-12)
    assert d["misplaced"] == d["corner_shift"] == d["displacement"] == 0.0
    # round the corners: dense particles beyond a radius 0.05 from each corner's
    # inner point move onto it (inwards) -> all three measures grow
    s1 = {**s0, "x": s0["x"].copy()}
    dense = s0["A"] < 1.0
    for cx in (0.3, 0.7):
        for cy in (0.3, 0.7):
            rel = s1["x"] - [cx, cy]
            out = dense & (np.abs(rel) > 0).all(axis=1) & (np.sign(rel[:, 0]) == np.sign(cx - 0.5)) \
                & (np.sign(rel[:, 1]) == np.sign(cy - 0.5))
            r = np.hypot(rel[:, 0], rel[:, 1])
            far = out & (r > 0.03)
            s1["x"][far] = [cx, cy] + rel[far] * (0.03 / r[far])[:, None]
    d = sq.diagnostics([s0, s1])
    assert d["corner_shift"] > 0.5 and d["displacement"] > 0 and d["misplaced"] == 0
    s1["x"][dense] += [0.05, 0]  # the square slides: dense particles outside it
    assert sq.diagnostics([s0, s1])["misplaced"] > 0.1
    # dense and light are told apart by the initial A: heating (conductivity) the
    # square's particles to the outer entropy does not misplace them
    s2 = {**s0, "A": np.where(dense, s0["A"].max(), s0["A"])}
    d = sq.diagnostics([s0, s2])
    assert d["misplaced"] == 0 and d["entropy_change"] > 1
    db = scenes.get("dam_break")
    d = db.diagnostics([snapshot(db, 8)])
    assert d["front"][0] == pytest.approx(1.0, abs=0.1) and d["front_ritter"][0] == 1.0
    sd = scenes.get("sedov_2d")
    snap = snapshot(sd, 32)
    snap["t"] = 0.1
    snap["rho"] = sd.exact(snap)["rho"]
    d = sd.diagnostics([snap])
    assert d["shock_radius"] == pytest.approx(d["shock_radius_exact"], rel=0.1)


@pytest.mark.parametrize("name", NAMES)
def test_plot_writes_png(name, tmp_path):
    scene = scenes.get(name)
    n = {"sedov_3d": 8, "sedov_3d_weighted": 8, "sound_wave_3d": 8}.get(name, SMALL[name])
    path = tmp_path / f"{name}.png"
    scene.plot(snapshot(scene, n), str(path))
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 1000
