"""Seed section 5, "Beyond Monaghan": a Eulerian velocity v(x) and a multiplier lambda(x).

The Lagrangian density of the seed (eq. 29) is the spec examples/beyond_monaghan.toml:

    L = -eps(rho) rho + lam rho v_x + rho v^2/2 + (lam/h) sum_i (v(x) - rdot_i) W'((x - r_i)/h) nu_i

with the interpolant rho(x) = sum_i nu_i W((x - r_i)/h) (eq. 16), rho_x = (1/h) sum W' nu
(eq. 17) and rho_t = -(1/h) sum W' rdot nu (eq. 19), so the multiplier term is
lam (rho_t + (rho v)_x).  The variations are the generic ones of every continuum spec
(``lagrange2c.continuum.variation``); this module adds what is particular to the seed:

* ``field_equations``: delta v gives rho (v - lam_x) = 0, delta lam gives continuity;
  the particle form and the continuum form agree, eqs. 17/19 are checked, and delta
  lam in the particle form is d/dx (rho v - sum_j nu_j rdot_j W_j);
* ``particle_equation``: delta r_i is int W((x - r_i)/h) d/dx [lam_t + v lam_x - v^2/2
  + w(rho)] dx = 0, the kernel-smoothed Euler equation, also from Bateman's form;
  r_i-dot drops out of it exactly (1D from the example spec; 2D/3D from
  ``seed_spec(dim)``, the same density with the coupling written lam (rho_t + v.grad rho));
* ``bateman_equations``: the Bateman form and the 2D/3D equations, rho a field;
* a runnable 1D particle discretisation through the same pipeline as the Monaghan
  models (``potential_flow_equations`` -> optimise -> emit -> build), integrated by
  ``PotentialFlow1D`` and compared with the Monaghan scheme by
  ``python -m lagrange2c.studies.beyond_compare --compare``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import sympy as sp

from lagrange2c.continuum.spec import AXES, EPS, H, T, W, load_continuum_spec, loads_continuum_spec
from lagrange2c.continuum.variation import (
    continuum_form,
    el_expressions,
    interpolant,
    is_zero,
    particle_form,
    particles,
    w_prime,
)
from lagrange2c.continuum.variation import field_equations as _field_vars
from lagrange2c.continuum.variation import particle_equation as _particle_variation
from lagrange2c.fileio import package_data

X, Y, Z = AXES
SEED_SPEC = package_data("examples", "beyond_monaghan.toml")
_VELOCITIES = {1: ("v",), 2: ("v_x", "v_y"), 3: ("v_x", "v_y", "v_z")}


def _spec_text(name, dim, density):
    fields = ", ".join(f'"{f}"' for f in _VELOCITIES[dim] + ("lamda",))
    return (f'name = "{name}"\ndimension = {dim}\n[continuum]\nfields = [{fields}]\n'
            f'lagrangian_density = "{density}"\n')


def _grad_terms(dim, f):
    """'v_x*diff(f, x) + v_y*diff(f, y)' ..."""
    return " + ".join(f"{v}*diff({f}, {x})" for v, x in zip(_VELOCITIES[dim], "xyz"))


@lru_cache(maxsize=None)
def seed_spec(dim=1):
    """Seed eq. 29: the example spec in 1D; in 2D/3D the same density with the particle
    coupling (lam/h) sum (v - rdot).grad W nu written through eqs. 17/19 as
    lam (rho_t + v.grad rho)."""
    if dim == 1:
        return load_continuum_spec(SEED_SPEC)
    vs = _VELOCITIES[dim]
    div = " + ".join(f"diff({v}, {x})" for v, x in zip(vs, "xyz"))
    v2 = " + ".join(f"{v}**2" for v in vs)
    density = (f"-epsilon(rho)*rho + lamda*rho*({div}) + rho*({v2})/2"
               f" + lamda*(diff(rho, t) + {_grad_terms(dim, 'rho')})")
    return loads_continuum_spec(_spec_text(f"beyond_monaghan_{dim}d", dim, density),
                                source=f"lagrange2c.studies.beyond.seed_spec({dim})")


@lru_cache(maxsize=None)
def bateman_spec(dim=1):
    """Bateman's potential-flow Lagrangian -rho (lam_t + v.grad lam - |v|^2/2 + eps)."""
    v2 = " + ".join(f"{v}**2" for v in _VELOCITIES[dim])
    density = f"-rho*(diff(lamda, t) + {_grad_terms(dim, 'lamda')} - ({v2})/2 + epsilon(rho))"
    return loads_continuum_spec(_spec_text(f"bateman_{dim}d", dim, density),
                                source=f"lagrange2c.studies.beyond.bateman_spec({dim})")


