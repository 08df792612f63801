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

from lagrange2c.ir import symbols as S
from lagrange2c.ir.model import ModelSpec
from lagrange2c.ir.pairs import KernelF, PairDistance, R, particle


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
