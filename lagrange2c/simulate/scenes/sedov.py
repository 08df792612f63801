"""Sedov-Taylor blast wave in 2D/3D: a strong shock from a point explosion into
cold gas; tests the viscosity, adaptive h over large density contrasts and the
shock position, against the similarity solution."""

from __future__ import annotations

import dataclasses
import fractions
import math
import numbers

import numpy as np

from lagrange2c.front.builder import SpecBuilder
from lagrange2c.simulate.exact import sedov as S
from lagrange2c.simulate.scenes import _util as U
from lagrange2c.simulate.scenes.base import Scene

GAMMA = U.GAMMA_53
E, RHO0, P_AMBIENT = 1.0, 1.0, 1e-6
# 2D: eta 1.5 (~28 neighbours) halves the post-shock density scatter of eta 1.2
# on a glass at the same cost per unit time (fewer, larger steps); 3D keeps 1.2
ETA = {2: 1.5, 3: 1.2}
KERNEL = "wendland_c4"
# both start from a glass (no lattice jets); in 3D one of 8^3 particles (3 s to
# relax) repeated, as a 24^3 glass takes ~2 min to relax whole
LATTICE = {2: "glass", 3: "glass"}


def glass_tile(n, d):
    """Side of the relaxed glass tile: n in 2D, the smallest divisor of n >= 8 in 3D."""
    if d == 2 or n <= 8:
        return n
    return next(t for t in range(8, n + 1) if n % t == 0)
T_END = {2: 0.1, 3: 0.05}
# the blend of `sedov_3d_weighted` (docs/scenes.md "3D with the entropy-weighted blend"): the
# swept gas no longer leads (2D: s = 0.15 chosen at n = 32-64, fifth pass of issue 20)
WEIGHT_POWER = 0.15
DEFAULT_N = {2: 64, 3: 24}


def model(d):
    return SpecBuilder(f"sedov_{d}d", d, "rho*v2/2 - rho*u",
                       {"u": "A*rho**(gamma - 1)/(gamma - 1)"}, {"gamma": GAMMA}, KERNEL,
                       smoothing="adaptive", eta=ETA[d], fields=["A"],
                       box=([-0.5] * d, [1.0] * d, True))


def initial(n, d, deposit="kernel", lattice=None, deposit_scale=None, deposit_radius=None):
    """n^d equal masses in the periodic box [-0.5, 0.5)^d.

    lattice="glass" (the default): a relaxed glass (`_util.glass`; in 3D a tile of
    `glass_tile(n, 3)`^3 repeated), no preferred direction; "square": the lattice
    x = -0.5 + i dx (n even, a particle at the
    origin), whose rows through the origin carry the blast out along the axes
    as jets (the reason for the glass; kept as the control).
    deposit="kernel": E spread with weights W(r_i, h) of the lattice h (the
    ~neighbours within 2h of the origin); "particle": all of E in the particle
    nearest the origin.  The kernel deposit's h (`deposit_h`): the lattice h times
    ``deposit_scale`` (a fixed multiple of h), or ``deposit_radius`` (a fixed
    physical radius, as a convergence study holds the initial state fixed); one or neither."""
    n += n % 2
    dx = 1.0 / n
    eta = ETA[d]
    lattice = lattice or LATTICE[d]
    if lattice == "square":
        ax = -0.5 + np.arange(n) * dx
        x = np.stack([g.ravel() for g in np.meshgrid(*([ax] * d), indexing="ij")], axis=1)
        m, h = U.mass_and_h(np.full(len(x), RHO0), dx, d, KERNEL, eta=eta)
    elif lattice == "glass":
        x, h, rho = U.glass(n, d, KERNEL, eta, lower=[-0.5] * d, tile=glass_tile(n, d))
        # equal masses scaled so the mean summed density is RHO0 (the glass is
        # uniform to ~1e-2; h = eta (m/rho)^(1/d) is unchanged by the scaling)
        m = np.full(len(x), dx**d * RHO0 / rho.mean())
    else:
        raise ValueError(f"lattice must be 'glass' or 'square', got {lattice!r}")
    r = np.sqrt((x**2).sum(axis=1))
    if deposit == "kernel":
        f, _, _ = U.kernel(KERNEL, d)
        w = f(r / deposit_h(n, d, deposit_scale, deposit_radius))
    elif deposit == "particle":
        if deposit_scale is not None or deposit_radius is not None:
            raise ValueError("deposit_scale and deposit_radius need deposit='kernel'")
        w = (r == r.min()).astype(float)
    else:
        raise ValueError(f"deposit must be 'kernel' or 'particle', got {deposit!r}")
    u = P_AMBIENT / ((GAMMA - 1) * RHO0) + E * w / (w * m).sum()
    return U.state(x, np.zeros_like(x), m, h, A=(GAMMA - 1) * u / RHO0 ** (GAMMA - 1))


