"""Artificial dissipation, only for scenes that ask for it.

Viscosity comes from a Rayleigh dissipation function, differentiated by SymPy
like the Lagrangian: for each pair with approach speed w = v_ij . r_ij/r < 0,

    D_ij = kappa_ij w^2 / 2,  kappa_ij = -alpha m_i m_j v_sig dW_ij/dr / rho_ij  (>= 0),

with v_sig = c_i + c_j - beta w (Monaghan 1997), dW_ij the mean of the two
kernels, rho_ij the mean density; v_sig is held fixed in the differentiation,
as usual.  The friction force is F_i = -dD/dv_i and the dissipated power
w dD/dw (= 2 D) heats both particles equally, so total energy is conserved.
Conductivity (Price 2008) moves u between particles at v_sig = sqrt(|P_i - P_j|/rho_ij)
(``signal = "pressure"``, the default) or at the pair's approach speed |v_ij . r_ij|/r
(``signal = "approach"``, Wadsley, Veeravalli & Couchman 2008; Phantom's choice with
gravity, where a pressure jump in hydrostatic balance must not conduct).  On Sod (n = 400,
Wendland C4, eta 1, switch) the approach speed gives rho 2.67e-3 against 3.01e-3 but P
3.15e-3 against 2.86e-3 (the contact's pressure blip stays): not the default.

With a weighted interpolant (``[lagrangian] weight``, rho_i = sum_j m_j w_j W_ij) the
pair density rho_ij is the mean of the mass densities rho_i / w_i, not of the
weighted sums (see :func:`mass_density`).  Where the heat goes into a field the
weight depends on (pressure-entropy SPH: w = A^(1/gamma)), the rate of that field
comes from the total energy's derivative in it, neighbours included
(``variation.HeatBalance``), so the heating still conserves total energy.
"""

from __future__ import annotations

import sympy as sp

from lagrange2c.derive.recipe import kernel_w, particle_substitution
from lagrange2c.ir import symbols as S
from lagrange2c.ir.equations import Array, Assignment, Pass
from lagrange2c.ir.pairs import RINV, R, particle, separation

#: the conductivity's signal speeds ([dissipation.conductivity] signal)
CONDUCTIVITY_SIGNALS = ("pressure", "approach")
#: what the viscosity and the conductivity act on ([dissipation.viscosity] reconstruction):
#: the pair's differences as they are, or reconstructed to the pair's midpoint with van
#: Leer's limiter (Rosswog 2020) or with minmod (the smaller of the two slopes)
RECONSTRUCTIONS = ("none", "limited_linear", "limited_minmod")
#: what scales the viscosity down in shear flow ([dissipation.viscosity] shear_limiter)
SHEAR_LIMITERS = ("none", "balsara")
#: Balsara's (1995) floor, eps c/h in the factor's denominator (keeps it finite at rest)
BALSARA_EPSILON = sp.Rational(1, 10000)


def _mean_kernel_derivative(spec):
    w_i = kernel_w(spec, particle("h", "i"))
    w_j = kernel_w(spec, particle("h", "j"))
    return (sp.diff(w_i, R) + sp.diff(w_j, R)) / 2


def mass_density(spec, side):
    """rho / w, the mass density of a particle: m_i over its volume m_i w_i / rho_i.

    Unweighted (w = 1) it is the summed density.  With a weight, rho carries the
    units of w (pressure-entropy SPH: y = sum_j m_j A_j^(1/gamma) W_ij = P^(1/gamma)),
    so the weighted sum cannot stand in the viscosity's pair density; y_i / w_i is
    the density that h_i = eta (m_i w_i / y_i)^(1/d) and the sound speed
    c^2 = w dP/dy (= gamma P / (y / w) for an ideal gas) already use, so v_sig and
    rho_ij belong together.  Hopkins (2013) takes the ordinary summed mass density
    in the dissipation; y_i / w_i is also a mass density (for PE SPH: (P_i/A_i)^(1/gamma),
    the particle's own density at the smoothed pressure, sharp at a contact where the
    summed one is smeared) and needs no extra sum.
    """
    w = spec.expanded_weight().xreplace(particle_substitution(spec, side))
    return particle("rho", side) / w


def _cullen_dehnen(diss):
    return diss.switch_alpha_min is not None and diss.switch_kind == "cullen_dehnen"


