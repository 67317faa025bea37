"""Realisations and analysis: state space, minimal realisation, zeros, ZOH discretisation, the design model."""