def _fields(dim):
    """(axes, lam, velocity components, rho) of seed_spec(dim)."""
    spec = seed_spec(dim)
    fs = spec.field_functions
    return spec.variables[:-1], fs[-1], list(fs[:-1]), spec.rho


def enthalpy(rho):
    """w(rho) = d(rho eps)/drho (specific enthalpy of a barotropic gas)."""
    return sp.diff(rho * EPS(rho), rho)


def seed_interpolant_derivatives(n=3):
    """Eqs. 17 and 19 checked: rho_x - (1/h) sum W' nu and rho_t + (1/h) sum W' rdot nu."""
    r, nu = particles(n)
    rho = interpolant(n)
    eq17 = sum(w_prime((X - r[j]) / H) * nu[j] for j in range(n)) / H
    eq19 = -sum(w_prime((X - r[j]) / H) * sp.diff(r[j], T) * nu[j] for j in range(n)) / H
    return (sp.simplify((sp.diff(rho, X) - eq17).doit()),
            sp.simplify((sp.diff(rho, T) - eq19).doit()))


def lagrangian_particle_form(n):
    """Seed eq. 29 with n explicit particles: (L, lam, v, rho)."""
    _, lam, (v,), _ = _fields(1)
    return particle_form(seed_spec(1), n), lam, v, interpolant(n)


@dataclass(frozen=True)
class FieldEquations:
    """delta v and delta lam of seed eq. 29, both forms, 1D, simplified."""

    dv_particle: sp.Expr  # EL expression for v, particle form
    dlam_particle: sp.Expr  # EL expression for lam, particle form
    dv_continuum: sp.Expr
    dlam_continuum: sp.Expr
    dv_simplified: sp.Expr  # rho (v - lam_x)
    dlam_simplified: sp.Expr  # rho_t + (rho v)_x
    forms_agree: bool  # particle form == continuum form with rho = eq. 16
    lagrangians_agree: bool  # the two Lagrangians themselves, with eqs. 17/19
    eq17_residual: sp.Expr
    eq19_residual: sp.Expr
    n_particles: int
    dlam_is_flux_divergence: bool  # dlam == d/dx (rho v - sum_j nu_j rdot_j W_j)


def field_equations(n=3) -> FieldEquations:
    """Vary v(x, t) and lam(x, t) of the seed spec, in both forms of the multiplier term."""
    fv = _field_vars(seed_spec(1), n)
    dv, dlam = fv["v"], fv["lamda"]
    r17, r19 = seed_interpolant_derivatives(n)
    r, nu = particles(n)
    _, _, (v,), _ = _fields(1)
    j_sph = sum(nu[j] * sp.diff(r[j], T) * W((X - r[j]) / H) for j in range(n))
    flux = is_zero(dlam.particle - sp.diff(interpolant(n) * v - j_sph, X))
    return FieldEquations(dlam_is_flux_divergence=flux, dv_particle=dv.particle,
                          dlam_particle=dlam.particle, dv_continuum=dv.continuum,
                          dlam_continuum=dlam.continuum, dv_simplified=sp.factor(dv.simplified),
                          dlam_simplified=sp.expand(dlam.continuum),
                          forms_agree=dv.forms_agree and dlam.forms_agree,
                          lagrangians_agree=fv.lagrangians_agree, eq17_residual=r17,
                          eq19_residual=r19, n_particles=n)