def _reconstructed(diss):
    """The quantities whose gradients the reconstruction (or the shear limiter, or
    Cullen & Dehnen's switch) needs (v, u), in that order."""
    out = []
    if diss.viscosity_alpha is not None and (diss.viscosity_reconstruction != "none"
                                             or diss.viscosity_shear_limiter != "none"
                                             or _cullen_dehnen(diss)):
        out.append("v")
    if diss.conductivity_alpha is not None and diss.conductivity_reconstruction != "none":
        out.append("u")
    return out


def _gradient_names(spec, quantity):
    """{(component, axis): array name} of the gradient of v (a tensor) or u."""
    axes = S.axes(spec.dimension)
    comps = [("v" + a) for a in axes] if quantity == "v" else ["u"]
    return {(c, b): f"grad_{c}_{b}" for c in comps for b in axes}


def _balsara(diss):
    return diss.viscosity_alpha is not None and diss.viscosity_shear_limiter == "balsara"


def gradient_arrays(spec, diss):
    """The work arrays of the reconstruction's gradients (none without it) and of the
    shear limiter's factor."""
    grads = tuple(Array(name, "work", f"d{c}/d{b}, linearly exact SPH estimate")
                  for q in _reconstructed(diss)
                  for (c, b), name in _gradient_names(spec, q).items())
    return grads + ((Array("balsara", "work", "Balsara factor |div v|/(|div v| + |curl v| + "
                                              "eps c/h)"),) if _balsara(diss) else ())


def balsara_factor(spec, grad):
    """Balsara (1995): |div v| / (|div v| + |curl v| + eps c/h) from the velocity gradient
    grad[(component, axis)]: 1 in pure compression, 0 in pure shear or rotation (Gresho),
    so the viscosity, which a shock needs, stays off in a vortex (Cullen & Dehnen 2010
    measure it on Gresho).  |curl v| of the full tensor in 3D, of its z component in 2D,
    none in 1D (there the factor is 1 wherever the flow moves)."""
    axes = S.axes(spec.dimension)
    div = sum(grad["v" + a, a] for a in axes)
    pairs = [(a, b) for k, a in enumerate(axes) for b in axes[k + 1:]]
    curl = sp.sqrt(sum((grad["v" + b, a] - grad["v" + a, b]) ** 2 for a, b in pairs))
    floor = BALSARA_EPSILON * particle("sound_speed", "i") / particle("h", "i")
    return sp.Abs(div) / (sp.Abs(div) + curl + floor)


def _moment_inverse(spec, sums):
    """C_i, the inverse of sum_j V_j (r_j - r_i) (x) grad W_ij(h_i), its sums appended to
    ``sums``; with it grad f_i = [sum_j V_j (f_j - f_i) grad W_ij] C_i is exact for a
    linear f on any particle set.  Also returns V_j and grad_i W_ij by axis."""
    d = spec.dimension
    axes = S.axes(d)
    vol_j = particle("m", "j") / mass_density(spec, "j")
    dw = sp.diff(kernel_w(spec, particle("h", "i")), R)
    grad_w = {b: separation(b) * RINV * dw for b in axes}  # grad_i W_ij(h_i), sep = r_i - r_j
    moment = sp.zeros(d, d)
    for c, a in enumerate(axes):
        for k, b in enumerate(axes):
            acc = sp.Symbol(f"moment_{a}_{b}_sum", real=True)
            sums.append(Assignment(acc, -vol_j * separation(a) * grad_w[b]))
            moment[c, k] = acc
    inverse = moment.inv() if d > 1 else sp.Matrix([[1 / moment[0, 0]]])
    return inverse, vol_j, grad_w


def _linear_gradient(spec, comp, sums, inverse, vol_j, grad_w):
    """{axis: d<comp>/d<axis> at i}, the linearly exact estimate, its sums appended."""
    axes = S.axes(spec.dimension)
    raw = []
    for b in axes:
        acc = sp.Symbol(f"grad_{comp}_{b}_sum", real=True)
        sums.append(Assignment(acc, vol_j * (particle(comp, "j") - particle(comp, "i")) * grad_w[b]))
        raw.append(acc)
    return {b: sum(raw[c] * inverse[c, k] for c in range(len(axes))) for k, b in enumerate(axes)}


