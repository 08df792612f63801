"""Exact reference solutions: Riemann (Toro ch. 4), sound wave, Gresho, Sedov."""

import math

import numpy as np
import pytest

from lagrange2c.simulate.exact import gresho, riemann, sedov, sound_wave

G = 1.4
# Toro (2009) Table 4.1 data and Table 4.3 exact (p*, u*, rho*L, rho*R)
TORO = [
    ((1.0, 0.0, 1.0), (0.125, 0.0, 0.1), 0.30313, 0.92745, 0.42632, 0.26557),
    ((1.0, -2.0, 0.4), (1.0, 2.0, 0.4), 0.00189, 0.0, 0.02185, 0.02185),
    ((1.0, 0.0, 1000.0), (1.0, 0.0, 0.01), 460.894, 19.5975, 0.57506, 5.99924),
    ((1.0, 0.0, 0.01), (1.0, 0.0, 100.0), 46.0950, -6.19633, 5.99242, 0.57511),
    ((5.99924, 19.5975, 460.894), (5.99242, -6.19633, 46.0950), 1691.64, 8.68975, 14.2823, 31.0426),
]


@pytest.mark.parametrize("left,right,ps,us,rl,rr", TORO)
def test_toro_star_states(left, right, ps, us, rl, rr):
    p, u = riemann.star_state(left, right, G)
    digits = 5e-3 if ps < 0.01 else 2e-5  # Table 4.3 prints 6 significant digits
    assert p == pytest.approx(ps, rel=digits)
    assert u == pytest.approx(us, rel=2e-5, abs=1e-9)
    # star densities just either side of the contact
    sol = riemann.solve(left, right, G, np.array([u - 1e-9, u + 1e-9]), 1.0)
    assert sol["rho"] == pytest.approx([rl, rr], rel=2e-4)


def _integrals(left, right, gamma, t, half=0.5, n=2_000_001):
    x = np.linspace(-half, half, n)
    s = riemann.solve(left, right, gamma, x, t)
    e_tot = 0.5 * s["rho"] * s["u"] ** 2 + s["p"] / (gamma - 1.0)
    return [np.trapezoid(q, x) for q in (s["rho"], s["rho"] * s["u"], e_tot)]


@pytest.mark.parametrize("left,right,half,tol", [
    ((1.0, 0.0, 1.0), (0.125, 0.0, 0.1), 0.5, 1e-6),
    ((1.0, 0.0, 1e5), (1.0, 0.0, 1.0), 100.0, 1e-5),  # pressure ratio 1e5
])
def test_conservation(left, right, half, tol):
    """Waves stay inside, u = 0 at both ends: mass and energy conserved,
    momentum grows by (pL - pR) t. Checks Rankine-Hugoniot as a whole."""
    t = 0.2
    m, mom, en = _integrals(left, right, G, t, half)
    m0 = half * (left[0] + right[0])
    e0 = half * (left[2] + right[2]) / (G - 1.0)
    # trapezoid error at a jump is <= |jump| dx / 2: hence the looser strong-shock tol
    assert m == pytest.approx(m0, rel=tol)
    assert mom == pytest.approx((left[2] - right[2]) * t, rel=10 * tol)
    assert en == pytest.approx(e0, rel=tol)


def test_strong_shock_converges():
    for left, right, g in [((1.0, 0.0, 1e5), (1.0, 0.0, 1.0), G),
                           ((1.0, 0.0, 1e-1 * 2 / 3), (1e-3, 0.0, 1e-10 * 2 / 3), 5 / 3)]:  # LeBlanc
        p, u = riemann.star_state(left, right, g)
        L, R = riemann._check(g, left, right)
        fl, _ = riemann._fk(p, L[0], L[2], L[3], g)
        fr, _ = riemann._fk(p, R[0], R[2], R[3], g)
        assert abs(fl + fr + R[1] - L[1]) < 1e-10 * max(1.0, abs(u))
        assert right[2] < p < left[2] and u > 0


