"""Derivatives of the derived equations, as more equations: forward mode (parameter
sensitivities and the Jacobian's action J v) and reverse mode (v^T J), both on the
pass IR (``ir.equations``), between the derivation and the optimiser, so that the
primal and its derivatives share CSE and are printed as one model."""
