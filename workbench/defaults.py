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
    "MAX_ORDER",
    "MAX_SEGMENTS",
    "INPUT_SEGMENT",
    "OUTPUT_SEGMENT",
    "SAMPLE_TIME",
    "CANCEL_TOL",
    "QFILTER_ORDER",
    "QFILTER_CUTOFF_HZ",
    "QFILTER_PADDING",
    "LEARNING_TAPS",
    "MAX_LEARNING_TAPS",
    "DESIGN_G",
    "TRIAL_DESIGN",
    "DESIGN_OMEGA_R",
    "DESIGN_GRID",
    "DESIGN_BACKEND",
    "DESIGN_GAMMA_MAX",
    "CERTIFY_FREQUENCIES",
    "DESIGN_CVXPY_SOLVER",
    "DESIGN_CASADI_SOLVER",
    "DESIGN_VERIFY_TOL",
]

#: The paper's rod, as a data file with units, in ``models/``.
ROD_FILE = "paper_rod.toml"

#: Bernstein polynomial order M of the MIDR approximation (paper: M = 3).
ORDER = 3
#: Number of rod segments, one Peltier element each (paper: 4).
SEGMENTS = 4
#: Largest Bernstein order the MIDR builder accepts: beyond it the exact rational
#: assembly grows slow (M = 30 on 32 segments, 961 states, takes about 30 s).
MAX_ORDER = 30
#: Largest segment count the MIDR builder accepts.
MAX_SEGMENTS = 32
#: Segment whose Peltier heat flow is the control input u (numbered from 1).
INPUT_SEGMENT = 1
#: Segment whose midpoint temperature is the measured output y (numbered from 1).
OUTPUT_SEGMENT = 2
#: Sampling period T_s of the discrete design model (14), in s.
SAMPLE_TIME = 1.0
#: Relative PBH measure below which a mode counts as uncontrollable or
#: unobservable, so that its pole-zero pair is cancelled (dimensionless).
CANCEL_TOL = 1e-9

# --- ILC filters and design (issue 3: qfilter.py, learning.py, design/) ---------------------------
#: Order n of the one-way Butterworth filter of the Q-filter (26); zero-phase order 2n.
QFILTER_ORDER = 2
#: Cutoff frequency of the Q-filter, in Hz (paper: 0.02 Hz).
QFILTER_CUTOFF_HZ = 0.02
#: End handling of the zero-phase Q-filter on a finite trial (see workbench.qfilter).
QFILTER_PADDING = "odd"
#: Number s of taps of the learning filter L (27) (paper: 10).
LEARNING_TAPS = 10
#: Most taps of L a design accepts: the solve time grows steeply with s (300 taps: 10 s).
MAX_LEARNING_TAPS = 200
#: Bound g on |L(e^{j omega})| in the designs (ii) and (iii) (39) (paper: 20).
DESIGN_G = 20.0
#: The design the trials of ``workbench simulate`` use: (iii), the paper's proposal.
TRIAL_DESIGN = "proposed"
#: Frequency omega_r of the convergence term of design (iii), in rad/sample (paper: 0).
DESIGN_OMEGA_R = 0.0
#: Number of grid frequencies in [0, pi] of the design problem (38) (paper: 1000).
DESIGN_GRID = 1000
#: Backend of the design problem: "cvxpy" (SOCP) or "casadi" (NLP).
DESIGN_BACKEND = "cvxpy"
#: Upper bound on gamma standing for the strict "gamma < 1" of (38) (dimensionless).
DESIGN_GAMMA_MAX = 1.0
#: Size of the dense grid in [0, pi] on which workbench.design.certify_dense certifies a design.
CERTIFY_FREQUENCIES = 100_000
#: Default solver of the cvxpy (SOCP) design backend.
DESIGN_CVXPY_SOLVER = "CLARABEL"
#: Default solver of the CasADi (NLP) design backend.
DESIGN_CASADI_SOLVER = "ipopt"
#: Tolerance of the one success rule of every design backend: largest violation of (38) by the
#: taps (|L| relative to max(g, 1)) and largest distance of the objective from its certificate.
DESIGN_VERIFY_TOL = 1e-6

# -- inner loop (Sections III-V) -------------------------------------------------
#: Weight on the output in the LQR cost (32): Q_s = QS_OUTPUT * C^T C (1/K^2).
QS_OUTPUT = 1.0
#: Weight R_s on the heat flow in the LQR cost (32), 1/W^2.
RS = 0.05
#: Observer weights (35): Q_o = diag(QO_STATE * I, QO_DISTURBANCE), R_o = RO.
QO_STATE = 1.0
QO_DISTURBANCE = 2.0
RO = 1.0