def test_123_problem_near_vacuum():
    x = np.linspace(-0.5, 0.5, 10001)
    s = riemann.solve((1.0, -2.0, 0.4), (1.0, 2.0, 0.4), G, x, 0.15)
    assert np.all(np.isfinite(s["rho"])) and np.all(s["rho"] > 0) and np.all(s["p"] > 0)
    assert s["rho"].min() == pytest.approx(0.02185, rel=1e-3)
    m, mom, _ = _integrals((1.0, -2.0, 0.4), (1.0, 2.0, 0.4), G, 0.15, 1.0)
    # outflow rho |u| = 2 through each end of [-1, 1]
    assert m == pytest.approx(2.0 - 4.0 * 0.15, rel=1e-6) and abs(mom) < 1e-9


def test_vacuum_generation_and_vacuum_side():
    left, right = (1.0, -20.0, 1.0), (1.0, 20.0, 1.0)
    p, u = riemann.star_state(left, right, G)
    assert p == 0.0 and math.isnan(u)
    s = riemann.solve(left, right, G, np.array([-1.0, 0.0, 1.0]), 0.02)
    assert s["rho"][1] == 0.0 and s["p"][1] == 0.0 and s["e"][1] == 0.0
    assert s["rho"][0] == 1.0 and s["rho"][2] == 1.0
    # expansion into vacuum: front moves at 2 c / (gamma - 1)
    c = math.sqrt(G)
    x = np.array([2 * c / (G - 1) * 0.999, 2 * c / (G - 1) * 1.001])
    s = riemann.solve((1.0, 0.0, 1.0), (0.0, 0.0, 0.0), G, x, 1.0)
    assert s["rho"][0] > 0.0 and s["rho"][1] == 0.0
    m, _, _ = _integrals((1.0, 0.0, 1.0), (0.0, 0.0, 0.0), G, 0.1, 1.0)
    assert m == pytest.approx(1.0, rel=1e-6)


def test_initial_state_and_errors():
    s = riemann.solve((1, 0, 1), (0.125, 0, 0.1), G, np.array([-0.1, 0.1]), 0.0)
    assert list(s["rho"]) == [1.0, 0.125] and list(s["p"]) == [1.0, 0.1]
    for bad in [((-1, 0, 1), (1, 0, 1)), ((1, 0, 1), (1, 0, -0.1)), ((0, 0, 1), (1, 0, 1))]:
        with pytest.raises(ValueError, match="state"):
            riemann.solve(*bad, G, np.zeros(3), 0.1)
    with pytest.raises(ValueError, match="gamma"):
        riemann.star_state((1, 0, 1), (1, 0, 1), 1.0)


@pytest.mark.parametrize("standing,direction", [(False, 1), (False, -1), (True, 1)])
def test_sound_wave_linearised_equations(standing, direction):
    rho0, p0, g, A, lam = 1.3, 0.7, 5 / 3, 1e-3, 0.5
    c = sound_wave.sound_speed(rho0, p0, g)
    assert c == pytest.approx(math.sqrt(g * p0 / rho0))
    x, t, h = np.linspace(0.0, 1.0, 101), 0.37, 1e-5

    def f(x, t):
        return sound_wave.solution(x, t, rho0, p0, g, A, lam, direction, standing)

    s = f(x, t)
    rho_t = (f(x, t + h)["rho"] - f(x, t - h)["rho"]) / (2 * h)
    v_t = (f(x, t + h)["v"] - f(x, t - h)["v"]) / (2 * h)
    v_x = (f(x + h, t)["v"] - f(x - h, t)["v"]) / (2 * h)
    p_x = (f(x + h, t)["p"] - f(x - h, t)["p"]) / (2 * h)
    scale = A * c * 2 * np.pi / lam
    assert np.max(np.abs(rho_t + rho0 * v_x)) < 1e-6 * scale
    assert np.max(np.abs(v_t + p_x / rho0)) < 1e-6 * scale * c
    assert np.allclose(s["p"] - p0, c * c * (s["rho"] - rho0), rtol=1e-12, atol=1e-15)
    assert np.allclose(f(x + lam, t)["rho"], s["rho"], atol=1e-12)  # periodic
    assert np.allclose(f(x, 0.0)["rho"], rho0 * (1 + A * np.sin(2 * np.pi * x / lam)))


