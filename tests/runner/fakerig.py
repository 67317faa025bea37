"""A fake rig for the runner's tests: a measured real-time plant on an injectable clock.

Its rod is MIDR(3) of the paper's rod, whose state runs on between trials (as on
a rig: ``reset`` restarts the clock, not the physics), so a trial that follows
another starts warm unless the runner cools it down. It records every write to
its heaters ("the hardware"), optionally into a JSON file that a test reads
after the process running it has been killed, and injects faults on demand.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from workbench.core.clock import Pacer, VirtualClock
from workbench.core.errors import CommunicationError, ImplausibleValue
from workbench.core.protocols import (
    PlantInfo,
    Sample,
    check_signals,
    heat_flow_inputs,
    midpoint_outputs,
)
from workbench.plants import make_plant

S = 4


class FakeRig:
    """Connectable + RealTime + Checkable, measured (``simulated=False``).

    Parameters
    ----------
    clock : Clock
        The clock it paces on.
    faults : dict, optional
        ``{(trial, sample): kind}`` with kind ``nan`` (sensor 2 reads NaN),
        ``hot`` (sensor 1 reads 80 K), ``comm`` (CommunicationError),
        ``late`` (the clock jumps 3 T_s), ``interrupt`` (KeyboardInterrupt, as
        Ctrl-C inside a driver call), ``freeze`` (sensor 4 frozen from then on).
    all_off_fails : bool
        ``all_off`` cannot confirm zero.
    log : path, optional
        JSON file rewritten at every write: heaters, writes, all_off calls, stop.
    work : float
        Plant seconds each step spends before waiting (VirtualClock only).
    noise : float
        Standard deviation of Gaussian noise on every sensor and on the ambient
        sensor, K (as on the rig: 0.1 K).
    seed : int
        Seed of that noise.
    """

    def __init__(self, clock=None, *, faults=None, all_off_fails=False, log=None, work=0.0,
                 read_back=True, noise=0.0, seed=0):  # fmt: skip
        self.clock = clock if clock is not None else VirtualClock()
        self.model = make_plant("midr:3")
        self.model.reset()
        self.info = PlantInfo(
            "rig:fake",
            1.0,
            heat_flow_inputs(S, -60.0, 60.0),
            midpoint_outputs(S, -50.0, 120.0),
            {"driver": "fake"},
            simulated=False,
        )
        self.pacer = Pacer(self.clock, 1.0)
        self.faults = dict(faults or {})
        self.all_off_fails = all_off_fails
        self.log = Path(log) if log else None
        self.work = work
        self.read_back = read_back
        self.noise = float(noise)
        self._rng = np.random.default_rng(seed)
        self._amb = 0.0
        self.heaters = np.zeros(S)
        self.writes = []  # (trial, sample, heaters)
        self.connects = self.all_offs = self.trial = self.k = 0
        self.stopped = None
        self.frozen = None
        self.connected = False
        self._y = np.zeros(S)
        self._dump()

    # -- the "hardware" ---------------------------------------------------------------
    def _dump(self):
        if self.log is None:
            return
        doc = {
            "heaters": self.heaters.tolist(),
            "writes": len(self.writes),
            "all_off": self.all_offs,
            "stopped": self.stopped,
            "connected": self.connected,
        }
        tmp = self.log.with_suffix(".tmp")
        tmp.write_text(json.dumps(doc))
        os.replace(tmp, self.log)

    def _write(self, heaters):
        self.heaters = np.array(heaters, float)
        self.writes.append((self.trial, self.k, self.heaters.copy()))
        self._dump()

    # -- the protocol -------------------------------------------------------------------
    def describe(self):
        return self.info

    def connect(self):
        self.connects += 1
        self.connected = True
        self._dump()

    def reset(self):
        if not self.connected:
            raise CommunicationError(self.info.name, "not connected")
        self.trial += 1
        self.k = 0
        self.pacer.start()
        return self._read()

    def step(self, inputs):
        return self.step_timed(inputs).outputs

    def step_timed(self, inputs):
        if not self.connected:
            raise CommunicationError(self.info.name, "not connected")
        u = np.asarray(inputs, float)
        check_signals(self.info.inputs[:S], u[:S], self.info.name, what="command", sample=self.k)
        fault = self.faults.get((self.trial, self.k + 1))
        if fault == "interrupt":
            raise KeyboardInterrupt
        if fault == "comm":
            raise CommunicationError(self.info.name, "connection lost", self.k + 1)
        self._write(u[:S])
        x_in = np.r_[self.heaters, 0.0]  # the rig ignores theta_a: its ambient does not move
        self._y = np.asarray(self.model.step(x_in), float)
        if isinstance(self.clock, VirtualClock) and self.work:
            self.clock.advance(self.work)
        if fault == "late" and isinstance(self.clock, VirtualClock):
            self.clock.advance(3.0)
        self.k += 1
        t, late = self.pacer.wait(self.k)
        y = self._read()
        if fault == "nan":
            y[1] = np.nan
        if fault == "hot":
            y[0] = 80.0
        if fault == "freeze":
            self.frozen = y[3]
        applied = np.r_[self.heaters, np.nan] if self.read_back else None
        return Sample(y, t, late, applied, self._amb)

    def _read(self):
        y = self._y.copy()
        if self.noise:
            y += self._rng.normal(0.0, self.noise, S)
            self._amb = float(self._rng.normal(0.0, self.noise))
        if self.frozen is not None:
            y[3] = self.frozen
        return y

    def ambient(self):
        return self._amb

    def all_off(self):
        self.all_offs += 1
        self._write(np.zeros(S))
        if self.all_off_fails:
            raise CommunicationError(self.info.name, "write of zero refused")
        return self.heaters.copy()

    def check(self):
        return {"sensors": self._read().tolist(), "round_trip_s": 0.0}

    def stop(self, success=True):
        self.heaters = np.zeros(S)
        self.stopped = bool(success)
        self.connected = False
        self._dump()


__all__ = ["FakeRig", "ImplausibleValue"]