def deposit_h(n, d, scale=None, radius=None):
    """h of the kernel that weights the deposit at n per side (its radius: the kernel's
    support, 2, times this): the lattice h (2 h = 2.46 dx in 2D, eta 1.5) times ``scale``,
    or ``radius`` / 2.  A wider deposit has more, cooler interior particles (docs/scenes.md:
    their summed density reaches into the shell and over-pressures a hot interior of a few)."""
    if scale is not None and radius is not None:
        raise ValueError("give deposit_scale or deposit_radius, not both")
    for name, value in (("deposit_scale", scale), ("deposit_radius", radius)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, numbers.Real)
                                  or not 0 < value < np.inf):
            raise ValueError(f"{name} must be a positive number, got {value!r}")
    if radius is not None:
        return float(radius) / U.kernel(KERNEL, d)[1]
    n += n % 2
    h = U.lattice_q(KERNEL, d, eta=ETA[d]) * (1.0 / n)
    return h if scale is None else h * float(scale)


def with_deposit(scene, scale=None, radius=None):
    """The scene with its energy deposited with the kernel of `deposit_h(n, d, scale, radius)`
    (the same scheme and name; None, None: the scene unchanged)."""
    if scale is None and radius is None:
        return scene
    d = scene.dimension
    deposit_h(scene.default_n, d, scale, radius)  # (bad values fail here, not at the run)
    return dataclasses.replace(scene, initial=lambda n: initial(n, d, deposit_scale=scale,
                                                                deposit_radius=radius))


def entropy_weighted(scene, power, name=None):
    """The scene with the interpolant weighted by A^power: y_i = sum_j m_j A_j^power W_ij, the
    mass density rho = y/A^power and u = A rho^(gamma-1)/(gamma-1) = A^(1 - power (gamma-1))
    y^(gamma-1)/(gamma-1), the forces derived from it (grad-h terms, the heat into A) as for
    any weight.  power = 0 is the scene (the density formulation), 1/gamma the pressure-entropy
    Lagrangian (Saitoh & Makino 2013, Hopkins 2013); in between a blend of the two, whose
    smoothed pressure weights the cold gas less than the density formulation and more than
    pressure-entropy (docs/scenes.md: the one leads, the other lags).  power: an exact fraction.

    The run's output rho is y, not the mass density, so the scene measures the mass density
    summed again at its positions and h (`mass_density`): its diagnostics (rho_l1 among them,
    the at-rest error, R, rho_max...) and plot are of that; the runner's own errors (of y) are
    left out (no ``exact``).  ``name``: the scene's name (default ``<scene>_weighted_<p>``)."""
    if isinstance(power, bool) or not isinstance(power, numbers.Real) or not math.isfinite(power):
        raise ValueError(f"power must be a number in [0, 1/gamma], got {power!r}")
    p, top = (fractions.Fraction(v).limit_denominator(1000) for v in (power, 1 / GAMMA))
    if not 0 <= p <= top:
        raise ValueError(f"power must be a number in [0, 1/gamma], got {power!r}")
    if p == 0:
        return scene
    tag, d = f"{p.numerator}_{p.denominator}", scene.dimension
    model = dataclasses.replace(scene.model, name=f"{scene.model.name}_weighted_{tag}", weight=f"A**({p})",
                                definitions={"u": f"A**(1 - ({p})*(gamma - 1))*rho**(gamma - 1)/(gamma - 1)"})
    return dataclasses.replace(
        scene, name=name or f"{scene.name}_weighted_{tag}", model=model, exact=None,
        description=f"{scene.description}, interpolant weighted by A^{p} (rho re-summed)",
        diagnostics=lambda snaps: resummed_diagnostics(snaps, d),
        plot=lambda snap, path, valid=True: plot(resummed(snap, d), path, d, valid),
        warnings=(*scene.warnings, f"the snapshots' rho is the weighted sum y = sum m A^{p} W, not the "
                  "mass density; the diagnostics (rho_l1 too) and the plot sum the mass density again"))