def test_gresho_continuity_and_equilibrium():
    eps = 1e-10
    for rb in (0.2, 0.4):
        assert gresho.pressure(rb - eps) == pytest.approx(gresho.pressure(rb + eps), abs=1e-8)
        assert gresho.v_phi(rb - eps) == pytest.approx(gresho.v_phi(rb + eps), abs=1e-8)
    assert gresho.pressure(1.0) == pytest.approx(3 + 4 * math.log(2))
    r, h = np.linspace(0.01, 0.7, 500), 1e-6
    r = r[(np.abs(r - 0.2) > 1e-3) & (np.abs(r - 0.4) > 1e-3)]
    dpdr = (gresho.pressure(r + h) - gresho.pressure(r - h)) / (2 * h)
    assert np.allclose(dpdr, gresho.RHO * gresho.v_phi(r) ** 2 / r, atol=1e-6)
    x, y = np.random.default_rng(0).random((2, 1000))
    vx, vy = gresho.velocity(x, y)
    dx, dy = x - 0.5, y - 0.5
    assert np.allclose(np.hypot(vx, vy), gresho.v_phi(np.hypot(dx, dy)))
    assert np.allclose(vx * dx + vy * dy, 0.0)
    assert np.all(dx * vy - dy * vx >= 0.0)  # counter-clockwise
    assert gresho.velocity(0.5, 0.5) == (0.0, 0.0)


@pytest.mark.parametrize("gamma,d,ref", [
    (1.4, 3, 1.0328),    # Taylor 1950; Kamm & Timmes 2007 alpha = 0.851072
    (5 / 3, 3, 1.1517),  # Kamm & Timmes alpha = 0.4936
    (1.4, 2, 1.0040),    # Kamm & Timmes alpha = 0.984
])
def test_sedov_xi0_literature(gamma, d, ref):
    assert sedov.xi0(gamma, d) == pytest.approx(ref, rel=2e-4)


def test_sedov_planar_alpha_convention():
    # Kamm & Timmes Table 4: alpha = 0.538548 for planar gamma = 1.4 with E per
    # half-space; our E is summed over both sides, so our alpha is twice theirs.
    alpha = sedov.xi0(1.4, 1) ** -3
    assert alpha / 2 == pytest.approx(0.538548, rel=1e-3)


@pytest.mark.parametrize("d", [1, 2, 3])
@pytest.mark.parametrize("gamma", [1.4, 5 / 3, 6.9])
def test_sedov_energy_and_jump(gamma, d):
    E, rho0, t = 2.0, 0.5, 0.3
    R = sedov.shock_radius(E, rho0, t, gamma, d)
    assert R == pytest.approx(sedov.xi0(gamma, d) * (E * t * t / rho0) ** (1 / (d + 2)))
    r = np.linspace(0.0, R, 200_001)
    s = sedov.profile(r, t, E, rho0, gamma, d)
    sigma = {1: 2.0, 2: 2 * np.pi, 3: 4 * np.pi}[d]
    dens = (0.5 * s["rho"] * s["v"] ** 2 + s["p"] / (gamma - 1)) * sigma * r ** (d - 1)
    assert np.trapezoid(dens, r) == pytest.approx(E, rel=1e-3)
    Rdot = 2 / (d + 2) * R / t
    post = sedov.profile(np.array([R * (1 - 1e-12), R * 1.01]), t, E, rho0, gamma, d)
    assert post["rho"][0] == pytest.approx(rho0 * (gamma + 1) / (gamma - 1), rel=1e-9)
    assert post["v"][0] == pytest.approx(2 / (gamma + 1) * Rdot, rel=1e-9)
    assert post["p"][0] == pytest.approx(2 / (gamma + 1) * rho0 * Rdot**2, rel=1e-9)
    assert post["rho"][1] == rho0 and post["v"][1] == 0 and post["p"][1] == 0


