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
    "QFILTER_PADDINGS",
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
#: solve grows slow (M = 30 on 32 segments, 961 states, takes about 20 s).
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
#: End handling of the zero-phase Q-filter on a finite trial (see workbench.control.qfilter).
QFILTER_PADDING = "odd"
#: Every end handling of the Q-filter: odd, even or constant extension (scipy's filtfilt
#: ``padtype``), none, or Gustafsson's initial conditions (``gust``).
QFILTER_PADDINGS = ("odd", "even", "constant", "none", "gust")
#: Lowest Q-filter cutoff, as a fraction of the Nyquist frequency (Butterworth numerics).
QFILTER_MIN_CUTOFF_FRACTION = 1e-5
#: Number s of taps of the learning filter L (27) (paper: 10).
LEARNING_TAPS = 10
#: Most taps of L a design accepts: the solve time grows steeply with s (300 taps: 10 s).
MAX_LEARNING_TAPS = 200
#: Bound g on |L(e^{j omega})| in the designs (ii) and (iii) (39) (paper: 20).
DESIGN_G = 20.0
#: Range of g: beyond it the design problem's data span more than double precision resolves.
DESIGN_G_RANGE = (1e-12, 1e6)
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
#: Range of each of these weights (dimensionless): beyond it the Riccati equations fail in
#: double precision (``--qo-state 1e12``: the solution's dimension is lost).
WEIGHT_RANGE = (1e-6, 1e6)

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

# -- FMU export, validation and co-simulation (workbench.fmu, workbench.fmi.plant) ------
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
# -- FMU archives and native code (workbench.fmi.archive, workbench.fmi.plant) ----------
#: Largest size one member of an FMU archive may expand to, bytes (256 MiB).
FMU_MAX_MEMBER_BYTES = 256 * 2**20
#: Largest size modelDescription.xml may expand to, bytes (64 MiB).
FMU_MAX_DESCRIPTION_BYTES = 64 * 2**20
#: Largest total size of all members of an FMU archive, bytes (1 GiB).
FMU_MAX_TOTAL_BYTES = 2**30
#: Largest number of members of an FMU archive.
FMU_MAX_MEMBERS = 10_000
#: Where an FMU's native code runs: "auto" (the workbench's own exports in this
#: process, any other FMU in a child process), "process" (always a child) or
#: "in-process" (never; a crash of the FMU then ends the workbench).
FMU_ISOLATION = "auto"
#: Longest wait for one step of an isolated FMU (set inputs, step, get outputs), s.
FMU_STEP_TIMEOUT = 30.0
#: Longest wait for starting an isolated FMU (process, instantiate, initialize), s.
FMU_START_TIMEOUT = 120.0
#: Longest wait for an isolated FMU to switch its heaters off and close, s.
FMU_STOP_TIMEOUT = 10.0
__all__ += [
    "FMU_MAX_MEMBER_BYTES",
    "FMU_MAX_DESCRIPTION_BYTES",
    "FMU_MAX_TOTAL_BYTES",
    "FMU_MAX_MEMBERS",
    "FMU_ISOLATION",
    "FMU_STEP_TIMEOUT",
    "FMU_START_TIMEOUT",
    "FMU_STOP_TIMEOUT",
]

# -- BLAS threads (workbench/threads.py; measured by benchmarks/bench_threads.py) ----------
#: Threads of the BLAS libraries (OpenBLAS) in the workbench's own computations.
#: Its matrices are mid-size (up to a few hundred states); on the 2-core machines it
#: runs on, one thread is faster than OpenBLAS's default of one per core, and far
#: faster under load. A user's OPENBLAS_NUM_THREADS or OMP_NUM_THREADS wins.
BLAS_THREADS = 1
__all__ += ["BLAS_THREADS"]

# -- real-time plants: pacing (workbench.core.clock) --------------------------------------------
#: How far past its deadline a real-time sample may come and still count as on time,
#: as a fraction of T_s (0.1: 100 ms at the rig's T_s = 1 s).
LATE_TOLERANCE = 0.1
#: Slowest --time-scale (plant seconds per wall second): a dry run or an emulator slower
#: than a hundredth of real time would take days for one 20-minute trial.
MIN_TIME_SCALE = 0.01
__all__ += ["LATE_TOLERANCE", "MIN_TIME_SCALE"]

