"""The rod and its models: geometry and material, Bernstein polynomials, MIDR(M), the exact
solution of the PDE and its sampled response, and the design model (14) of a channel set."""