def resummed(snap, d):
    """The snapshot with its rho the summed mass density (`mass_density`), for a weighted run."""
    return {**snap, "rho": mass_density(snap, d)}


def resummed_diagnostics(snaps, d):
    """`diagnostics` of an `entropy_weighted` run, of the mass density summed again at the
    first and last snapshots' positions (its rho is y), with rho_l1 (the runner's mean
    |rho - exact| over particles) of that density too."""
    last = resummed(snaps[-1], d)
    first = resummed(snaps[0], d) if len(snaps) > 1 else last
    rho_l1 = float(np.mean(np.abs(last["rho"] - exact(last, d)["rho"])))
    return {"rho_l1": rho_l1, **diagnostics([first, last] if len(snaps) > 1 else [last], d)}


def mass_density(snap, d, threads=1):
    """The summed mass density sum_j m_j W_ij(h_i) of the scene's own model (no dissipation)
    at a snapshot's positions and h: an entropy-weighted run's rho is its weighted sum y."""
    from lagrange2c.run.jit import BuildOptions
    from lagrange2c.simulate.scenemodel import SceneModel  # (the model cache: warm, no SymPy)

    plain = dataclasses.replace(make(d), dissipation={})
    x = np.asarray(snap["x"])
    out = SceneModel(plain, False, BuildOptions()).compiled.evaluate(
        x, np.zeros_like(x), np.asarray(snap["m"]), np.asarray(snap["h"]),
        fields={"A": np.asarray(snap["A"])}, threads=threads)
    return np.asarray(out["rho"])


def exact(snap, d):
    x = np.asarray(snap["x"])
    t = float(snap["t"])
    if t <= 0:
        return {"rho": np.full(len(x), RHO0)}
    return {"rho": S.profile(np.sqrt((x**2).sum(axis=1)), t, E, RHO0, GAMMA, d)["rho"]}


