"""``workbench simulate``: trial-to-trial ILC against a simulated plant, saved in a run folder.

The options, the run folder and the ``--json`` contract are those of
``workbench run`` (:mod:`._trials`), which also drives rigs.
"""

from __future__ import annotations

import argparse

from ._trials import DESIGNS, JSON_KEYS, add_trial_options, execute
from ._truth import add_truth_options

__all__ = ["register", "run", "JSON_KEYS", "DESIGNS"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate",
        help="run ILC trials against a simulated plant (Section V)",
        description="Design L, then run K trials of the ILC law (23)-(25) with the inner loop "
        "of Fig. 2 against a simulated plant, with the disturbances of Section V; every trial "
        "is saved in a run folder (config.json, designs.json, trials.h5, trials.mat). Trials "
        "on a rig: workbench run.",
    )
    add_trial_options(p, rig=False)
    add_truth_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    return execute(args, "simulate")