# ---------------------------------------------------------------------------------------
# delta r_i: vary a particle position in the integrated action
@dataclass(frozen=True)
class SeedParticleEquation:
    """delta r_i in dim dimensions: int K_i(x) G_a dx = 0, a = 1..dim."""

    dim: int
    pointwise: tuple[sp.Expr, ...]  # d/dt dL/d rdot_a - dL/dr_a, integrand (linear in K_i)
    smoothed: tuple[sp.Expr, ...]  # G_a after integration by parts, simplified
    bernoulli: sp.Expr  # B = lam_t + v.grad lam - |v|^2/2 + w(rho)
    matches_grad_bernoulli: bool  # G_a == nu d_a B
    rdot_free: bool  # no particle velocity left in G
    rddot_free: bool
    momentum: tuple[sp.Expr, ...]  # canonical momentum density: p_a = int K_i(x) (...) dx
    bateman_agrees: bool | None  # the same G from Bateman's Lagrangian


def particle_equation(dim=1, form="seed") -> SeedParticleEquation:
    """Vary r_i in int L dx (``field_variation.particle_equation``) for the seed's density
    (``form="seed"``) or Bateman's; check G_a = nu_i d_a B with the Bernoulli function B."""
    spec = {"seed": seed_spec, "bateman": bateman_spec}[form](dim)
    pe = _particle_variation(spec)
    xs, lam, vel, rho = _fields(dim)
    nu = sp.Symbol("nu_i", positive=True)
    B = (sp.diff(lam, T) + sum(v * sp.diff(lam, x) for v, x in zip(vel, xs))
         - sum(v**2 for v in vel) / 2 + enthalpy(rho))
    matches = all(is_zero(g - nu * sp.diff(B, x)) for g, x in zip(pe.smoothed, xs))
    bateman = None
    if form == "seed":
        other = particle_equation(dim, "bateman")
        bateman = all(sp.simplify(a - b) == 0 for a, b in zip(pe.smoothed, other.smoothed))
    return SeedParticleEquation(dim=dim, pointwise=pe.pointwise, smoothed=pe.smoothed,
                                bernoulli=B, matches_grad_bernoulli=matches,
                                rdot_free=pe.rdot_free, rddot_free=pe.rddot_free,
                                momentum=pe.momentum, bateman_agrees=bateman)


# ---------------------------------------------------------------------------------------
# Bateman form, 1D/2D/3D
@dataclass(frozen=True)
class BatemanEquations:
    dim: int
    total_derivative_el: tuple[sp.Expr, ...]  # EL of L_seed - L_Bateman (all zero)
    dv: tuple[sp.Expr, ...]  # EL of v_a:  rho (v_a - d_a lam)
    dlam: sp.Expr  # rho_t + div(rho v)
    drho: sp.Expr  # -(lam_t + v.grad lam - v^2/2 + w)
    bernoulli_on_shell: sp.Expr  # drho with v = grad lam: -(lam_t + |grad lam|^2/2 + w)
    continuity_on_shell: sp.Expr  # rho_t + div(rho grad lam)
    vorticity_on_shell: tuple[sp.Expr, ...]  # curl v with v = grad lam (all zero)
    euler_from_bernoulli: tuple[sp.Expr, ...]  # grad of Bernoulli = v_t + (v.grad)v + grad w


def bateman_equations(dim=1) -> BatemanEquations:
    """Field equations with rho an independent field (varied too), in 1, 2 or 3 dimensions."""
    xs, lam, vel, rho = _fields(dim)
    Ls = continuum_form(seed_spec(dim))
    Lb = continuum_form(bateman_spec(dim))
    funcs = vel + [lam, rho]
    allvars = list(xs) + [T]
    total = tuple(sp.simplify(e) for e in el_expressions(sp.expand(Ls - Lb), funcs, allvars))
    el = el_expressions(Lb, funcs, allvars)
    dv = tuple(sp.factor(e) for e in el[:dim])
    dlam = sp.expand(el[dim])
    drho = sp.simplify(el[dim + 1])
    on_shell = {v: sp.diff(lam, x) for v, x in zip(vel, xs)}
    bern = sp.expand(drho.subs(on_shell).doit())
    cont = sp.expand(dlam.subs(on_shell).doit())
    grad = [sp.diff(lam, x) for x in xs]
    if dim == 1:
        curl = ()
    elif dim == 2:
        curl = (sp.diff(grad[1], xs[0]) - sp.diff(grad[0], xs[1]),)
    else:
        curl = tuple(sp.diff(grad[(k + 2) % 3], xs[(k + 1) % 3])
                     - sp.diff(grad[(k + 1) % 3], xs[(k + 2) % 3]) for k in range(3))
    # -grad(Bernoulli) rewritten with v = grad lam: v_t + (v.grad) v + grad w
    euler = []
    for a, x in enumerate(xs):
        g = sp.expand(-sp.diff(bern, x))
        target = (sp.diff(vel[a], T) + sum(vb * sp.diff(vel[a], xb) for vb, xb in zip(vel, xs))
                  + sp.diff(enthalpy(rho), x))
        euler.append(sp.simplify((g - target.subs(on_shell).doit())))
    return BatemanEquations(dim=dim, total_derivative_el=total, dv=dv, dlam=dlam, drho=drho,
                            bernoulli_on_shell=bern, continuity_on_shell=cont,
                            vorticity_on_shell=tuple(sp.simplify(c) for c in curl),
                            euler_from_bernoulli=tuple(euler))


