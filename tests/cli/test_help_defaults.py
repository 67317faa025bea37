"""Help texts of design, loop and model show the defaults module's values, not typed-in ones."""

import argparse

import pytest

from workbench.cli import build_parser
from workbench.core import defaults

#: Changed defaults (unusual values no help text would repeat by chance) and what help shows.
CHANGED = {
    "design": {
        "DESIGN_G": (33.5, "--g", "33.5"),
        "DESIGN_OMEGA_R": (0.125, "--omega-r", "0.125"),
        "LEARNING_TAPS": (17, "--taps", "17"),
        "DESIGN_GRID": (777, "--grid", "777"),
        "QFILTER_ORDER": (5, "--q-order", "5"),
        "QFILTER_CUTOFF_HZ": (0.0375, "--cutoff-hz", "0.0375"),
        "DESIGN_GAMMA_MAX": (0.875, "--gamma-max", "0.875"),
        "DESIGN_BACKEND": ("casadi", "--backend", "casadi"),
    },
    "loop": {
        "RS": (0.0625, "--rs", "0.0625"),
        "QS_OUTPUT": (3.5, "--qs-output", "3.5"),
        "QO_STATE": (4.5, "--qo-state", "4.5"),
        "QO_DISTURBANCE": (5.5, "--qo-disturbance", "5.5"),
        "RO": (6.5, "--ro", "6.5"),
    },
    "model": {
        "ORDER": (7, "--order", "7"),
        "INPUT_SEGMENT": (3, "--input-segment", "3"),
        "OUTPUT_SEGMENT": (4, "--output-segment", "4"),
        "SAMPLE_TIME": (2.5, "--ts", "2.5"),
    },
}


def _help_of(parser: argparse.ArgumentParser, command: str, flag: str) -> str:
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    action = next(a for a in sub.choices[command]._actions if flag in a.option_strings)
    return action.help


@pytest.mark.parametrize("command", list(CHANGED))
def test_help_follows_the_defaults_module(monkeypatch, command):
    build_parser()  # import every subcommand with the true defaults first (module constants)
    for name, (value, _, _) in CHANGED[command].items():
        assert hasattr(defaults, name)
        monkeypatch.setattr(defaults, name, value)
    parser = build_parser()
    for _, flag, shown in CHANGED[command].values():
        assert f"(default {shown}" in _help_of(parser, command, flag), flag
