"""Plants the trial runner can drive, all behind one protocol (:mod:`.protocol`).

:func:`make_plant` builds one by name:

``design``
    The 10-state minimal design model (14) of :func:`workbench.model.analysis.design_model`,
    all inputs, the measured midpoint as its one output. Trials on it have no
    modelling error.
``midr:M``
    The full MIDR(M) model (M >= 1) with all heat-flow inputs and the ambient
    input and all midpoint outputs, discretised exactly for a zero-order hold.
``pde``
    The fine finite-volume reference of the PDE (:mod:`.pde`), which does not use MIDR.
``fmu:PATH``
    An FMU, co-simulation or model exchange (:class:`workbench.fmi.plant.FmuPlant`);
    a vendor's FMU with its map file (``map_path``).
``rig:NAME``
    The real rig through the driver ``NAME`` (entry-point group ``workbench.drivers``,
    :mod:`workbench.rig`) and its configuration file (``rig_config``); built
    unconnected, connected by the runner when the run starts.

The default plant of the trials (:data:`workbench.core.defaults.PLANT`) is ``pde``:
it is independent of the method the controller was designed with, so that the
trials carry the modelling error of MIDR(3) and of the minimal realisation,
as the rig does.
"""

from __future__ import annotations

from ..core import defaults
from ..core.errors import OptionError
from ..core.protocols import (
    LinearModelSource,
    Plant,
    PlantInfo,
    Signal,
    heat_flow_inputs,
    midpoint_outputs,
)
from ..model.rod import Rod
from .model import DiscreteModel, LinearPlant, zoh

__all__ = [
    "Plant",
    "PlantInfo",
    "Signal",
    "LinearPlant",
    "DiscreteModel",
    "LinearModelSource",
    "make_plant",
    "PLANT_FORMS",
    "heat_flow_inputs",
    "midpoint_outputs",
    "zoh",
]

#: The forms a plant name can take, for error messages and ``--help``.
PLANT_FORMS = "design, midr:M (M an integer >= 1), pde, fmu:PATH or rig:NAME"


def make_plant(
    spec: str = defaults.PLANT,
    rod: Rod | None = None,
    sample_time: float = defaults.SAMPLE_TIME,
    *,
    order: int = defaults.ORDER,
    input_segment: int = defaults.INPUT_SEGMENT,
    output_segment: int = defaults.OUTPUT_SEGMENT,
    map_path: str | None = None,
    fmu_isolation: str = defaults.FMU_ISOLATION,
    rig_config: str | None = None,
    clock: object | None = None,
) -> Plant:
    """Build the plant named ``spec``.

    Parameters
    ----------
    spec : str
        ``design``, ``midr:M``, ``pde`` or ``fmu:PATH`` (see the module docstring).
    rod : Rod, optional
        The rod (internal plants only); the paper's by default.
    sample_time : float
        T_s, s.
    order, input_segment, output_segment : int
        For ``design``: MIDR order and the channel the design model is reduced for.
    map_path : str, optional
        For ``fmu:PATH``: the map file of the FMU (:mod:`workbench.fmi.mapping`).
    fmu_isolation : {"auto", "process", "in-process"}
        For ``fmu:PATH``: where the FMU's native code runs (see
        :class:`~workbench.fmi.plant.FmuPlant`; other FMUs than the workbench's
        own run in a child process by default).
    rig_config : str, optional
        For ``rig:NAME``: the rig configuration (TOML) of the driver ``NAME``.
    clock : Clock, optional
        For ``rig:NAME``: the clock the rig paces itself on (wall time by default;
        a :class:`workbench.core.clock.ScaledClock` for an emulator).

    Returns
    -------
    Plant

    Raises
    ------
    OptionError
        ``plant`` for a name of none of the allowed forms.
    """
    if not isinstance(spec, str):
        raise OptionError("plant", PLANT_FORMS, spec)
    kind, sep, arg = spec.partition(":")
    kind = kind.strip().lower()
    if kind == "rig" and sep and arg:
        from .drivers import build_rig_plant  # drivers are looked up only when asked for

        if map_path is not None:
            raise OptionError("map", "given only with --plant fmu:PATH", map_path)
        return build_rig_plant(arg.strip(), rig_config, sample_time=sample_time, clock=clock)
    if rig_config is not None:
        raise OptionError("rig", "given only with --plant rig:NAME", rig_config)
    if kind == "fmu" and sep and arg:
        from ..fmi.errors import ConfigFileError, FmuError
        from ..fmi.plant import FmuPlant  # fmpy is imported only when an FMU is asked for

        try:
            return FmuPlant(arg, map_path, sample_time=sample_time, isolation=fmu_isolation)
        except FmuError as exc:  # the FMU or map file by name, and what is wrong in it
            message = str(exc).removeprefix(f"{exc.fmu}: ")
            raise ConfigFileError(exc.fmu, "", "", spec, message=message) from None
    if map_path is not None:
        raise OptionError("map", "given only with --plant fmu:PATH", map_path)
    rod = Rod.paper() if rod is None else rod
    if kind == "design" and not sep:
        return _design_plant(rod, sample_time, order, input_segment, output_segment)
    if kind == "pde" and not sep:
        from .pde import FiniteVolume

        return FiniteVolume().plant(rod, sample_time)
    if kind == "midr" and sep:
        try:
            m = int(arg)
        except ValueError:
            raise OptionError("plant", PLANT_FORMS, spec) from None
        if not 1 <= m <= defaults.MAX_ORDER:  # named as the plant, not as an --order
            forms = PLANT_FORMS.replace(">= 1", f"from 1 to {defaults.MAX_ORDER}")
            raise OptionError("plant", forms, spec)
        return _midr_plant(rod, sample_time, m)
    raise OptionError("plant", PLANT_FORMS, spec)


def _midr_plant(rod: Rod, sample_time: float, order: int) -> LinearPlant:
    from ..model.midr import MIDR

    a, b, c = MIDR(order).build(rod.segments).matrices(rod)
    return LinearPlant.from_continuous(
        a,
        b,
        c,
        sample_time,
        name=f"midr:{order}",
        inputs=heat_flow_inputs(rod.segments),
        outputs=midpoint_outputs(rod.segments),
        details={"method": "MIDR, exact ZOH", "order": order},
    )


def _design_plant(
    rod: Rod, sample_time: float, order: int, input_segment: int, output_segment: int
) -> LinearPlant:
    from ..model.analysis import design_model

    model = design_model(rod, order, input_segment, output_segment, sample_time)
    d = model.discrete_lti
    inputs = heat_flow_inputs(rod.segments)
    missing = [s.name for s in inputs if s.name not in d.input_labels]
    if missing:
        raise OptionError(
            "plant",
            "design only where the minimal model carries every input exactly; "
            f"{', '.join(missing)} excite modes it cancelled (use midr:M)",
            "design",
        )
    cols = [list(d.input_labels).index(s.name) for s in inputs]
    outputs = tuple(s for s in midpoint_outputs(rod.segments) if s.name == model.output_name)
    return LinearPlant(
        d.A,
        d.B[:, cols],
        d.C,
        sample_time,
        name="design",
        inputs=inputs,
        outputs=outputs,
        details={"method": "minimal MIDR design model (14), exact ZOH", "order": order},
    )