# ---------------------------------------------------------------------------------------
# the runnable 1D particle discretisation, through the compiler's own back end
def potential_flow_equations(name="potential_flow_1d", kernel="quintic_spline", gamma=5 / 3,
                             K=3 / 5, rho_ref=1.0, box=(0.0, 1.0), corrected=True):
    """Equations (loop passes) of the 1D potential-flow particle scheme.

    density_pass:   rho_i = sum_j m_j W(|x_i - x_j|, h_i)                        (eq. 16)
    gradient_pass:  v_i = sum_j (m_j/rho_j)(lam_j - lam_i) dW_ij/dx_i            (dv: v = lam_x)
                    / sum_j (m_j/rho_j)(x_j - x_i) dW_ij/dx_i   (corrected: exact for linear lam)
    bernoulli_pass: dlam_i/dt = v_i^2/2 - (w(rho_i) - w(rho_ref))                (Bernoulli along
                    the particle, which moves with dx_i/dt = v_i: the dlam / dv constraints)

    eps = K rho^(gamma-1)/(gamma-1) (P = K rho^gamma); w = d(rho eps)/drho is taken by SymPy.
    The constant w(rho_ref) is a gauge choice (lam -> lam + f(t) changes nothing).
    """
    from lagrange2c.front.exprparse import exact_number
    from lagrange2c.front.kernels import make_kernel, pieces
    from lagrange2c.ir.equations import Array, Assignment, Equations, Pass
    from lagrange2c.ir.pairs import RINV, KernelDF, KernelF, particle, separation
    from lagrange2c.ir.pairs import R as RPAIR

    kern = make_kernel(1, name=kernel)
    g, Kp = exact_number(gamma, key="gamma"), exact_number(K, key="K")  # no sympify of input
    rho_i = particle("rho", "i")
    eps = Kp * rho_i ** (g - 1) / (g - 1)
    w = sp.diff(rho_i * eps, rho_i)
    pressure = sp.simplify(rho_i**2 * sp.diff(eps, rho_i))
    c_s = sp.sqrt(sp.simplify(sp.diff(pressure, rho_i)))
    h_i, m_j, rho_j = particle("h", "i"), particle("m", "j"), particle("rho", "j")
    lam_i, lam_j = particle("lam", "i"), particle("lam", "j")
    dx = separation("x")
    w_ij = kern.sigma * KernelF(RPAIR / h_i) / h_i
    dw_dxi = kern.sigma * KernelDF(RPAIR / h_i) / h_i**2 * dx * RINV
    rho_sum, grad_sum, norm_sum = sp.symbols("rho_sum grad_sum norm_sum", real=True)
    density = Pass(name="density_pass", doc="rho_i = sum_j m_j W(r_ij, h_i) (seed eq. 16)",
                   neighbours="gather", sums=(Assignment(rho_sum, m_j * w_ij),),
                   after=(Assignment(rho_i, rho_sum),))
    sums = [Assignment(grad_sum, m_j / rho_j * (lam_j - lam_i) * dw_dxi)]
    v_expr = grad_sum
    if corrected:
        sums.append(Assignment(norm_sum, -m_j / rho_j * dx * dw_dxi))
        v_expr = grad_sum / norm_sum
    gradient = Pass(name="gradient_pass",
                    doc="v_i = SPH gradient of the potential lam (delta v: v = d lam/dx)"
                        + (", normalised to be exact for linear lam" if corrected else ""),
                    neighbours="gather", skip_self=True, sums=tuple(sums),
                    after=(Assignment(particle("vpot", "i"), v_expr),))
    v_i = particle("vpot", "i")
    w_ref = w.subs(rho_i, exact_number(rho_ref, key="rho_ref"))
    bernoulli = Pass(name="bernoulli_pass",
                     doc="dlam_i/dt = v_i^2/2 - (w(rho_i) - w(rho_ref)), Bernoulli along the particle",
                     neighbours=None,
                     after=(Assignment(particle("dlam_dt", "i"), v_i**2 / 2 - (w - w_ref)),
                            Assignment(particle("pressure", "i"), pressure),
                            Assignment(particle("sound_speed", "i"), c_s),
                            Assignment(particle("u", "i"), eps)))
    arrays = (Array("x", "input", "position"), Array("m", "input", "particle mass"),
              Array("h", "input", "smoothing length"),
              Array("lam", "input", "velocity potential lambda_i (the multiplier)"),
              Array("rho", "output", "density, sum_j m_j W(r_ij, h_i)"),
              Array("vpot", "output", "velocity v_i = d lambda/dx at particle i"),
              Array("dlam_dt", "output", "Bernoulli rate d lambda_i/dt along the particle"),
              Array("pressure", "output", "pressure K rho^gamma"),
              Array("sound_speed", "output", "sqrt(dP/drho)"),
              Array("u", "output", "specific internal energy eps(rho)"))
    lower, upper = box
    return Equations(name=name, dimension=1, arrays=arrays,
                     passes=(density, gradient, bernoulli),
                     kernel_pieces=tuple(pieces(kern)), kernel_support=kern.support,
                     periodic=(True,), box_lower=(float(lower),),
                     box_size=(float(upper - lower),),
                     info=(("spec", "lagrange2c.studies.beyond (seed section 5)"),
                           ("kernel", kern.description)))


