"""The entry point: failures are one line, SIGTERM is handled like Ctrl-C."""

import pytest

from workbench import cli
from workbench.core.errors import RunFailure


def _register_failing(monkeypatch, exc):
    real = cli.build_parser

    def build():
        parser = real()
        sub = next(a for a in parser._actions if a.dest == "command")
        p = sub.add_parser("boom")

        def run(args):
            raise exc

        p.set_defaults(func=run)
        return parser

    monkeypatch.setattr(cli, "build_parser", build)


def test_run_failure_is_one_line_and_exit_1(monkeypatch, capsys):
    _register_failing(monkeypatch, RunFailure("plant call failed at t = 12 s"))
    assert cli.main(["boom"]) == 1
    err = capsys.readouterr().err
    assert err == "workbench boom: error: plant call failed at t = 12 s\n"


def test_fmu_runtime_error_is_one_line_and_exit_1(monkeypatch, capsys):
    from workbench.fmi.errors import FmuRuntimeError

    _register_failing(monkeypatch, FmuRuntimeError("rod.fmu", "doStep failed", "theta_mid_2"))
    assert cli.main(["boom"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "rod.fmu" in err and "Traceback" not in err


def test_a_bug_is_one_line_and_exit_1_unless_debugging(monkeypatch, capsys):
    _register_failing(monkeypatch, ZeroDivisionError("a bug\non two lines"))
    assert cli.main(["boom"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "internal error (ZeroDivisionError: a bug on two lines)" in err
    monkeypatch.setenv("WORKBENCH_DEBUG", "1")
    with pytest.raises(ZeroDivisionError):
        cli.main(["boom"])