# -- safety: plausible ranges and interlocks (workbench.runner.interlocks; issues 8 and 9) ---
#: Largest plausible |heat flow| of one Peltier element, W: every command to every actuator
#: (the controlled element and the disturbing one) is checked against it before it is sent,
#: for simulated plants too, and a run stops at the first command outside it. The rig's
#: elements sit under segments 80 mm x 40 mm wide (l/4 x b of the paper's rod): the 40 mm x
#: 40 mm class of Peltier modules (TEC1-127xx: I_max 6-8 A, V_max 15 V) pumps at most about
#: 50-70 W (Q_max at dT = 0), so 60 W. The paper's trials need about 35 W at most (design
#: (iii), Fig. 8, default settings: max |u| 32 W), well inside it. Infinite only when asked
#: for (``--max-heat-flow inf``).
HEAT_FLOW_LIMIT = 60.0
#: Plausible range of every temperature reading, K relative to the initial ambient: a
#: 60 W element cannot cool the 0.3 kg steel rod below -60 K nor heat it beyond +150 K
#: (20 degC ambient: -40 degC .. 170 degC); outside it a sensor is broken (an open
#: thermocouple, a miswired channel) or a simulation has diverged (a 1e300 K reference).
TEMPERATURE_PLAUSIBLE_MIN = -60.0
TEMPERATURE_PLAUSIBLE_MAX = 150.0
#: Interlock: highest temperature of any sensor, K above the initial ambient (40 K: 60 degC
#: at a 20 degC lab, below the 80 degC that the sealant of common Peltier modules takes, ten
#: times the 4 K of the paper's reference).
INTERLOCK_MAX_TEMPERATURE = 40.0
#: Interlock: highest rate of rise of any sensor, K/s, over INTERLOCK_RATE_WINDOW. 60 W into
#: one segment (0.3 kg of steel, 126 J/K) raises it by at most 0.5 K/s; the paper's trials rise
#: by 0.06 K/s at most. Faster means a runaway element or a failing sensor.
INTERLOCK_MAX_RATE = 1.0
#: Window over which the rate of rise is measured, s (10 s: the 0.1 K noise adds 0.014 K/s).
INTERLOCK_RATE_WINDOW = 10.0
#: Interlock: consecutive missed deadlines of a real-time plant that end the run.
INTERLOCK_MAX_MISSED = 3
#: Interlock (measured plants only): a sensor that returns the very same value this many
#: samples in a row while another sensor moves by more than INTERLOCK_FROZEN_DELTA is frozen.
#: 0 (the default) switches it off: a quantised sensor far from the heated segment repeats
#: its value for minutes (0.01 K transmitters on the emulated rod: 140 samples while sensor 1
#: rose 0.5 K), so the check that knows each sensor's resolution is the rig configuration's
#: per-sensor ``stale_samples`` (the driver); this one is for drivers that have none.
INTERLOCK_FROZEN_SAMPLES = 0
INTERLOCK_FROZEN_DELTA = 0.5
#: Largest read-back |heat flow| that confirms an actuator is off, W.
HEATERS_OFF_TOLERANCE = 1e-6
__all__ += [
    "HEAT_FLOW_LIMIT",
    "TEMPERATURE_PLAUSIBLE_MIN",
    "TEMPERATURE_PLAUSIBLE_MAX",
    "INTERLOCK_MAX_TEMPERATURE",
    "INTERLOCK_MAX_RATE",
    "INTERLOCK_RATE_WINDOW",
    "INTERLOCK_MAX_MISSED",
    "INTERLOCK_FROZEN_SAMPLES",
    "INTERLOCK_FROZEN_DELTA",
    "HEATERS_OFF_TOLERANCE",
]

# -- between trials on a real-time plant: cool-down (workbench.runner.cooldown) ------------------
#: How the rod gets back to ambient between trials: "settle" (wait until every sensor is
#: within COOLDOWN_TOLERANCE of the ambient for COOLDOWN_HOLD), "pause" (a fixed
#: COOLDOWN_PAUSE) or "none".
COOLDOWN = "settle"
#: Largest |sensor - ambient| that counts as back at ambient, K.
COOLDOWN_TOLERANCE = 0.2
#: How long every sensor must stay within the tolerance, s.
COOLDOWN_HOLD = 60.0
#: Longest cool-down before the run stops, s.
COOLDOWN_TIMEOUT = 3600.0
#: The fixed pause of COOLDOWN = "pause", s.
COOLDOWN_PAUSE = 600.0
#: Window of the moving average of each sensor's deviation from the ambient while settling,
#: s: 30 samples at T_s = 1 s bring the 0.14 K noise of a sensor-minus-ambient difference
#: (0.1 K on each) down to 0.026 K, far inside COOLDOWN_TOLERANCE.
COOLDOWN_AVERAGE = 30.0
#: Shortest interval between two progress lines, s of wall time.
PROGRESS_INTERVAL = 2.0
__all__ += [
    "COOLDOWN",
    "COOLDOWN_TOLERANCE",
    "COOLDOWN_HOLD",
    "COOLDOWN_TIMEOUT",
    "COOLDOWN_PAUSE",
    "COOLDOWN_AVERAGE",
    "PROGRESS_INTERVAL",
]