@lru_cache(maxsize=None)
def compile_potential_flow(**kw):
    """optimise -> emit -> build (cached on disk like every model) -> CompiledModel."""
    from lagrange2c.emit.codegen import emit
    from lagrange2c.optimise.passes import optimise
    from lagrange2c.run.jit import BuildOptions, build
    from lagrange2c.run.runtime import CompiledModel

    eqs = optimise(potential_flow_equations(**kw))
    src = emit(eqs)
    lib = build(eqs.name, src.files(), src.cdef, BuildOptions(), main=f"{eqs.name}.c")
    return CompiledModel(eqs, lib)


class PotentialFlow1D:
    """Particles x_i with potentials lam_i: dx_i/dt = v_i, dlam_i/dt = v_i^2/2 - w(rho_i).

    Classical RK4 in Python, one call of the compiled C per stage; dt = cfl h / (c + |v|).
    ``eta``: if set, h_i = eta m_i / rho_i after each step (lagged adaptive smoothing).
    """

    def __init__(self, compiled, x, lam, m, h, eta=None, threads=1):
        self.c = compiled
        eqs = compiled.equations
        self.lower, self.size = eqs.box_lower[0], eqs.box_size[0]
        self.x = np.asarray(x, dtype=float).reshape(-1).copy()
        self.lam = np.asarray(lam, dtype=float).copy()
        self.m = np.asarray(m, dtype=float).copy()
        self.h = np.asarray(h, dtype=float).copy()
        self.eta, self.threads = eta, threads
        self.t, self.steps, self.evaluations = 0.0, 0, 0
        self.out = self.rates(self.x, self.lam)

    def wrap(self, x):
        return self.lower + np.mod(x - self.lower, self.size)

    def rates(self, x, lam):
        from lagrange2c.run.runtime import particle_state

        cols = particle_state(self.c.equations, self.wrap(x)[:, None], np.zeros((len(x), 1)),
                              self.m, self.h, {"lam": lam})
        cols.pop("vx")  # the scheme has no particle velocity of its own: it is v_i = grad lam
        self.evaluations += 1
        return self.c.evaluate_columns(cols, threads=self.threads)

    def step(self, dt):
        x, lam = self.x, self.lam
        k1 = self.out
        k2 = self.rates(x + dt / 2 * k1["vpot"], lam + dt / 2 * k1["dlam_dt"])
        k3 = self.rates(x + dt / 2 * k2["vpot"], lam + dt / 2 * k2["dlam_dt"])
        k4 = self.rates(x + dt * k3["vpot"], lam + dt * k3["dlam_dt"])
        self.x = self.wrap(x + dt / 6 * (k1["vpot"] + 2 * k2["vpot"] + 2 * k3["vpot"] + k4["vpot"]))
        self.lam = lam + dt / 6 * (k1["dlam_dt"] + 2 * k2["dlam_dt"] + 2 * k3["dlam_dt"]
                                   + k4["dlam_dt"])
        self.t += dt
        self.steps += 1
        if self.eta is not None:
            self.h = self.eta * self.m / k4["rho"]
        self.out = self.rates(self.x, self.lam)

    def timestep(self, cfl):
        o = self.out
        return cfl * float(np.min(self.h / (o["sound_speed"] + np.abs(o["vpot"]))))

    def run(self, t_end, cfl=0.3, max_steps=10**7, dt_min=None):
        dt_min = 1e-6 * t_end if dt_min is None else dt_min
        while self.t < t_end * (1 - 1e-12) and self.steps < max_steps:
            dt = min(self.timestep(cfl), t_end - self.t)
            if dt < dt_min and t_end - self.t > dt_min:
                raise FloatingPointError(f"time step collapsed (dt = {dt:.3g}) at t = {self.t:.4g}: "
                                         f"particles have clumped, max rho = "
                                         f"{self.out['rho'].max():.3g}")
            self.step(dt)
            if not np.all(np.isfinite(self.lam)):
                raise FloatingPointError(f"potential-flow run blew up at t = {self.t:.4g}")
        return self

    def energy(self):
        o = self.out
        return float(np.sum(self.m * (o["vpot"] ** 2 / 2 + o["u"])))

    def snapshot(self):
        o = self.out
        return {"x": self.x[:, None].copy(), "v": o["vpot"][:, None].copy(), "rho": o["rho"].copy(),
                "pressure": o["pressure"].copy(), "m": self.m.copy(), "h": self.h.copy(),
                "lam": self.lam.copy(), "t": self.t}