# --- Trials, plants, disturbances, reference, run folders (issue 4) ---------------------------
__all__ += [
    "PLANT",
    "PDE_CELLS_PER_SEGMENT",
    "TRIALS",
    "TRIAL_SAMPLES",
    "RMS_THRESHOLD",
    "HEAT_FLOW_MIN",
    "HEAT_FLOW_MAX",
    "DISTURBANCE_SEGMENT",
    "DISTURBANCE_HEAT_FLOW",
    "DISTURBANCE_FROM_TRIAL",
    "DISTURBANCE_START",
    "DISTURBANCE_RAMP",
    "AMBIENT_RISE",
    "NOISE_STD",
    "SEED",
    "RUNS_DIR",
]

#: Plant of the trials: the finite-volume PDE reference, not the design model, so that
#: the modelling error of MIDR(3) and of the minimal realisation is present, as on the rig.
PLANT = "pde"
#: Cells under each Peltier element in the PDE reference (odd: a cell centre on the sensor).
PDE_CELLS_PER_SEGMENT = 75
#: Number of trials of a run (paper: 10).
TRIALS = 10
#: Samples per trial of the default reference (1200 samples = 20 min at T_s = 1 s).
TRIAL_SAMPLES = 1200
#: RMS of the tracking error below which a trial counts as converged, K (paper: 0.1 K).
RMS_THRESHOLD = 0.1
#: Actuator limits of the controlled Peltier heat flow, W (None: no limit).
HEAT_FLOW_MIN: float | None = None
HEAT_FLOW_MAX: float | None = None
#: Peltier element whose heat flow is the unknown disturbance (paper: the third).
DISTURBANCE_SEGMENT = 3
#: Its heat flow once switched on, W.
DISTURBANCE_HEAT_FLOW = 10.0
#: First trial in which it is on (paper: the 5th).
DISTURBANCE_FROM_TRIAL = 5
#: Time within a trial at which it starts, s.
DISTURBANCE_START = 300.0
#: Duration of its rise from zero to full heat flow (raised cosine), s.
DISTURBANCE_RAMP = 60.0
#: Rise of the ambient temperature over the whole run, K (paper: about 3 K in the lab).
AMBIENT_RISE = 3.0
#: Standard deviation of the measurement noise, K (paper: 0.1 K).
NOISE_STD = 0.1
#: Seed of the random generator of a run (noise).
SEED = 1
#: Folder in which run folders are created.
RUNS_DIR = "runs"

# -- FMU export, validation and co-simulation (workbench.fmu, workbench.plants.fmu) ------
#: Export recipe read by ``workbench fmu export`` (relative to the checkout).
FMU_CONFIG = "fmu/export.toml"
#: Kind of FMU exported when none is given: co-simulation ("cs") or model exchange ("me").
FMU_KIND = "cs"
#: FMI version exported when none is given.
FMU_FMI_VERSION = 3
#: Model identifier pattern of an exported FMU (``{order}`` and ``{segments}`` filled in).
FMU_MODEL_IDENTIFIER = "rod_midr{order}x{segments}"
#: Relative and absolute (K) tolerances of the integrator that drives model-exchange FMUs.
FMU_ME_RTOL = 1e-10
FMU_ME_ATOL = 1e-10
#: Standard validation sequence: duration (s), heat-flow step (W), ambient step (K).
FMU_VALIDATION_DURATION = 3600.0
FMU_VALIDATION_HEAT_STEP = 5.0
FMU_VALIDATION_AMBIENT_STEP = 2.0
#: Largest difference from the internal model (K) for which ``fmu validate`` passes.
FMU_VALIDATION_TOLERANCE = 1e-6
__all__ += [
    "FMU_CONFIG",
    "FMU_KIND",
    "FMU_FMI_VERSION",
    "FMU_MODEL_IDENTIFIER",
    "FMU_ME_RTOL",
    "FMU_ME_ATOL",
    "FMU_VALIDATION_DURATION",
    "FMU_VALIDATION_HEAT_STEP",
    "FMU_VALIDATION_AMBIENT_STEP",
    "FMU_VALIDATION_TOLERANCE",
]

# -- MIMO ILC of all segments (issue 12: workbench.mimo) -----------------------------------
#: Heat-flow limits of every heater in the MIMO trials, W (the rig's Peltier elements).
MIMO_HEAT_FLOW_MIN = -20.0
MIMO_HEAT_FLOW_MAX = 20.0
__all__ += ["MIMO_HEAT_FLOW_MIN", "MIMO_HEAT_FLOW_MAX"]
#: Bound g on the largest singular value of L in the MIMO designs. Lower than the SISO 20:
#: the collocated 4x4 loop tracks well by itself (trial-1 RMS about 0.3 K), so what limits
#: the trials is the sensor noise that L feeds back; g = 5 keeps sigma_max(Q(I - P L)) near
#: 0.7 and the RMS of trial 10 near a tenth of trial 1 on every channel.
MIMO_DESIGN_G = 5.0
__all__ += ["MIMO_DESIGN_G"]
