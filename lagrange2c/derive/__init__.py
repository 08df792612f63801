"""Derivation: the discrete Lagrangian (recipe), its variation and dissipation."""