# ---------------------------------------------------------------------------------------
# test problems: the 1D sound wave and a shock tube, for both schemes
GAMMA_WAVE, AMPLITUDE, WAVENUMBER = 5 / 3, 1e-4, 2 * math.pi

SOUND_1D = """
name = "beyond_wave_monaghan"
dimension = 1
[lagrangian]
density = "rho*v2/2 - rho*u"
[lagrangian.definitions]
u = "rho**(gamma - 1)/(gamma*(gamma - 1))"
[parameters]
gamma = 1.6666666666666667
[kernel]
name = "quintic_spline"
[box]
size = [1.0]
periodic = true
"""


def wave_initial(n):
    """Lattice displaced by the eigenmode (rho = 1 + A sin kx to first order), h = dx."""
    dx = 1.0 / n
    x0 = (np.arange(n) + 0.5) * dx
    x = np.mod(x0 + AMPLITUDE / WAVENUMBER * np.cos(WAVENUMBER * x0), 1.0)
    return dict(x=x[:, None], v=(AMPLITUDE * np.sin(WAVENUMBER * x))[:, None],
                m=np.full(n, dx), h=np.full(n, dx))


def wave_exact(x, t):
    from lagrange2c.simulate.exact.sound_wave import solution

    return solution(np.asarray(x).reshape(-1), t, 1.0, 1.0 / GAMMA_WAVE, GAMMA_WAVE,
                    AMPLITUDE, 2 * math.pi / WAVENUMBER)


def phase_error(x, v, t):
    """Relative phase error of a travelling wave: fit v = a sin kx + b cos kx."""
    x = np.asarray(x).reshape(-1)
    M = np.stack([np.sin(WAVENUMBER * x), np.cos(WAVENUMBER * x)], axis=1)
    (a, b), *_ = np.linalg.lstsq(M, np.asarray(v).reshape(-1), rcond=None)
    theta = math.atan2(-b, a)  # v = |A| sin(k x - theta)
    expected = WAVENUMBER * 1.0 * t
    delta = math.remainder(theta - expected, 2 * math.pi)
    return delta / expected, math.hypot(a, b) / AMPLITUDE