# -- run folders: ownership, heartbeat, space (workbench.runfolder, issue 8) ---
#: Seconds between two heartbeats of a live run in its status.json.
RUN_HEARTBEAT = 2.0
#: Age of the last heartbeat, s, after which a run of another host counts as dead.
RUN_STALE_AFTER = 60.0
#: Bytes a run folder keeps in reserve (``.reserve``) for its last status on a full disk.
RUN_RESERVE_BYTES = 256 * 1024
__all__ += ["RUN_HEARTBEAT", "RUN_STALE_AFTER", "RUN_RESERVE_BYTES"]
#: Least seconds between two rewrites of a live run's status.json for its progress (the
#: trials done): a run whose trials take less (a fast simulation) has it rewritten with the
#: trials of the last interval together. Each rewrite (a file created and renamed over the
#: old one) costs milliseconds under I/O load, more than a trial's own save; trials.h5 is
#: the record, so the lag costs no trial (bench_trials, issue 10).
RUN_STATUS_INTERVAL = 0.25
__all__ += ["RUN_STATUS_INTERVAL"]

# -- upper bounds on work, checked before it starts (issue 8) ------------------------------------
#: Most samples a reference (a trial) may have: 1e6 samples are 11.6 days at T_s = 1 s.
MAX_REFERENCE_SAMPLES = 1_000_000
#: Most samples of a whole run, trials x samples per trial: the run keeps its 13 signals of
#: every trial in memory (8 bytes each), so 2e7 samples are about 2.1 GB.
MAX_RUN_SAMPLES = 20_000_000
#: Most grid frequencies of the design problem (38): memory and time grow with it
#: (the SOCP has one cone per frequency: 2e4 take 24 s and 0.4 GB with cvxpy).
MAX_DESIGN_GRID = 20_000
__all__ += [
    "MAX_REFERENCE_SAMPLES",
    "MAX_RUN_SAMPLES",
    "MAX_DESIGN_GRID",
    "QFILTER_MIN_CUTOFF_FRACTION",
]

# -- the rig: drivers, configuration, emulator (workbench.rig) -------------------------------
#: The rig configuration ``workbench rig emulate`` and ``rig check`` use without ``--rig``:
#: the paper's rig behind a Modbus/TCP I/O module, in ``models/``.
RIG_CONFIG = "rig_modbus.toml"
#: The driver of ``workbench rig check`` and ``emulate`` without ``--driver``.
RIG_DRIVER = "modbus"
#: The emulator's lab ambient temperature, degC.
EMULATOR_AMBIENT = 22.0
#: Plant steps of the emulator per sample: a command acts within T_s / this.
EMULATOR_SUBSTEPS = 20
__all__ += ["RIG_CONFIG", "RIG_DRIVER", "EMULATOR_AMBIENT", "EMULATOR_SUBSTEPS"]
#: Shortest keep-alive interval of the Modbus rig, s of wall time: the device is fed
#: every T_s, but an emulator at a large time scale (T_s = 5 ms of wall time at 200)
#: not more often than this (workbench.runner.keepalive).
KEEP_ALIVE_MIN_INTERVAL = 0.05
#: Keep-alives per watchdog time, at least: a watchdog of 1 s is fed every 0.25 s or
#: more often, so a stall of the feeder thread of up to 0.75 s does not trip it.
KEEP_ALIVE_PER_WATCHDOG = 4
__all__ += ["KEEP_ALIVE_MIN_INTERVAL", "KEEP_ALIVE_PER_WATCHDOG"]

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
#: Size of the MIMO section of ``reproduce --mimo`` (:mod:`workbench.report.section`): forward
#: taps of every entry of L and the dense certification grid. Two taps keep both backends
#: within seconds (three: max sigma 0.629 against 0.716, but the NLP takes minutes).
MIMO_SECTION_TAPS = 2
MIMO_SECTION_FREQUENCIES = 20_000
__all__ += ["MIMO_SECTION_TAPS", "MIMO_SECTION_FREQUENCIES"]