@pytest.mark.parametrize("d", [1, 2, 3])
def test_sedov_satisfies_euler(d):
    """Independent check of the similarity solution: finite-difference residuals
    of mass and momentum conservation in (r, t), from near the centre (where
    rho ~ 1e-20 and a naive inward ODE shooting blows up) to the shock."""
    g, E, rho0, t, h = 1.4, 1.0, 1.0, 0.5, 1e-6
    R = sedov.shock_radius(E, rho0, t, g, d)
    r = np.linspace(0.01, 0.99, 12) * R

    def f(r, t):
        return sedov.profile(r, t, E, rho0, g, d)

    def dt(q):
        return (f(r, t + h)[q] - f(r, t - h)[q]) / (2 * h)

    def dr(q, w=lambda rr: 1.0):
        return (w(r + h) * f(r + h, t)[q] - w(r - h) * f(r - h, t)[q]) / (2 * h)

    s = f(r, t)
    flux = (dr("v", lambda rr: rr ** (d - 1) * f(rr, t)["rho"]))  # (r^(d-1) rho v)_r
    mass = dt("rho") + flux / r ** (d - 1)
    assert np.all(np.abs(mass) < 1e-6 * np.max(np.abs(dt("rho"))))
    mom = s["rho"] * (dt("v") + s["v"] * dr("v")) + dr("p")
    assert np.all(np.abs(mom) < 1e-6 * np.max(np.abs(dr("p"))))
    centre = f(np.array([0.0, 1e-9 * R]), t)
    assert centre["rho"][0] == 0.0 and centre["v"][0] == 0.0
    assert 0.0 < centre["p"][0] == pytest.approx(centre["p"][1], rel=1e-9)


def test_sedov_errors():
    with pytest.raises(ValueError):
        sedov.xi0(1.4, 4)
    with pytest.raises(ValueError):
        sedov.profile(np.zeros(2), 0.0, 1.0, 1.0, 1.4, 3)


def test_kh_linear_rate_matches_michalke_tanh_layer():
    # incompressible (P0 huge) homogeneous tanh layer U = (dU/2) tanh(y/d): the
    # temporal maximum is 0.1897 dU/(2d) at k d = 0.4446 (Michalke 1964)
    from lagrange2c.simulate.exact import kelvin_helmholtz as K

    d = 0.02

    def prof(y):
        return np.ones_like(y), np.where(y < 0.5, 0.5 * np.tanh((y - 0.25) / d),
                                         -0.5 * np.tanh((y - 0.75) / d))
    s, _, _ = K.growth_rate(prof, 0.4446 / d, 1e4, 5 / 3, N=128)
    assert s.real == pytest.approx(0.1897 * 0.5 / d, rel=3e-3)


def test_kh_linear_rate_of_the_scene_profile():
    from lagrange2c.simulate.exact import kelvin_helmholtz as K
    from lagrange2c.simulate.scenes import kelvin_helmholtz as KH

    s96 = K.growth_rate(KH.profile, 4 * np.pi, KH.P, 5 / 3, N=96)[0].real
    s128 = KH.linear_growth_rate()
    assert s128 == pytest.approx(2.83, abs=0.01) and abs(s96 - s128) < 0.01  # converged in N
    # smoothing (L = 0.025, kL = 0.31) and compressibility lower the vortex-sheet rate
    assert s128 < K.vortex_sheet_rate(4 * np.pi, 1.0, 1.0, 2.0) == pytest.approx(5.924, abs=1e-3)


def _shooting_rate(k, P0, gamma, s, y0=0.0, y1=0.5, steps=1000):
    """An independent check of exact.kelvin_helmholtz: one interface of the scene's
    profile (y = 0.25) on [0, 0.5], shooting the ODEs for (p, v) ~ exp(i k x + s t)
    from the decaying far-field solution at y0 to the one at y1 (complex secant in s).
    Omega = s + i k U:  p' = -rho Omega v,
    v' = -Omega p / (gamma P0) - k^2 p / (rho Omega) + i k U' v / Omega."""
    import cmath
    import math

    from lagrange2c.simulate.scenes import kelvin_helmholtz as KH

    rm, vm, L = (KH.RHO1 - KH.RHO2) / 2, (KH.V1 - KH.V2) / 2, KH.L

    def prof(y):  # rho, U, U' of the lower interface (y < 0.5), scalar
        if y < 0.25:
            e = math.exp((y - 0.25) / L)
            return KH.RHO1 - rm * e, KH.V1 - vm * e, -vm * e / L
        e = math.exp((0.25 - y) / L)
        return KH.RHO2 + rm * e, KH.V2 + vm * e, -vm * e / L

    def mismatch(s):
        def q(y):
            r, u, _ = prof(y)
            om = s + 1j * k * u
            return cmath.sqrt(k * k + r * om * om / (gamma * P0)), r, om

        def rhs(y, p, v):
            r, u, du = prof(y)
            om = s + 1j * k * u
            return -r * om * v, -om * p / (gamma * P0) - k * k * p / (r * om) + 1j * k * du * v / om

        q0, r0, om0 = q(y0)
        p, v, y, dy = 1.0 + 0j, -q0 / (r0 * om0), y0, (y1 - y0) / steps
        for _ in range(steps):  # classical RK4
            a1, b1 = rhs(y, p, v)
            a2, b2 = rhs(y + dy / 2, p + dy / 2 * a1, v + dy / 2 * b1)
            a3, b3 = rhs(y + dy / 2, p + dy / 2 * a2, v + dy / 2 * b2)
            a4, b4 = rhs(y + dy, p + dy * a3, v + dy * b3)
            p, v, y = p + dy / 6 * (a1 + 2 * a2 + 2 * a3 + a4), v + dy / 6 * (b1 + 2 * b2 + 2 * b3 + b4), y + dy
        q1, r1, om1 = q(y1)
        dp = -r1 * om1 * v  # p' + q p = 0: only the decaying solution above; the ratio of
        return (dp + q1 * p) / (dp - q1 * p)  # decaying to growing parts (no pole near the root)

    s0, s1 = s, s * 1.01
    f0, f1 = mismatch(s0), mismatch(s1)
    for _ in range(30):
        s0, s1, f0 = s1, s1 - f1 * (s1 - s0) / (f1 - f0), f1
        f1 = mismatch(s1)
        if abs(s1 - s0) < 1e-10:
            break
    return s1


