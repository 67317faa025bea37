"""``workbench run``: trials of ILC on any plant, a rig included, saved in a run folder.

The options, the run folder and the ``--json`` contract are those of
``workbench simulate``; ``run`` also takes ``--plant rig:NAME --rig CONFIG.toml``
(a rig through its driver, connected only once the design is done), paces a
simulated plant in real time with ``--time-scale`` (a dry run), and cools a
rig down between trials (``--cooldown``).
"""

from __future__ import annotations

import argparse

from ._trials import JSON_KEYS, add_trial_options, execute
from ._truth import add_truth_options

__all__ = ["register", "run", "JSON_KEYS"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="run ILC trials on a rig or any plant, in real time (Section V)",
        description="Design L, then run K trials of the ILC law (23)-(25) on a plant: a rig "
        "(--plant rig:NAME --rig CONFIG.toml), paced by its own clock, with the interlocks "
        "checked on every sample, the samples streamed into the run folder as they arrive, a "
        "cool-down between trials, and every heater switched off and confirmed on every way "
        "out; or a simulated plant (paced in real time with --time-scale: a dry run). Same "
        "options, run folder and --json output as workbench simulate.",
    )
    add_trial_options(p, rig=True)
    add_truth_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    return execute(args, "run")
