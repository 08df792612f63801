"""Linear acoustic waves in a periodic box of uniform ideal/polytropic gas.

Small-amplitude solution of the Euler equations linearised about (rho0, 0, p0):
rho_t + rho0 v_x = 0, v_t + p_x / rho0 = 0, p' = c^2 rho' with the adiabatic
sound speed c = sqrt(gamma p0 / rho0) (e.g. Landau & Lifshitz, Fluid Mechanics,
sect. 64). Used to measure SPH dispersion and damping errors.
"""

import numpy as np

__all__ = ["sound_speed", "solution"]


def sound_speed(rho0, p0, gamma):
    """Adiabatic sound speed sqrt(gamma p0 / rho0) (gamma = 1: isothermal)."""
    if rho0 <= 0 or p0 <= 0 or gamma <= 0:
        raise ValueError("rho0, p0 and gamma must be positive")
    return float(np.sqrt(gamma * p0 / rho0))


def solution(x, t, rho0, p0, gamma, amplitude, wavelength, direction=+1, standing=False):
    """Density, velocity and pressure of a linear sound wave at positions x, time t.

    Travelling (default): rho = rho0 (1 + A sin(k(x - direction c t))),
    v = direction c A sin(...). Standing (standing=True, direction ignored):
    rho = rho0 (1 + A sin(kx) cos(kct)), v = -c A cos(kx) sin(kct), the sum of
    two counter-propagating waves of amplitude A/2. Pressure p = p0 + c^2 (rho - rho0).
    The box length must be a multiple of wavelength for periodicity.
    """
    if direction not in (1, -1):
        raise ValueError("direction must be +1 or -1")
    c = sound_speed(rho0, p0, gamma)
    k = 2.0 * np.pi / wavelength
    x = np.asarray(x, dtype=float)
    if standing:
        drho = amplitude * np.sin(k * x) * np.cos(k * c * t)
        v = -c * amplitude * np.cos(k * x) * np.sin(k * c * t)
    else:
        drho = amplitude * np.sin(k * (x - direction * c * t))
        v = direction * c * drho
    rho = rho0 * (1.0 + drho)
    return {"rho": rho, "v": v, "p": p0 + c * c * rho0 * drho}
