"""Linear growth rate of the Kelvin-Helmholtz instability of a smoothed shear layer
(the reference the kelvin_helmholtz scene's mode growth is compared with).

Base state: uniform pressure P0, density rho(y) and shear flow vx = U(y), vy = 0,
periodic in y on [0, 1) (both interfaces of McNally et al. 2012 at once). The
linearised compressible Euler equations for perturbations (u, v, p) ~ exp(i k x + s t)
of an ideal gas,

    s u = -i k U u - U' v - i k p / rho
    s v = -i k U v - p' / rho
    s p = -i k U p - gamma P0 (i k u + v')

(the density perturbation decouples: P0 is uniform), are discretised in y with the
Fourier differentiation matrix on N points; the growth rate is the largest real part
of the eigenvalues. It converges spectrally in N (to 1e-4 at N = 256 for L = 0.025)
and tends to the vortex-sheet rate as L -> 0 (incompressible: k |dU| sqrt(rho1 rho2) /
(rho1 + rho2); compressibility lowers it).
"""

from __future__ import annotations

import numpy as np

__all__ = ["growth_rate", "evolve_vy", "vortex_sheet_rate"]


def _operator(profile, k, P0, gamma, N):
    """The linearised operator A (3N x 3N, d/dt (u, v, p) = A (u, v, p)) and the grid y."""
    y = np.arange(N) / N
    rho, U = (np.asarray(a, dtype=float) for a in profile(y))
    kk = 2 * np.pi * np.fft.fftfreq(N, 1.0 / N)
    if N % 2 == 0:
        kk[N // 2] = 0.0  # the Nyquist mode has no derivative on the grid
    D = np.real(np.fft.ifft(1j * kk[:, None] * np.fft.fft(np.eye(N), axis=0), axis=0))
    Z, I = np.zeros((N, N)), np.eye(N)  # noqa: E741  (the identity, as in the equations)
    ikU = np.diag(1j * k * U)
    R = np.diag(1.0 / rho)
    A = np.block([[-ikU, -np.diag(D @ U), -1j * k * R],
                  [Z, -ikU, -R @ D],
                  [-gamma * P0 * 1j * k * I, -gamma * P0 * D, -ikU]])
    return A, y


def growth_rate(profile, k, P0, gamma, N=256):
    """(s, y, eigenvector) of the fastest-growing mode; ``profile(y)`` returns
    (rho, U) on the N points y = i/N. s is complex: Re s the growth rate."""
    A, y = _operator(profile, k, P0, gamma, N)
    ev, vec = np.linalg.eig(A)
    i = int(np.argmax(ev.real))
    return complex(ev[i]), y, vec[:, i]


def evolve_vy(profile, k, P0, gamma, vy0, times, N=128):
    """The linear initial-value problem: vy = Re(vy0(y) e^{ikx}) at t = 0, u = p = 0
    (the seed of a simulation, not the eigenmode); returns (y, vy_hat) with vy_hat
    (len(times), N) complex, vy(t) = Re(vy_hat e^{ikx}). Solved exactly from the
    eigendecomposition of the operator (diagonalisable, eigenvector matrix
    condition ~40 at N = 128: agrees with a matrix exponential to 1e-13). Besides
    the unstable mode the seed excites sound waves and the shear's continuous
    spectrum, so the amplitude first dips and the local growth rate oscillates
    about Re s until they have passed (t ~ 0.8 for the McNally et al. seed)."""
    A, y = _operator(profile, k, P0, gamma, N)
    ev, V = np.linalg.eig(A)
    x0 = np.zeros(3 * N, dtype=complex)
    x0[N:2 * N] = np.broadcast_to(np.asarray(vy0(y) if callable(vy0) else vy0, dtype=complex), (N,))
    c = np.linalg.solve(V, x0)
    t = np.asarray(times, dtype=float)
    out = (V[N:2 * N, :] @ (np.exp(ev[:, None] * t[None, :]) * c[:, None])).T
    return y, out


def vortex_sheet_rate(k, dU, rho1, rho2):
    """Incompressible vortex sheet: s = k |dU| sqrt(rho1 rho2) / (rho1 + rho2)."""
    return float(k * abs(dU) * np.sqrt(rho1 * rho2) / (rho1 + rho2))