def shock_radius(snap, nbins=None):
    """Radius of the peak of the radially binned density: the vertex of the parabola through
    the largest bin and its two neighbours (three-point quadratic interpolation), so that it
    moves continuously with the shell instead of in steps of a bin (0.025 at the quick
    report's resolutions, a 10 % error of R at t = 0.05); the largest bin's centre where it
    has no neighbour on either side."""
    x = np.asarray(snap["x"])
    r = np.sqrt((x**2).sum(axis=1))
    nb = nbins or max(20, int(round(len(x) ** (1 / x.shape[1]))) // 2)
    c, mean = U.radial_bins(r, np.asarray(snap["rho"]), 0.5, nb)
    k = int(np.nanargmax(mean))
    if k == 0 or k == nb - 1 or not np.isfinite(mean[k - 1:k + 2]).all():
        return float(c[k])
    lo, mid, hi = mean[k - 1:k + 2]
    curvature = lo - 2 * mid + hi  # < 0 or 0 (a flat top): mid is the largest
    offset = 0.5 * (lo - hi) / curvature if curvature < 0 else 0.0
    return float(c[k] + np.clip(offset, -0.5, 0.5) * (c[1] - c[0]))


def front_radius(snap, d):
    """Largest radius of a particle moving faster than 10 % of the exact shock speed,
    over the exact shock radius: tends to 1 as the shock's width (~2h) shrinks; the
    jets along the rows of a square lattice keep it at ~1.2-1.25."""
    t = float(snap["t"])
    R = S.shock_radius(E, RHO0, t, GAMMA, d)
    moving = U.speed(snap["v"]) > 0.1 * 2.0 / (d + 2.0) * R / t
    r = np.sqrt((np.asarray(snap["x"]) ** 2).sum(axis=1))
    return float(r[moving].max() / R) if moving.any() else 0.0


def rho_l1_volume(snap, d):
    """Volume-weighted L1 norm of the density error, sum V_i |rho_i - rho(r_i)| / sum V_i
    with V_i = m_i/rho_i: the integral of |rho_SPH - rho| over the box (divided by its
    volume), as for a grid code. The runner's rho_l1 (mean over particles) weights by
    mass instead, i.e. mostly the shocked shell."""
    rho = np.asarray(snap["rho"])
    vol = np.asarray(snap["m"]) / rho
    return float(np.sum(vol * np.abs(rho - exact(snap, d)["rho"])) / np.sum(vol))


def shell_width(t, d):
    """Width of the exact post-shock shell at t: R minus the radius where the density
    has fallen to half its peak (gamma 5/3: 0.034 in 2D at t = 0.1, 0.022 in 3D at 0.05)."""
    R = S.shock_radius(E, RHO0, t, GAMMA, d)
    r = np.linspace(0.5 * R, R, 20001)
    rho = S.profile(r * (1 - 1e-12), t, E, RHO0, GAMMA, d)["rho"]
    return float(R - r[np.argmax(rho >= 0.5 * RHO0 * (GAMMA + 1) / (GAMMA - 1))])


def shell_resolution(snap, d):
    """Mean h of the particles inside the exact shell (R - width < r < R) over the shell's
    width: the mass-weighted rho_l1 cannot fall much until this is ~1 or less, as a shock
    smeared over ~2h misplaces the whole (thinner) density spike."""
    t = float(snap["t"])
    R, w = S.shock_radius(E, RHO0, t, GAMMA, d), shell_width(t, d)
    r = np.sqrt((np.asarray(snap["x"]) ** 2).sum(axis=1))
    inside = (r > R - w) & (r < R)
    return float(np.mean(np.asarray(snap["h"])[inside]) / w) if inside.any() else float("nan")


def rho_l1_at_rest(snaps, d):
    """The runner's rho_l1 of the initial state (nothing moved) against the exact solution
    at the last snapshot's time: the error of doing nothing (3D, t = 0.05: 0.147; 2D,
    t = 0.1: 0.347), the floor an unresolved blast sits at."""
    first, t = snaps[0], float(snaps[-1]["t"])
    r = np.sqrt((np.asarray(first["x"]) ** 2).sum(axis=1))
    return float(np.mean(np.abs(np.asarray(first["rho"]) - S.profile(r, t, E, RHO0, GAMMA, d)["rho"])))


def exact_placement(x, t, d, samples=20001):
    """Positions x (of the unperturbed gas, rho0) moved to their radii in the similarity
    solution at t: each particle inside the shock keeps the mass rho0 V_d r0^d inside its
    initial radius r0, now inside r (the exact profile integrated outward); those outside
    stay put.  The SPH density of such a state is the error the kernel alone makes of the
    exact solution on these particles (the floor of rho L1 and R_shock at a resolution:
    benchmarks/sedov_floor.py)."""
    x = np.asarray(x, float)
    r0 = np.sqrt((x**2).sum(axis=1))
    R = S.shock_radius(E, RHO0, t, GAMMA, d)
    r = np.linspace(0.0, R * (1 - 1e-12), samples)
    shell = S.profile(r, t, E, RHO0, GAMMA, d)["rho"] * r ** (d - 1)  # (x the sphere's area)
    inside = np.concatenate([[0.0], np.cumsum((shell[1:] + shell[:-1]) / 2 * np.diff(r))]) * d
    r1 = np.where(r0 < R, np.interp(RHO0 * r0**d, inside, r), r0)  # (V_d r^d = S_d r^d / d)
    return x * (r1 / np.where(r0 > 0, r0, 1.0))[:, None]


#: radial bands (in units of the exact R) that `band_errors` splits the runner's rho_l1 into
BANDS = ((0.0, 0.8), (0.8, 0.95), (0.95, 1.0), (1.0, 1.1), (1.1, 1.3), (1.3, np.inf))


def band_errors(snap, d, bands=BANDS):
    """{"lo-hi R": that band's part of rho_l1}, the sum over its particles of |rho - exact| / N:
    where the error sits (the shell, the shocked gas ahead of R); the parts sum to rho_l1
    when the bands cover [0, inf)."""
    x = np.asarray(snap["x"])
    r = np.sqrt((x**2).sum(axis=1))
    err = np.abs(np.asarray(snap["rho"]) - exact(snap, d)["rho"])
    R = S.shock_radius(E, RHO0, float(snap["t"]), GAMMA, d)
    return {f"{lo:g}-{hi:g}R": float(err[(r >= lo * R) & (r < hi * R)].sum() / len(r))
            for lo, hi in bands}


def swept_lead(x0, x, t, d, start=(0.85, 1.0)):
    """Mean r - r_exact over the particles that started (x0) at start[0]-start[1] R, with
    r_exact the same particle's `exact_placement`: how far the swept gas runs ahead of the
    similarity solution (> 0: ahead), per particle, so the kernel's smoothing plays no part."""
    x0 = np.asarray(x0, float)
    r0 = np.sqrt((x0**2).sum(axis=1))
    R = S.shock_radius(E, RHO0, t, GAMMA, d)
    k = (r0 > start[0] * R) & (r0 < start[1] * R)
    r = np.sqrt((np.asarray(x, float) ** 2).sum(axis=1))
    r_ex = np.sqrt((exact_placement(x0, t, d) ** 2).sum(axis=1))
    return float(np.mean(r[k] - r_ex[k]))


def diagnostics(snaps, d):
    snap = snaps[-1]
    t = float(snap["t"])
    r_sph = shock_radius(snap)
    r_ex = S.shock_radius(E, RHO0, t, GAMMA, d) if t > 0 else 0.0
    more = {"rho_l1_at_rest": rho_l1_at_rest(snaps, d),
            "shell_resolution": shell_resolution(snap, d)} if t > 0 else {}
    return {**more, "rho_l1_volume": rho_l1_volume(snap, d),"shock_radius": r_sph, "shock_radius_exact": r_ex,
            "shock_radius_rel_error": (r_sph - r_ex) / r_ex if r_ex > 0 else float("nan"),
            "front_radius_rel": front_radius(snap, d) if t > 0 else 0.0,
            "rho_max": float(np.max(snap["rho"])),
            "rho_max_exact": RHO0 * (GAMMA + 1) / (GAMMA - 1)}


def plot(snap, path, d, valid=True):
    x = np.asarray(snap["x"])
    r = np.sqrt((x**2).sum(axis=1))
    t = float(snap["t"])
    rl = np.linspace(0, 0.5, 400)
    line = (S.profile(rl, t, E, RHO0, GAMMA, d)["rho"] if t > 0 else np.full_like(rl, RHO0)) \
        if valid else None
    shown = dict(snap)
    if d == 3:  # a slab |z| < dx through the centre
        keep = np.abs(x[:, 2]) < 1.5 * np.min(snap["h"])
        shown = {k: (np.asarray(a)[keep] if np.ndim(a) and len(a) == len(x) else a)
                 for k, a in snap.items()}
    U.plot_2d(f"sedov_{d}d", shown, path, color="rho", profile=(r, snap["rho"], rl, line, "rho"))


def make(d):
    return Scene(name=f"sedov_{d}d",
                 description=f"{d}D Sedov-Taylor blast, E = 1 in cold gas (P = 1e-6)",
                 model=model(d), t_end=T_END[d], initial=lambda n: initial(n, d),
                 default_n=DEFAULT_N[d], dimension=d,
                 dissipation={"viscosity": {"alpha": 1.0, "beta": 2.0}},
                 exact=lambda s: exact(s, d), plot=lambda s, p, valid=True: plot(s, p, d, valid),
                 diagnostics=lambda ss: diagnostics(ss, d),
                 particles=f"particles per side, rounded up to even ({'n^2' if d == 2 else 'n^3'} "
                           "in all)", min_particles=5, reference_in_diagnostics=True,
                 # the similarity solution is a blast in an infinite medium
                 exact_until=S.time_at_radius(0.5, E, RHO0, GAMMA, d),
                 exact_until_why="the blast wave reaches the faces of the periodic box (r = 0.5)")


def make_weighted(power=WEIGHT_POWER):
    """`sedov_3d_weighted`: sedov_3d with its interpolant weighted by A^power (`entropy_weighted`),
    the 3D scene whose per-particle rho_l1 converges (docs/scenes.md, "3D with the
    entropy-weighted blend (session 14)"); rho_l1 and the diagnostics of the re-summed mass density."""
    return entropy_weighted(make(3), power, name="sedov_3d_weighted")


SCENES = [make(2), make(3), make_weighted()]
