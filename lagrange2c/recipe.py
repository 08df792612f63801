"""Stage 1: the Monaghan recipe, continuum density -> discrete Lagrangian (seed §3-4).

L = sum_i (m_i / rho_i) * Lagr(rho_i, v_i, r_i) with the gather interpolant
rho_i = sum_j m_j W(|r_i - r_j|, h_i) (seed eq. 16 with nu_j = m_j).

Per-particle quantities are symbols named ``<array>_i`` / ``<array>_j``; the
pair separation is ``r_i - r_j`` and the distance the function :class:`PairDistance`,
so SymPy's own differentiation produces the kernel gradients.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from . import symbols as S
from .ir import ModelSpec


class KernelF(sp.Function):
    """Kernel shape function f(q); its derivatives are KernelDF, KernelD2F."""

    nargs = 1

    def fdiff(self, argindex=1):
        return KernelDF(self.args[0])

    def _latex(self, printer):
        return rf"f\left({printer._print(self.args[0])}\right)"


class KernelDF(sp.Function):
    nargs = 1

    def fdiff(self, argindex=1):
        return KernelD2F(self.args[0])

    def _latex(self, printer):
        return rf"f'\left({printer._print(self.args[0])}\right)"


class KernelD2F(sp.Function):
    nargs = 1

    def _latex(self, printer):
        return rf"f''\left({printer._print(self.args[0])}\right)"


class PairDistance(sp.Function):
    """|r_i - r_j| as a function of the separation components (dx, dy, dz)."""

    is_positive = True

    def fdiff(self, argindex=1):
        return self.args[argindex - 1] / self

    def _latex(self, printer):
        return r"\left|\mathbf{r}_i - \mathbf{r}_j\right|"


POSITIVE = {"rho", "m", "h"}


def particle(name, side):
    """The symbol of per-particle quantity ``name`` at particle ``side`` ('i' or 'j')."""
    if name in POSITIVE:
        return sp.Symbol(f"{name}_{side}", positive=True)
    return sp.Symbol(f"{name}_{side}", real=True)


#: Pair-level symbols used by the generated pair loops.
R = sp.Symbol("r", positive=True)
RINV = sp.Symbol("rinv", nonnegative=True)  # 1/r, and 0 for coincident particles
#: In 1D, dx/r is the sign of dx (0 for coincident particles): no sqrt, no division.
SIGN_DX = sp.Symbol("sign_dx", real=True)


def separation(axis):
    return sp.Symbol("d" + axis, real=True)


@dataclass(frozen=True)
class DiscreteLagrangian:
    """L = sum_i particle_lagrangian(i) with rho_i = sum_j density_summand(i, j)."""

    spec: ModelSpec
    particle_lagrangian: sp.Expr  # Lambda_i in particle-i symbols (parameters folded)
    density_summand: sp.Expr  # S(i, j) = m_j W(|r_i - r_j|, h_i), in i/j symbols
    kernel_w: sp.Expr  # W(r, h) with abstract KernelF, in symbols R and h_i

    @property
    def dimension(self):
        return self.spec.dimension



def swap_particles(expr):
    """Exchange the roles of particles i and j in an expression."""
    names = {s.name.rsplit("_", 1)[0] for s in expr.free_symbols
             if s.name.endswith(("_i", "_j"))}
    mapping = {}
    for n in names:
        mapping[particle(n, "i")] = particle(n, "j")
        mapping[particle(n, "j")] = particle(n, "i")
    return expr.xreplace(mapping)


def self_term(expr):
    """A pair-form expression at j = i, as the C evaluates it: j's values are i's, zero
    separation, r = 0 and rinv = 0."""
    same = {s: particle(s.name[:-2], "i") for s in expr.free_symbols if s.name.endswith("_j")}
    zero = {separation(a): 0 for a in "xyz"} | {R: 0, RINV: 0}
    return expr.xreplace(same).xreplace(zero)


def kernel_w(spec, h):
    """W(r, h) = sigma f(r/h)/h^d with f abstract (KernelF), r the symbol R."""
    return spec.kernel.sigma * KernelF(R / h) / h ** spec.dimension


def particle_substitution(spec, side="i"):
    """Continuum symbol -> per-particle symbol, for the Monaghan transcription."""
    mapping = {S.RHO: particle("rho", side),
               S.V2: sum(particle("v" + a, side) ** 2 for a in S.axes(spec.dimension))}
    for a in S.axes(spec.dimension):
        mapping[S.coordinate(a)] = particle(a, side)
        mapping[S.velocity(a)] = particle("v" + a, side)
    for f in spec.fields:
        mapping[S.particle_field(f)] = particle(f, side)
    return mapping


def discretise(spec: ModelSpec, fold_parameters=True) -> DiscreteLagrangian:
    density = spec.expanded_density(fold_parameters=fold_parameters)
    lagr_i = particle("m", "i") / particle("rho", "i") * density.xreplace(
        particle_substitution(spec, "i"))
    axes = S.axes(spec.dimension)
    distance = PairDistance(*[particle(a, "i") - particle(a, "j") for a in axes])
    w = kernel_w(spec, particle("h", "i"))
    summand = particle("m", "j") * w.xreplace({R: distance})
    if spec.weight is not None:  # rho_i = sum_j m_j w_j W_ij
        summand *= spec.expanded_weight(fold_parameters).xreplace(particle_substitution(spec, "j"))
    return DiscreteLagrangian(spec=spec, particle_lagrangian=lagr_i,
                              density_summand=summand, kernel_w=w)
