"""lagrange2c: compile symbolic SPH Lagrangians to fast, standalone C."""

__version__ = "0.1.0"
