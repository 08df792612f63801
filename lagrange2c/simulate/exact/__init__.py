"""Exact / reference solutions used to measure SPH errors.

riemann: exact 1D Euler Riemann solver (Toro ch. 4); sound_wave: linear
acoustics; gresho: Gresho-Chan vortex; sedov: Sedov-Taylor blast wave;
kelvin_helmholtz: linear growth rate of a smoothed shear layer, and the linear
    initial-value solution of a seeded one.
"""

from lagrange2c.simulate.exact import gresho, kelvin_helmholtz, riemann, sedov, sound_wave

__all__ = ["gresho", "kelvin_helmholtz", "riemann", "sedov", "sound_wave"]
