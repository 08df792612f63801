"""The limited midpoint reconstruction of a pair's velocity difference (``[dissipation.
viscosity] reconstruction``, derive.dissipation.limited_midpoint_difference), evaluated
from its SymPy expression at chosen numbers and checked against the same reconstruction
done by hand: van Leer's (``limited_linear``, Rosswog 2020) and minmod's
(``limited_minmod``) slopes, their zero at an extremum, the clip to the plain
difference, and a linear flow, which both reconstruct to no difference at all."""

import numpy as np
import pytest

import lagrange2c
from lagrange2c.derive.dissipation import limited_midpoint_difference, limited_slope
from lagrange2c.front.builder import SpecBuilder
from lagrange2c.ir.pairs import RINV, particle, separation

LIMITERS = ("limited_linear", "limited_minmod")
SPEC = SpecBuilder("recon_pair_2d", 2, "rho*v2/2 - rho*u", {"u": "A*rho**(gamma - 1)/(gamma - 1)"},
                   {"gamma": 5 / 3}, "wendland_c4", smoothing="adaptive", eta=1.2,
                   fields=["A"]).spec(source="<recon pair>")


def reconstructed(limiter, sep, v_i, v_j, grad_i, grad_j):
    """w* of the derived expression at these numbers: the pair's approach speed
    w = (v_i - v_j) . r_ij / r reconstructed to the midpoint (grad[c][b] = dv_c/dx_b)."""
    axes = "xy"
    r = float(np.hypot(*sep))
    w = sum(separation(a) * (particle("v" + a, "i") - particle("v" + a, "j")) for a in axes) * RINV
    expr = limited_midpoint_difference(SPEC, "v", w, limiter)
    values = {RINV: 1 / r}
    for k, a in enumerate(axes):
        values[separation(a)] = sep[k]
        values[particle("v" + a, "i")], values[particle("v" + a, "j")] = v_i[k], v_j[k]
        for m, b in enumerate(axes):
            values[particle(f"grad_v{a}_{b}", "i")] = grad_i[k][m]
            values[particle(f"grad_v{a}_{b}", "j")] = grad_j[k][m]
    return float(expr.xreplace(values))


def by_hand(limiter, sep, v_i, v_j, grad_i, grad_j):
    """The same reconstruction written out with NumPy: slopes s = r_hat . G r_ij,
    v_i* - v_j* = v_ij - slope (each side moved half-way to the midpoint), then clipped."""
    sep, unit = np.asarray(sep), np.asarray(sep) / np.hypot(*sep)
    s_i, s_j = unit @ np.asarray(grad_i) @ sep, unit @ np.asarray(grad_j) @ sep
    w = unit @ (np.asarray(v_i) - np.asarray(v_j))
    if s_i * s_j <= 0:
        slope = 0.0
    elif limiter == "limited_linear":
        slope = 2 * s_i * s_j / (s_i + s_j)
    else:
        slope = np.sign(s_i) * min(abs(s_i), abs(s_j))
    return float(np.clip(w - slope, min(w, 0), max(w, 0)))


SEP = (0.03, -0.02)
V_I, V_J = (-0.4, 0.3), (0.5, 0.1)  # approaching: w = -0.959...


@pytest.mark.parametrize("limiter", LIMITERS)
def test_the_reconstructed_pair_velocity_is_the_hand_computed_one(limiter):
    grad_i, grad_j = [[-9.0, 2.0], [1.0, -6.0]], [[-4.0, -1.0], [3.0, -2.5]]  # slopes agree
    got = reconstructed(limiter, SEP, V_I, V_J, grad_i, grad_j)
    want = by_hand(limiter, SEP, V_I, V_J, grad_i, grad_j)
    w = np.dot(np.subtract(V_I, V_J), SEP) / np.hypot(*SEP)
    assert abs(got - want) < 1e-12
    assert w < want < 0  # reconstructed: weaker than the plain approach speed, not reversed


def test_van_leer_and_minmod_take_the_harmonic_mean_and_the_smaller_slope():
    assert float(limited_slope(2.0, 6.0, "limited_linear")) == pytest.approx(3.0)  # 2*2*6/8
    assert float(limited_slope(2.0, 6.0, "limited_minmod")) == 2.0
    assert float(limited_slope(-2.0, -6.0, "limited_minmod")) == -2.0
    assert float(limited_slope(4.0, 4.0, "limited_linear")) == pytest.approx(4.0)


@pytest.mark.parametrize("limiter", LIMITERS)
def test_the_limiter_is_zero_at_an_extremum(limiter):
    assert float(limited_slope(3.0, -1.0, limiter)) == 0
    assert float(limited_slope(0.0, 5.0, limiter)) == 0
    # so a pair across a velocity extremum keeps its plain difference (full dissipation)
    grad_i, grad_j = [[-9.0, 2.0], [1.0, -6.0]], [[9.0, -2.0], [-1.0, 6.0]]  # slopes opposite
    w = np.dot(np.subtract(V_I, V_J), SEP) / np.hypot(*SEP)
    assert reconstructed(limiter, SEP, V_I, V_J, grad_i, grad_j) == pytest.approx(w, rel=1e-14)