def wave_scene():
    from lagrange2c.front.spec import loads_spec
    from lagrange2c.simulate.scenes.base import Scene

    def exact(s):
        e = wave_exact(s["x"][:, 0], s["t"])
        return {"rho": e["rho"], "vx": e["v"]}

    name = "beyond_wave_monaghan"  # the model: the spec text above, as a file would give it
    return Scene(name=name, description="1D sound wave, Monaghan recipe",
                 model=loads_spec(SOUND_1D, source=f"<scene {name}>"), t_end=1.0,
                 initial=wave_initial, default_n=64, dimension=1, exact=exact, n_outputs=1)


def run_wave_potential(n, t_end=1.0, cfl=0.3, corrected=True):
    s0 = wave_initial(n)
    x = s0["x"][:, 0]
    lam = -AMPLITUDE / WAVENUMBER * np.cos(WAVENUMBER * x)  # v = d lam/dx = A sin kx
    comp = compile_potential_flow(name="beyond_wave_potential" + ("" if corrected else "_raw"),
                                  gamma=GAMMA_WAVE, K=1 / GAMMA_WAVE, rho_ref=1.0,
                                  box=(0.0, 1.0), corrected=corrected)
    sim = PotentialFlow1D(comp, x, lam, s0["m"], s0["h"])
    # the discrete gradient of the exact potential has amplitude A (1 - O(k^2 h^2)): scale lam
    # so the initial velocity is the exact one, as the Monaghan run is given it
    amp = np.dot(sim.out["vpot"], np.sin(WAVENUMBER * x)) / np.dot(np.sin(WAVENUMBER * x),
                                                                   np.sin(WAVENUMBER * x))
    sim = PotentialFlow1D(comp, x, lam * AMPLITUDE / amp, s0["m"], s0["h"])
    e0 = sim.energy()
    wall0 = time.perf_counter()
    sim.run(t_end, cfl)
    wall = time.perf_counter() - wall0
    snap = sim.snapshot()
    ex = wave_exact(snap["x"], t_end)
    rel_phase, amp = phase_error(snap["x"], snap["v"], t_end)
    return {"scheme": "potential", "n": n, "wall_seconds": wall, "steps": sim.steps,
            "vx_l1": float(np.mean(np.abs(snap["v"][:, 0] - ex["v"]))),
            "rho_l1": float(np.mean(np.abs(snap["rho"] - ex["rho"]))),
            "phase_rel_error": rel_phase, "amplitude_ratio": amp,
            "energy_rel_error": abs(sim.energy() - e0) / abs(e0), "_snap": snap}


def run_wave_monaghan(n, t_end=1.0):
    from lagrange2c.simulate.driver import run_scene

    s = run_scene(wave_scene(), n=n, write_files=False, t_end=t_end, threads=1)
    snap = s["_snapshots"][-1]
    rel_phase, amp = phase_error(snap["x"], snap["v"], t_end)
    return {"scheme": "monaghan", "n": n, "wall_seconds": s["wall_seconds"], "steps": s["steps"],
            "vx_l1": s["errors"]["vx_l1"], "rho_l1": s["errors"]["rho_l1"],
            "phase_rel_error": rel_phase, "amplitude_ratio": amp,
            "energy_rel_error": s["energy_rel_error"], "_snap": snap}


# isentropic shock tube: Sod's densities, P = rho^1.4 on both sides (the potential scheme is
# barotropic: it cannot hold Sod's entropy jump); exact solution: the ideal-gas Riemann solver
GAMMA_SOD = 1.4
SOD_LEFT = (1.0, 0.0, 1.0)
SOD_RIGHT = (0.125, 0.0, 0.125**GAMMA_SOD)
SOD_T, SOD_WINDOW = 0.2, 0.4


