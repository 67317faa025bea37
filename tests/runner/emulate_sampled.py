"""The rig emulator in its own process, latching the heaters at the sample clock.

``python emulate_sampled.py CONFIG SCALE`` serves CONFIG on 127.0.0.1 (a free
port, printed as ``listening on 127.0.0.1:PORT``) with the ``pde`` plant at
time-scale SCALE and one plant step per sample (``substeps=1``): as an I/O
module or PLC whose cyclic task latches its outputs at the sample clock, the
heat flow written during sample k acts over the whole of sample k. That takes
the loopback latency out of the comparison with the simulation (at time-scale
200 one sample lasts 5 ms of wall time, and a Modbus round trip on a loaded
machine is 1-10 ms). Stops on SIGTERM or SIGINT, or after 30 minutes.
"""

import signal
import sys
import threading

from workbench.rig.driver import read_config
from workbench.rig.emulator import Emulator
from workbench.rig.modbus.config import parse


def main() -> None:
    config, scale = sys.argv[1], float(sys.argv[2])
    served = parse(*read_config(config))
    em = Emulator(served, plant="pde", host="127.0.0.1", port=0, time_scale=scale, substeps=1)
    port = em.start(timeout=30.0)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    print(f"listening on 127.0.0.1:{port}", flush=True)
    stop.wait(timeout=1800.0)
    em.stop(timeout=10.0)


if __name__ == "__main__":
    main()
