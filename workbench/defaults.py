"""The one place for the workbench's default values.

Every default that a user can override lives here, grouped by concept, with
its unit. Modules read these names instead of writing literals of their own.
The values are those of the paper's case study (Mandra et al., Sections III-V).
"""

from __future__ import annotations

__all__ = [
    "ROD_FILE",
    "ORDER",
    "SEGMENTS",
    "INPUT_SEGMENT",
    "OUTPUT_SEGMENT",
    "SAMPLE_TIME",
    "CANCEL_TOL",
]

#: The paper's rod, as a data file with units, in ``models/``.
ROD_FILE = "paper_rod.toml"

#: Bernstein polynomial order M of the MIDR approximation (paper: M = 3).
ORDER = 3
#: Number of rod segments, one Peltier element each (paper: 4).
SEGMENTS = 4
#: Segment whose Peltier heat flow is the control input u (numbered from 1).
INPUT_SEGMENT = 1
#: Segment whose midpoint temperature is the measured output y (numbered from 1).
OUTPUT_SEGMENT = 2
#: Sampling period T_s of the discrete design model (14), in s.
SAMPLE_TIME = 1.0
#: Relative PBH measure below which a mode counts as uncontrollable or
#: unobservable, so that its pole-zero pair is cancelled (dimensionless).
CANCEL_TOL = 1e-9