@pytest.mark.parametrize("limiter", LIMITERS)
def test_a_linear_flow_reconstructs_to_no_difference_and_a_bent_one_does_not(limiter):
    grad = np.array([[-3.0, 1.0], [0.5, -2.0]])  # v = grad . x: v_i - v_j = grad . r_ij
    v_j = np.array([0.2, -0.1])
    v_i = v_j + grad @ np.asarray(SEP)
    assert abs(reconstructed(limiter, SEP, v_i, v_j, grad, grad)) < 1e-15
    # negative control: the same pair with a third of the gradient at j (a bent flow) keeps
    # part of its difference: van Leer w - w/2, minmod w - w/3
    bent = reconstructed(limiter, SEP, v_i, v_j, grad, grad / 3)
    w = np.dot(v_i - v_j, SEP) / np.hypot(*SEP)
    assert bent == pytest.approx(w / 2 if limiter == "limited_linear" else 2 * w / 3, rel=1e-12)


def test_the_clip_keeps_the_reconstruction_between_zero_and_the_plain_difference():
    # slopes that agree but exceed the jump: the unclipped w* would change sign (anti-diffusion)
    grad = [[-90.0, 0.0], [0.0, -90.0]]
    for limiter in LIMITERS:
        assert reconstructed(limiter, SEP, V_I, V_J, grad, grad) == 0.0


@pytest.mark.slow  # a cold 1D compile, 4-8 s on a loaded machine
def test_minmod_is_a_viscosity_the_derivation_compiles_and_that_conserves_momentum():
    """One 1D compile: the minmod variant's pair forces, on a rough flow, sum to zero
    and its heating balances their work (total energy conserved at the rate level)."""
    from lagrange2c.simulate.driver import with_integrator

    gas = SpecBuilder("recon_minmod_1d", 1, "rho*v2/2 - rho*u",
                      {"u": "A*rho**(gamma - 1)/(gamma - 1)"}, {"gamma": 5 / 3}, "wendland_c4",
                      smoothing="adaptive", eta=1.2, fields=["A"])
    mdl = with_integrator(lagrange2c.Model(gas.spec(source="<minmod 1d>")),
                          {"viscosity": {"alpha": 1.0, "beta": 2.0, "reconstruction": "limited_minmod"}})
    rng = np.random.default_rng(3)
    n = 40
    x = ((np.arange(n) + 0.5) / n + rng.uniform(-0.2, 0.2, n) / n)[:, None]
    v = np.sin(5 * x) + 0.3 * rng.normal(size=x.shape)
    m, h, A = np.full(n, 1.0 / n), np.full(n, 1.2 / n), np.ones(n)
    out = mdl.evaluate(x, v, m, h, fields={"A": A}, threads=1)
    force = m[:, None] * out["a"]
    assert np.abs(force.sum(axis=0)).max() < 1e-12 * np.abs(force).sum()
    power = m * ((v * out["a"]).sum(axis=1) + out["du_dt"])
    assert abs(power.sum()) < 1e-12 * np.abs(power).sum()


@pytest.mark.slow  # two Sedov runs and a compile, ~10 s
def test_sedov_2d_with_the_minmod_viscosity_converges_towards_the_similarity_solution():
    """The report's Sedov 2D norms (t = 0.05) with ``limited_minmod``, alpha 1, beta 4: rho
    L1 falls from n = 16 to 32 (measured 0.165 -> 0.141) and at n = 32 is below doing nothing
    (the initial state against the exact solution: 0.174; 0.169 at n = 16, where no scheme,
    PySPH's included, is much below it), the shock within 10 %."""
    import dataclasses

    from lagrange2c.simulate.driver import run_scene
    from lagrange2c.simulate.scenes import get
    from lagrange2c.studies.peer import snapshot_norms

    scene = dataclasses.replace(get("sedov_2d"), dissipation={
        "viscosity": {"alpha": 1.0, "beta": 4.0, "reconstruction": "limited_minmod"}})
    norms, rest = {}, {}
    for n in (16, 32):
        s = run_scene(scene, n=n, write_files=False, threads=1, progress=False, t_end=0.05)
        norms[n] = snapshot_norms("sedov_2d", s["_snapshots"][-1])
        rest[n] = s["diagnostics"]["rho_l1_at_rest"]
    assert norms[32]["rho"] < 0.92 * norms[16]["rho"], norms
    assert norms[32]["rho"] < 0.9 * rest[32], (norms, rest)
    assert norms[32]["R_shock"] < 0.1, norms