def gradient_pass(spec, diss):
    """Linearly exact gradients of v and u (where reconstructed), or None.

    grad f_i = [sum_j V_j (f_j - f_i) grad W_ij] C_i with C_i the inverse of the matrix
    sum_j V_j (r_j - r_i) (x) grad W_ij (V_j = m_j / mass density): exact for a linear
    field on any particle set, so a linear flow reconstructs to zero difference.
    """
    quantities = _reconstructed(diss)
    if not quantities:
        return None
    sums, after = [], []
    inverse, vol_j, grad_w = _moment_inverse(spec, sums)
    grad_v = {}
    for q in quantities:
        names = _gradient_names(spec, q)
        for comp in dict.fromkeys(c for c, _ in names):
            for b, value in _linear_gradient(spec, comp, sums, inverse, vol_j, grad_w).items():
                after.append(Assignment(particle(names[comp, b], "i"), value))
                if q == "v":
                    grad_v[comp, b] = value
    if _balsara(diss):
        after.append(Assignment(particle("balsara", "i"), balsara_factor(spec, grad_v)))
    return Pass(name="gradient_pass",
                doc="linearly exact gradients of what the dissipation reconstructs",
                neighbours="gather", skip_self=True, sums=tuple(sums), after=tuple(after))


def limited_slope(s_i, s_j, limiter="limited_linear"):
    """The limited slope of a pair from the slopes s_i, s_j of its two particles (the change
    of f over r_ij by each one's gradient): 0 where they differ in sign (an extremum, a
    shock's front), else van Leer's harmonic mean Phi_ij (s_i + s_j) / 2 = 2 s_i s_j /
    (s_i + s_j), Phi_ij = 4 s_i s_j / (s_i + s_j)^2 (Rosswog 2020), or minmod's smaller of
    the two (``"limited_minmod"``; at most the harmonic mean, so the more dissipative)."""
    if limiter == "limited_minmod":
        return sp.Max(0, sp.Min(s_i, s_j)) + sp.Min(0, sp.Max(s_i, s_j))
    if limiter != "limited_linear":
        raise ValueError(f"no limiter {limiter!r}; use one of {RECONSTRUCTIONS[1:]}")
    phi = sp.Max(0, 4 * s_i * s_j / sp.Max((s_i + s_j) ** 2, sp.Float(1e-300)))
    return phi * (s_i + s_j) / 2


def limited_midpoint_difference(spec, quantity, diff, limiter="limited_linear"):
    """(a pair difference f_i - f_j reconstructed to the midpoint, limited).

    f_i - f_j - (the limited slope of s_i, s_j: :func:`limited_slope`) with the slopes
    s = r_ij . grad f . r_ij (along r_ij / r for v; r_ij = r_i - r_j): where the two slopes
    agree (smooth flow) the difference is second order, where they differ in sign (an
    extremum) it is the plain one (a shock keeps its full dissipation).  Then clipped to
    lie between 0 and the plain difference, so the dissipation only ever weakens and
    keeps its sign (positive heating, no anti-diffusion).
    """
    axes = S.axes(spec.dimension)
    names = _gradient_names(spec, quantity)
    comps = dict.fromkeys(c for c, _ in names)
    unit = {a: separation(a) * RINV for a in axes}

    def slope(side):  # grad f_side . r_ij, along r_ij / r for v (c[1:]: vx -> x)
        return sum((unit[c[1:]] if quantity == "v" else 1) * particle(names[c, b], side)
                   * separation(b) for c in comps for b in axes)
    star = diff - limited_slope(slope("i"), slope("j"), limiter)
    return sp.Max(sp.Min(star, sp.Max(diff, 0)), sp.Min(diff, 0))


