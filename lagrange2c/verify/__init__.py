"""Independent checks: SymPy evaluation, explicit N-particle differentiation, golden files."""
