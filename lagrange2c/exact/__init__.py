"""Exact / reference solutions used to measure SPH errors.

riemann: exact 1D Euler Riemann solver (Toro ch. 4); sound_wave: linear
acoustics; gresho: Gresho-Chan vortex; sedov: Sedov-Taylor blast wave.
"""

from . import gresho, riemann, sedov, sound_wave

__all__ = ["gresho", "riemann", "sedov", "sound_wave"]
