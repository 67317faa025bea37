"""The rod and its approximations: geometry and material, Bernstein polynomials, MIDR(M), the exact solution of the PDE and its sampled response."""