def dissipation_pass(spec, diss, variation_to_pair_form, balance=None):
    """The pair pass of friction forces, heating and the largest signal speed.

    ``balance`` (a ``variation.HeatBalance``): also sum the neighbours' part of
    dE/dA_i for a heat field the interpolant's weight depends on.
    """
    d = spec.dimension
    axes = S.axes(d)
    i, j = "i", "j"
    m_i, m_j = particle("m", i), particle("m", j)
    rho_bar = (mass_density(spec, i) + mass_density(spec, j)) / 2
    dW = _mean_kernel_derivative(spec)
    v_rel = [particle("v" + a, i) - particle("v" + a, j) for a in axes]
    w = sum(separation(a) * dv for a, dv in zip(axes, v_rel)) * RINV  # approach speed
    w_neg, vsig = sp.Symbol("w_approach", real=True), sp.Symbol("vsig_ij", positive=True)
    alpha = (particle("alpha", i) + particle("alpha", j)) / 2 if diss.switch_alpha_min is not None \
        else diss.viscosity_alpha
    sums, maxima, pair, after = [], [], [], []
    pair.append(Assignment(w_neg, sp.Min(w, 0)))
    pair.append(Assignment(vsig, particle("sound_speed", i) + particle("sound_speed", j)
                           - diss.viscosity_beta * w_neg))
    maxima.append(Assignment(sp.Symbol("vsig_max_acc", real=True), vsig))
    heat = sp.Integer(0)
    if _balsara(diss):
        alpha = alpha * (particle("balsara", i) + particle("balsara", j)) / 2
    if diss.viscosity_alpha is not None:
        kappa = -alpha * m_i * m_j * vsig * dW / rho_bar
        # limited reconstruction: kappa scaled by lam = w_eff / w_neg in [0, 1], held fixed
        # like v_sig, so D stays a Rayleigh function of w and heats by w dD/dw >= 0
        lam = sp.Symbol("lam", positive=True)
        D = kappa * lam * w_neg**2 / 2  # Rayleigh dissipation function of the pair
        dD_dw = sp.diff(D, w_neg)
        if diss.viscosity_reconstruction == "none":
            dD_dw = dD_dw.subs(lam, 1)
        else:
            w_eff = sp.Symbol("w_limited", real=True)  # between w_neg and 0
            pair.append(Assignment(w_eff, sp.Min(0, limited_midpoint_difference(
                spec, "v", w, diss.viscosity_reconstruction))))
            dD_dw = sp.expand(dD_dw.subs(lam, w_eff / w_neg))
        for a, dv in zip(axes, v_rel):
            # dD/dv_i = dD/dw * dw/dv_i (w_neg = w where it is not zero)
            dw_dv = sp.diff(w, particle("v" + a, i))
            acc = sp.Symbol(f"viscosity_{a}_sum", real=True)
            sums.append(Assignment(acc, -dD_dw * dw_dv))
            after.append(Assignment(particle(f"viscosity_force_{a}", i), acc))
        heat += w_neg * dD_dw / 2  # half of the pair's dissipated power to each particle
    if diss.conductivity_alpha is not None:
        vsig_u = sp.Abs(w) if diss.conductivity_signal == "approach" else \
            sp.sqrt(sp.Abs(particle("pressure", i) - particle("pressure", j)) / rho_bar)
        du = particle("u", i) - particle("u", j)
        if diss.conductivity_reconstruction != "none":
            du_eff = sp.Symbol("du_limited", real=True)
            pair.append(Assignment(du_eff, limited_midpoint_difference(
                spec, "u", du, diss.conductivity_reconstruction)))
            du = du_eff
        heat += diss.conductivity_alpha * m_i * m_j * vsig_u * du / rho_bar * dW
    heat_acc = sp.Symbol("heating_sum", real=True)
    sums.append(Assignment(heat_acc, heat))
    after.append(Assignment(particle("heating", i), heat_acc / m_i))
    after.append(Assignment(particle("vsig_max", i), sp.Symbol("vsig_max_acc", real=True)))
    if balance is not None:
        sums.append(balance.pair_sum)
        after.append(balance.after)
    return Pass(name="dissipation_pass",
                doc="artificial viscosity from the Rayleigh function D_ij = kappa_ij w^2/2 "
                    "(F_i = -dD/dv_i, heating w dD/dw shared), conductivity, max signal speed",
                neighbours="symmetric", skip_self=True, pair=tuple(pair), sums=tuple(sums),
                maxima=tuple(maxima), after=tuple(after))


def switch_rate(spec, diss):
    """Morris & Monaghan (1997): d alpha/dt = -(alpha - alpha_min)/tau + max(-div v, 0)(alpha_max - alpha).

    None for Cullen & Dehnen's switch, whose rate comes from :func:`switch_pass`."""
    if _cullen_dehnen(diss):
        return None
    alpha = particle("alpha", "i")
    tau = particle("h", "i") / (diss.switch_decay * particle("sound_speed", "i"))
    div_v = -particle("drho_dt", "i") / particle("rho", "i")
    return (-(alpha - diss.switch_alpha_min) / tau
            + sp.Max(-div_v, 0) * (diss.switch_alpha_max - alpha))


#: Cullen & Dehnen's (2010) decay constant l: tau = H / (2 l v_sig), 10 support radii per v_sig
CULLEN_DEHNEN_DECAY = sp.Rational(1, 20)
#: the rise to alpha_loc on tau = h / (RISE v_sig): their jump, as a rate the leapfrog kicks
#: (a step dt <= C h / v_sig with C ~ 0.3 closes ~60 % of the gap; a stable explicit rate)
CULLEN_DEHNEN_RISE = sp.Integer(2)


