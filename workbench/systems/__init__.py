"""Realisations: state-space models, minimal realisation, transmission zeros, ZOH
discretisation (generic: nothing here knows the rod)."""