def test_kh_linear_rate_matches_an_independent_shooting_solution():
    # the scene's profile, compressible (P0 = 2.5) and nearly incompressible: the
    # shooting solution of one isolated interface against the Fourier eigenproblem
    # of the periodic box with both (they differ by the interfaces' coupling, ~e^(-2 pi))
    from lagrange2c.simulate.exact import kelvin_helmholtz as K
    from lagrange2c.simulate.scenes import kelvin_helmholtz as KH

    for P0, want in ((2.5, 2.8193 + 1.0278j), (1e5, 3.0187 + 1.1015j)):
        s_fourier = K.growth_rate(KH.profile, 4 * np.pi, P0, 5 / 3, N=192)[0]
        s_shoot = _shooting_rate(4 * np.pi, P0, 5 / 3, s_fourier)
        assert s_shoot == pytest.approx(want, abs=2e-3)
        assert abs(s_shoot - s_fourier) < 0.005 * abs(s_fourier), (s_shoot, s_fourier)


@pytest.mark.slow  # (~15 s: an RK4 run of the operator; the rate tests above keep growth_rate in the default run)
def test_kh_linear_initial_value_problem():
    # the seed vy = 0.01 sin(4 pi x) evolved exactly (eigendecomposition): at t = 0
    # it is the seed; the amplitude dips (sound waves, continuous spectrum) and then
    # grows at Re s; a plain RK4 integration of the same operator agrees
    from lagrange2c.simulate.exact import kelvin_helmholtz as K
    from lagrange2c.simulate.scenes import kelvin_helmholtz as KH

    t = np.arange(0, 2.001, 0.05)
    y, vy = K.evolve_vy(KH.profile, 4 * np.pi, KH.P, 5 / 3, -0.01j, t, N=64)
    assert np.allclose(vy[0], -0.01j, atol=1e-12)
    amp = KH.linear_amplitude(t)
    assert amp[0] == pytest.approx(0.01, rel=1e-9)
    assert 0.0075 < amp[4:9].min() < 0.0085  # the dip, t = 0.2-0.4
    s = KH.linear_growth_rate()
    late = np.diff(np.log(amp[30:])) / 0.05  # t = 1.5-2: the mode alone
    assert np.all(np.abs(late / s - 1) < 0.02), late
    assert KH.fitted_rate(t, amp) == pytest.approx(2.94, abs=0.01)  # the fit window's reference
    A, _ = K._operator(KH.profile, 4 * np.pi, KH.P, 5 / 3, 64)
    x = np.zeros(3 * 64, complex)
    x[64:128] = -0.01j
    dt = 0.05 / 40
    for _ in range(40 * 20):  # to t = 1
        k1 = A @ x
        k2 = A @ (x + dt / 2 * k1)
        k3 = A @ (x + dt / 2 * k2)
        k4 = A @ (x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert np.allclose(x[64:128], vy[20], atol=1e-8 * np.abs(vy[20]).max() + 1e-12)