def cullen_dehnen_rate(spec, diss, grad_v, div_a, r_sign):
    """d alpha_i/dt of Cullen & Dehnen (2010), as assignments (locals, then dalpha_dt_i) from
    the velocity gradient grad_v[(comp, axis)], div a_i and R_i = sum_j sign(div v_j) m_j W_ij
    / sum_j m_j W_ij.

    The shock indicator A = xi max(-D(div v)/Dt, 0), D(div v)/Dt = div a - tr(grad v . grad v),
    rises before the flow converges (ahead of a shock) and not in a steady convergent flow;
    xi = |2 (1 - R)^4 div v|^2 / (|2 (1 - R)^4 div v|^2 + tr(S S^T)) (S the traceless shear)
    limits it in shear.  alpha_loc = alpha_max H^2 A / (H^2 A + c^2) (H the support radius, c
    the sound speed, as Phantom (Price et al. 2018) takes it: the pair signal speed, with its
    beta w, would cap alpha_loc at alpha_max / (1 + beta^2) in a linear compression), at
    least alpha_min; alpha rises to alpha_loc on h / (2 v_sig) and decays to it on
    H / (2 l v_sig), l = 0.05 (v_sig the largest pair signal speed)."""
    axes = S.axes(spec.dimension)
    d = spec.dimension
    div_v = sum(grad_v["v" + a, a] for a in axes)
    tr_vv = sum(grad_v["v" + a, b] * grad_v["v" + b, a] for a in axes for b in axes)
    shear = sum(((grad_v["v" + a, b] + grad_v["v" + b, a]) / 2
                 - (div_v / d if a == b else 0)) ** 2 for a in axes for b in axes)
    h, vsig = particle("h", "i"), particle("vsig_max", "i")
    support = h * spec.kernel.support
    local = {n: sp.Symbol(f"cd_{n}", real=True) for n in ("div_a", "r_sign", "compress", "indicator",
                                                           "alpha_loc")}
    floor = (BALSARA_EPSILON * vsig / h) ** 2  # (keeps xi finite at rest, as Balsara's)
    tiny = sp.Float(1e-300)
    xi = local["compress"] / sp.Max(local["compress"] + shear + floor, tiny)
    a_h2 = support**2 * local["indicator"]
    alpha = particle("alpha", "i")
    return [Assignment(local["div_a"], div_a), Assignment(local["r_sign"], r_sign),
            Assignment(local["compress"], (2 * (1 - local["r_sign"]) ** 4 * div_v) ** 2),
            Assignment(local["indicator"], xi * sp.Max(tr_vv - local["div_a"], 0)),
            Assignment(local["alpha_loc"], sp.Max(diss.switch_alpha_max * a_h2
                                                  / sp.Max(a_h2 + particle("sound_speed", "i") ** 2, tiny),
                                                  diss.switch_alpha_min)),
            Assignment(particle("dalpha_dt", "i"),
                       sp.Max(local["alpha_loc"] - alpha, 0) * CULLEN_DEHNEN_RISE * vsig / h
                       - sp.Max(alpha - local["alpha_loc"], 0) * 2 * CULLEN_DEHNEN_DECAY * vsig / support)]
def switch_pass(spec, diss):
    """Cullen & Dehnen's (2010) switch rate as a pass after the forces (it needs div a_i, from
    the accelerations of the neighbours, and R_i, from the signs of their div v), or None."""
    if diss is None or not _cullen_dehnen(diss):
        return None
    axes = S.axes(spec.dimension)
    sums = []
    inverse, vol_j, grad_w = _moment_inverse(spec, sums)
    div_a = sum(_linear_gradient(spec, "a" + a, sums, inverse, vol_j, grad_w)[a] for a in axes)
    names = _gradient_names(spec, "v")
    grad_v = {key: particle(name, "i") for key, name in names.items()}
    w_i = kernel_w(spec, particle("h", "i"))
    div_j = sum(particle(names["v" + a, a], "j") for a in axes)
    div_i = sum(grad_v["v" + a, a] for a in axes)
    signed, mass = sp.Symbol("sign_div_v_sum", real=True), sp.Symbol("mass_sum", real=True)
    sums += [Assignment(signed, particle("m", "j") * sp.sign(div_j) * w_i),
             Assignment(mass, particle("m", "j") * w_i)]
    self_w = particle("m", "i") * w_i.xreplace({R: 0})  # (the pair loop skips j = i)
    r_sign = (signed + sp.sign(div_i) * self_w) / (mass + self_w)
    return Pass(name="switch_pass",
                doc="Cullen & Dehnen (2010) switch: d alpha/dt from D(div v)/Dt = div a - tr(grad v^2)",
                neighbours="gather", skip_self=True, sums=tuple(sums),
                after=tuple(cullen_dehnen_rate(spec, diss, grad_v, div_a, r_sign)))
