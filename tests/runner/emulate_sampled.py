"""The rig emulator in its own process, latching the heaters at the sample clock.

``python emulate_sampled.py CONFIG SCALE [lockstep]`` serves CONFIG on 127.0.0.1
(a free port, printed as ``listening on 127.0.0.1:PORT``) with the ``pde`` plant
at time-scale SCALE and one plant step per sample (``substeps=1``): as an I/O
module or PLC whose cyclic task latches its outputs at the sample clock, the
heat flow written during sample k acts over the whole of sample k. That takes
the loopback latency out of the comparison with the simulation (at time-scale
200 one sample lasts 5 ms of wall time, and a Modbus round trip on a loaded
machine is 1-10 ms). With ``lockstep`` the plant takes one sample per heater
write instead of one per T_s of scaled time (the runner still paces itself at
SCALE): a scheduling stall of the test machine then delays the rod with the
runner instead of holding a stale heat flow. Stops on SIGTERM or SIGINT, or
after 30 minutes.
"""

import math
import signal
import sys
import threading

from workbench.plants.drivers import read_config
from workbench.rig.emulator import Emulator
from workbench.rig.modbus.config import parse


class LockStep(Emulator):
    """The plant advanced by one sample per heater write.

    Every write counts, the zeros of a cool-down and the keep-alive's refreshes
    too (the emulator's heater commands leave out a zero over zero: counted on
    them, the plant would stand still in a cool-down that then never settles);
    the keep-alive pauses while a trial writes, so a trial's samples are one
    plant step each and the extra steps are heater-off time between trials.
    """

    def plant_time(self) -> float:
        return self._writes * self.sample_time

    def _watchdog_expiry(self) -> float:
        return math.inf  # the watchdog is tested on the clocked emulator (tests/rig)


def main() -> None:
    config, scale = sys.argv[1], float(sys.argv[2])
    kind = LockStep if sys.argv[3:] == ["lockstep"] else Emulator
    served = parse(*read_config(config))
    em = kind(served, plant="pde", host="127.0.0.1", port=0, time_scale=scale, substeps=1)
    port = em.start(timeout=30.0)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    print(f"listening on 127.0.0.1:{port}", flush=True)
    stop.wait(timeout=1800.0)
    em.stop(timeout=10.0)


if __name__ == "__main__":
    main()