def sod_initial(n):
    """Periodic [-1, 1), dense [-1, 0), equal masses (spacing ratio 8), h = local dx."""
    n = 4 * max(1, -(-n // 4))
    dx_l = 0.5 / n
    x = np.concatenate([-1.0 + (np.arange(2 * n) + 0.5) * dx_l,
                        (np.arange(n // 4) + 0.5) * 8 * dx_l])
    dense = x < 0
    m = np.full(len(x), SOD_LEFT[0] * dx_l)
    h = np.where(dense, dx_l, 8 * dx_l)
    return dict(x=x[:, None], v=np.zeros((len(x), 1)), m=m, h=h)


def sod_exact(x, t):
    from lagrange2c.simulate.exact import riemann

    x = np.asarray(x, dtype=float).reshape(-1)
    inner = riemann.solve(SOD_LEFT, SOD_RIGHT, GAMMA_SOD, x, t, x0=0.0)
    outer = riemann.solve(SOD_RIGHT, SOD_LEFT, GAMMA_SOD, np.where(x < 0, x + 2.0, x), t, x0=1.0)
    mid = np.abs(x) <= 0.5
    return {k: np.where(mid, inner[k], outer[k]) for k in ("rho", "u", "p")}


def _sod_errors(snap):
    x = np.asarray(snap["x"])[:, 0]
    e = sod_exact(x, float(snap["t"]))
    win = np.abs(x) <= SOD_WINDOW
    v = np.asarray(snap["v"])[:, 0]
    return {"rho_l1": float(np.mean(np.abs(snap["rho"][win] - e["rho"][win]))),
            "vx_l1": float(np.mean(np.abs(v[win] - e["u"][win]))),
            "pressure_l1": float(np.mean(np.abs(snap["pressure"][win] - e["p"][win])))}


def sod_scene(viscosity=True):
    from lagrange2c.front.builder import SpecBuilder
    from lagrange2c.simulate.scenes.base import Scene

    model = SpecBuilder("beyond_sod_monaghan", 1, "rho*v2/2 - rho*u",
                        {"u": "K*rho**(gamma - 1)/(gamma - 1)"}, {"K": 1.0, "gamma": GAMMA_SOD},
                        "quintic_spline", smoothing="adaptive", eta=1.0,
                        box=([-1.0], [2.0], True))
    diss = {"viscosity": {"alpha": 1.0, "beta": 2.0}} if viscosity else {}
    return Scene(name="beyond_sod_monaghan", description="isentropic Sod, Monaghan recipe",
                 model=model, t_end=SOD_T, initial=sod_initial, default_n=200,
                 dimension=1, dissipation=diss, n_outputs=1)


def run_sod_potential(n, t_end=SOD_T, cfl=0.3):
    s0 = sod_initial(n)
    comp = compile_potential_flow(name="beyond_sod_potential", gamma=GAMMA_SOD, K=1.0,
                                  rho_ref=1.0, box=(-1.0, 1.0), corrected=True)
    sim = PotentialFlow1D(comp, s0["x"][:, 0], np.zeros(len(s0["m"])), s0["m"], s0["h"], eta=1.0)
    wall0 = time.perf_counter()
    failed = None
    try:
        sim.run(t_end, cfl)
    except FloatingPointError as exc:
        failed = str(exc)
        bad_x = float(sim.x[np.argmax(sim.out["rho"])])
    wall = time.perf_counter() - wall0
    snap = sim.snapshot()
    x = snap["x"][:, 0]
    gaps = np.diff(x)  # particles start ordered by index; a negative gap is an overtaking
    crossings = int(np.sum((gaps < 0) & (np.abs(gaps) < 1.0)))
    out = {"scheme": "potential", "n": n, "particles": len(x), "wall_seconds": wall,
           "steps": sim.steps, **_sod_errors(snap), "_snap": snap,
           "order_changes": crossings}
    if failed:
        out.update(failed=failed, t_failed=sim.t, x_failed=bad_x)
    return out


def run_sod_monaghan(n, viscosity=True, t_end=SOD_T):
    from lagrange2c.simulate.driver import run_scene

    s = run_scene(sod_scene(viscosity), n=n, write_files=False, threads=1, t_end=t_end)
    snap = s["_snapshots"][-1]
    out = {"scheme": "monaghan" + ("+AV" if viscosity else ""), "n": n,
           "particles": len(snap["m"]), "wall_seconds": s["wall_seconds"], "steps": s["steps"],
           **_sod_errors(snap), "_snap": snap}
    if "failed" in s:
        out["failed"] = s["failed"]
    return out


# ---------------------------------------------------------------------------------------
# the comparison: python -m lagrange2c.studies.beyond_compare --compare
WAVE_NS = (32, 64, 128)
SOD_NS = (100, 200, 400)


