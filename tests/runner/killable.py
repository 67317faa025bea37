"""A run to be killed by tests/runner/test_kill.py: ``python killable.py MODE OUT LOG SCALE K``.

MODE ``rig``: the fake rig (measured, real time) on a ScaledClock; its heaters are
logged to LOG at every write. MODE ``sim``: the simulated MIDR(3) plant paced on a
ScaledClock (a dry run). Exit code 130 after Ctrl-C or SIGTERM, as the command line.
"""

import importlib.util
import sys
from pathlib import Path

HERE = Path(__file__).parent


def _load(name):
    spec = importlib.util.spec_from_file_location(name, HERE / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main():
    mode, out, log, scale, trials = sys.argv[1:6]
    from workbench.core import interrupt

    interrupt.clear()
    interrupt.install()
    from workbench.core.clock import ScaledClock
    from workbench.plants import make_plant
    from workbench.plants.paced import PacedPlant
    from workbench.runner.cooldown import CooldownSettings
    from workbench.runner.interlocks import InterlockSettings
    from workbench.runner.trials import TrialSettings, run_trials

    helpers = _load("conftest")
    loop, qfilter = helpers.InnerLoop.paper(), helpers.QFilter()
    learning = helpers.ridge_learning(loop, qfilter)
    clock = ScaledClock(float(scale))
    if mode == "rig":
        plant = _load("fakerig").FakeRig(clock, log=log)
    else:
        plant = PacedPlant(make_plant("midr:3"), clock)
    try:
        run_trials(
            plant,
            loop,
            qfilter,
            learning,
            helpers.default_reference(300),
            helpers.DisturbanceSettings(from_trial=2),
            TrialSettings(
                trials=int(trials),
                cooldown=CooldownSettings(tolerance=0.5, hold=5.0),
                # a loaded test machine misses deadlines at these time scales: not the point
                interlocks=InterlockSettings(max_missed=1_000_000),
            ),
            out=out,
        )
    except KeyboardInterrupt:
        sys.stderr.write("interrupted\n")
        sys.exit(130)
    sys.exit(0)


if __name__ == "__main__":
    main()
