"""The truth plant's rod of ``simulate`` and ``run``: ``--truth-rod``, ``--truth-param``.

The design model, the inner loop and L stay on the nominal rod (the paper's,
``models/paper_rod.toml``), as on a rig whose rod is known only to a tolerance;
the simulated plant (``design``, ``midr:M``, ``pde``) is built on the truth
rod: a rod file (``--truth-rod FILE.toml``, loaded by
:func:`workbench.model.rod.load_rod`) and/or single parameters replaced
(``--truth-param NAME=VALUE``, repeatable; VALUE in SI units, or ``P%`` of the
rod's value). Every parameter is checked against its plausible range
(:data:`workbench.model.rod.RANGES`). The truth rod is recorded in
``config.json`` (``truth_rod``) and a resumed run uses it again
(:mod:`workbench.api.truth` reads the values).
"""

from __future__ import annotations

import argparse

from ..api.truth import TRUTH_OPTIONS

__all__ = ["add_truth_options"]


def add_truth_options(p: argparse.ArgumentParser) -> None:
    """``--truth-rod FILE.toml`` and ``--truth-param NAME=VALUE`` (repeatable)."""
    g = p.add_argument_group(
        "truth plant (the simulated plant's rod; the design and the inner loop stay nominal)"
    )
    g.add_argument(
        "--truth-rod",
        default=None,
        metavar="FILE",
        help="rod definition (TOML, as models/paper_rod.toml) of the simulated plant",
    )
    g.add_argument(
        "--truth-param",
        action="append",
        default=None,
        metavar="NAME=VALUE",
        help="one parameter of the truth rod (repeatable): density, specific_heat, convection, "
        "conductivity, length, width or height, in SI units or as P%% of the rod's value "
        "(e.g. convection=120%%)",
    )
    # with --resume they come from the run folder: refused like the other run options
    run_defaults = dict(p.get_default("_run_defaults") or {})
    p.set_defaults(_run_defaults={**run_defaults, **dict.fromkeys(TRUTH_OPTIONS)})