# -- watching runs in a browser (issue 21: workbench.monitor) --------------------------------
#: Address the monitor binds to: loopback only, unless --host says otherwise.
MONITOR_HOST = "127.0.0.1"
#: Port of the monitor (0: a free one, printed with the URL).
MONITOR_PORT = 8765
#: Seconds between two looks at a watched run's files (its streamed trial, trials.h5):
#: a sample is on the page within this plus the push, well inside 1 s (bench_monitor).
MONITOR_POLL = 0.2
#: Seconds between two scans of the root for run and study folders (the index page).
MONITOR_SCAN = 2.0
#: Deepest folder level under the root searched for run and study folders.
MONITOR_DEPTH = 4
#: Seconds the monitor that ``workbench run --monitor`` starts stays up after the run ended,
#: so that the page shows how it ended.
MONITOR_LINGER = 60.0
#: Niceness the ``workbench monitor`` process adds to its own (0 to 19): a viewer that
#: shares the machine with a rig run yields the CPU to it, and to the emulator.
MONITOR_NICE = 10
__all__ += [
    "MONITOR_NICE",
    "MONITOR_HOST",
    "MONITOR_PORT",
    "MONITOR_POLL",
    "MONITOR_SCAN",
    "MONITOR_DEPTH",
    "MONITOR_LINGER",
]

# -- the run's writer: samples to disk off the control loop (workbench.runner.writer, issue 20)
#: Samples (and their progress lines) the queue between a real-time trial's control loop and
#: its writer thread holds, count: the disk may stall this many sample periods (1000 s on the
#: rig at T_s = 1 s, 50 s at time-scale 20) before the run stops on the interlock "disk: the
#: writer is N samples behind"; about 2 KB each in memory.
WRITER_QUEUE_SAMPLES = 1000
#: Longest wait at the end of a trial for the writer to have written every queued sample
#: before the trial is completed in trials.h5, s of wall time (a RunFailure naming it after).
WRITER_DRAIN_TIMEOUT = 60.0
#: Longest wait on the way out of a run (error, interlock, Ctrl-C, SIGTERM, normal end) for
#: the writer to write what is queued and stop, s of wall time: the heaters are already off
#: (confirmed); a disk that hangs longer keeps what was written by then.
WRITER_STOP_TIMEOUT = 10.0
__all__ += ["WRITER_QUEUE_SAMPLES", "WRITER_DRAIN_TIMEOUT", "WRITER_STOP_TIMEOUT"]
# -- the robust design (issue 22) ---------------------------------------------------------------
#: Weight c of the convergence term of design (iii) in the cost (the paper's 1).
DESIGN_WEIGHT = 1.0
#: Largest weight of the convergence term.
DESIGN_WEIGHT_MAX = 1000.0
#: Space-filling rods (scipy.stats.qmc Sobol) of the robust design's first scenario set.
ROBUST_SAMPLES = 16
#: Seed of the robust design's space-filling sample and local searches (not the held-out one).
ROBUST_SEED = 1
#: Margin of a rod over the scenarios' gamma for which it joins the scenario set.
ROBUST_TOL = 1e-3
#: Most rounds (solve, search the worst rod) of the robust design.
ROBUST_ROUNDS = 12
#: Local searches of the worst rod per round (from the worst rods of the search sample).
ROBUST_STARTS = 3
#: Rods of the search sample (Sobol) from whose worst the local searches start.
ROBUST_SEARCH_SAMPLE = 256
#: Largest all-frequency margin max_w |Q (1 - P L)| a held-out rod may have (1 - 0.01).
ROBUST_MARGIN_BOUND = 0.99
#: Held-out rods checked when the uncertainty spec does not say (its [random] samples).
ROBUST_HELD_OUT = 1000
__all__ += [
    "DESIGN_WEIGHT",
    "DESIGN_WEIGHT_MAX",
    "ROBUST_SAMPLES",
    "ROBUST_SEED",
    "ROBUST_TOL",
    "ROBUST_ROUNDS",
    "ROBUST_STARTS",
    "ROBUST_SEARCH_SAMPLE",
    "ROBUST_MARGIN_BOUND",
    "ROBUST_HELD_OUT",
]
#: Taps of the robust design's L: 40, not the paper's 10 (with 10 taps the +-20 % box's slowest
#: corner leaves |Q (1 - P L)| = 0.98 at omega_r = 0; with 40, 0.35, as fast as (iii) below 0.01
#: rad/sample).
ROBUST_TAPS = 40
#: gamma_max of the robust design: the worst rod's margin on the design grid at most 0.99.
ROBUST_GAMMA_MAX = 0.99
#: Taps of each entry of L in the robust design of several channels (the 4x4 problem).
ROBUST_MIMO_TAPS = 10
__all__ += ["ROBUST_TAPS", "ROBUST_GAMMA_MAX", "ROBUST_MIMO_TAPS"]
#: Held-out rods of the robust section of ``workbench reproduce --robust`` (margins of (ii), (iii)
#: and robust on the same rods; the robustness study takes all 1000).
ROBUST_SECTION_RODS = 200
#: Of those, the rods with the report's trials on ``pde`` (the RMS envelope; the study takes 50).
ROBUST_SECTION_TRIAL_RODS = 10
__all__ += ["ROBUST_SECTION_RODS", "ROBUST_SECTION_TRIAL_RODS"]
