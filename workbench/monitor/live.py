"""Live pushes: one poller per watched folder, shared by every page that watches it.

A :class:`RunHub` looks at its run folder (:class:`~workbench.monitor.reader.RunReader`,
in a worker thread) while at least one page listens: right after the run wrote
(:class:`~workbench.monitor.watch.FolderWatch`), at most every
:data:`~workbench.defaults.MONITOR_POLL` s, and sends every listener the same
server-sent events, each serialised once:

``samples``
    ``{version, trial, start, x, series}``: the samples ``start..`` of the
    streamed trial (``x`` the time axis in s, ``series`` name -> values);
``reload``
    ``{version}``: a trial completed, a new one began, a file was replaced:
    the page fetches the snapshot again;
``panels``
    the numbers beside the figures (:func:`~workbench.monitor.panels.panels`),
    when they changed and at least every second while the run lives (the
    time left and the cool-down move with the clock).

A page opens the event stream first and then fetches the snapshot
(:meth:`RunHub.snapshot`, cached per version and sample count), and applies
the events that come after it by their ``version`` and ``start``: nothing is
lost between the two, and a gap (a listener that fell behind and was dropped)
makes it fetch the snapshot again. A listener whose queue is full (a page that
does not read) is dropped; its browser reconnects by itself.
:class:`IndexHub` and :class:`StudyHub` do the same for the index and a study.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .. import defaults
from .figures import jsonable, run_figures, x_values
from .index import Index
from .panels import panels, rms_table
from .reader import RunReader, config_value
from .watch import FolderWatch

__all__ = ["Hub", "RunHub", "IndexHub", "StudyHub", "Event", "QUEUE_SIZE", "frame"]

#: Events a listener may have waiting before it is dropped.
QUEUE_SIZE = 256
#: Seconds between two computations of the panels while nothing but samples changes.
PANELS_EVERY = 1.0

#: An event as sent: its server-sent-events frame (encoded once for every listener), or
#: None to end the stream.
Event = bytes | None


def _dumps(obj: Any) -> str:
    return json.dumps(jsonable(obj), separators=(",", ":"), allow_nan=False)


def frame(name: str, text: str) -> bytes:
    """The event-stream frame of event ``name`` with data ``text`` (as aiohttp-sse writes
    one: a ``data:`` line per line of the text, a blank line after)."""
    lines = "".join(f"data: {line}\r\n" for line in text.splitlines() or [""])
    return f"event: {name}\r\n{lines}\r\n".encode()


class Hub:
    """Listeners of one folder and the poller that feeds them (a base class).

    Parameters
    ----------
    interval : float
        Seconds between two polls.
    """

    def __init__(self, interval: float) -> None:
        self.interval = interval
        self.listeners: set[asyncio.Queue[Event]] = set()
        self._task: asyncio.Task[None] | None = None
        self._lock = threading.Lock()  # the reader is used by one thread at a time
        self.closed = False

    def listen(self) -> asyncio.Queue[Event]:
        """A new listener's queue; starts the poller if it is not running."""
        q: asyncio.Queue[Event] = asyncio.Queue(QUEUE_SIZE)
        self.listeners.add(q)
        if self._task is None or self._task.done():
            self._task = asyncio.get_running_loop().create_task(self._run())
        return q

    @property
    def polling(self) -> bool:
        """Whether the poller runs (someone listens)."""
        return self._task is not None and not self._task.done()

    def leave(self, q: asyncio.Queue[Event]) -> None:
        """Remove a listener (the poller stops when none is left)."""
        self.listeners.discard(q)

    def send(self, name: str, payload: Any) -> None:
        """Queue one event for every listener (serialised once)."""
        event: Event = frame(name, payload if isinstance(payload, str) else _dumps(payload))
        for q in list(self.listeners):
            try:
                q.put_nowait(event)
            except asyncio.QueueFull:  # a page that does not read: dropped, it reconnects
                self.listeners.discard(q)
                with contextlib.suppress(asyncio.QueueFull):
                    q.get_nowait()
                    q.put_nowait(None)

    async def locked(self, fn: Callable[[], Any]) -> Any:
        """Run ``fn`` in a worker thread, holding this hub's lock."""

        def call() -> Any:
            with self._lock:
                return fn()

        return await asyncio.to_thread(call)

    async def _run(self) -> None:
        try:
            while self.listeners and not self.closed:
                started = time.monotonic()
                try:
                    await self.tick()
                except Exception as exc:  # noqa: BLE001 - the monitor goes on; the page says it
                    self.send("problem", {"error": f"{type(exc).__name__}: {exc}"})
                await self.pause(started)
        finally:
            self._task = None
            self.idle()

    async def pause(self, started: float) -> None:
        """Wait until the next poll (``interval`` after ``started``)."""
        await asyncio.sleep(max(self.interval - (time.monotonic() - started), 0.01))

    async def tick(self) -> None:
        """One poll and its events."""
        raise NotImplementedError

    def idle(self) -> None:
        """Called when the last listener left (let files go)."""

    def close(self) -> None:
        """End every listener's stream."""
        self.closed = True
        for q in list(self.listeners):
            with contextlib.suppress(asyncio.QueueFull):
                q.put_nowait(None)
        self.listeners.clear()
        if self._task is not None:
            self._task.cancel()


class RunHub(Hub):
    """The live view of one run folder.

    Parameters
    ----------
    path : Path
        The run folder (real path).
    rel : str
        Its name relative to the root.
    interval : float
        Seconds between two polls.
    """

    def __init__(self, path: Path, rel: str, interval: float = defaults.MONITOR_POLL) -> None:
        super().__init__(interval)
        self.path, self.rel = path, rel
        self.reader = RunReader(path)
        self._snapshot: tuple[tuple[int, int, str], str] | None = None
        self._panels_text = ""
        self._panels_sent = 0.0
        self.polled = False
        self._watch: FolderWatch | None = None

    async def pause(self, started: float) -> None:
        """Wait for the run's next write (at least ``interval`` after the last look, at
        most :data:`PANELS_EVERY`): :class:`~workbench.monitor.watch.FolderWatch`."""
        if self._watch is None:
            self._watch = FolderWatch(self.path, self.interval, PANELS_EVERY)
        await self._watch.next()

    def _poll(self) -> tuple[list[tuple[str, Any]], str | None]:
        up = self.reader.poll()
        self.polled = True
        events: list[tuple[str, Any]] = []
        if up.reload:
            events.append(("reload", {"version": self.reader.version}))
        elif up.samples is not None:
            k, start, new = up.samples
            live = self.reader.live
            lay = self.reader.current_layout
            if live is not None and live.k == k:
                x = x_values(live, start, self.reader.sample_time)
                series = {s.name: new[s.name] for s in lay.series if s.name in new}
                events.append(
                    (
                        "samples",
                        {
                            "version": self.reader.version,
                            "trial": k,
                            "start": start,
                            "x": x,
                            "series": series,
                        },
                    )  # fmt: skip
                )
        now = time.time()
        # the panels: at once when the trials or the status changed, else at most every
        # PANELS_EVERY s (they move with the samples and the clock)
        if not (up.reload or up.status or now - self._panels_sent >= PANELS_EVERY):
            return events, None
        text = _dumps(panels(self.reader, now))
        self._panels_sent = now
        if text != self._panels_text or self.reader.state == "running":
            self._panels_text = text
            return events, text
        return events, None

    async def tick(self) -> None:
        events, panel_text = await self.locked(self._poll)
        for name, payload in events:
            self.send(name, payload)
        if panel_text is not None:
            self.send("panels", panel_text)

    def idle(self) -> None:
        if self._watch is not None:
            self._watch.close()
            self._watch = None
        with self._lock:
            self.reader.close()

    def _build(self) -> str:
        r = self.reader
        if not self.polled or not self.polling:  # nobody keeps it up to date: look now
            r.poll()
            r.poll()  # trials.h5 is read once it held still for one poll
            self.polled = True
        live = r.live
        key = (r.version, live.samples if live is not None else -1, r.state)
        if self._snapshot is not None and self._snapshot[0] == key:
            return self._snapshot[1]
        owner = r.status["owner"] if isinstance(r.status.get("owner"), dict) else {}
        lay = r.current_layout
        law = config_value(r.config, "law", "name")
        doc = {
            "path": self.rel,
            "version": r.version,
            "cursor": {
                "trial": None if live is None else live.k,
                "n": 0 if live is None else live.samples,
            },
            "meta": {
                "name": self.path.name,
                "plant": r.config.get("plant"),
                "law": law if law is not None else ("paper" if r.config else None),
                "kind": r.config.get("kind", "siso") if r.config else None,
                "design": r.config.get("design"),
                "channels": [y.name for y, _ in lay.outputs],
                "heat": [s.name for s in lay.heat],
                "sample_time": r.sample_time,
                "time_scale": config_value(r.config, "time_scale"),
                "trials_total": config_value(r.config, "trials", "trials"),
                "samples_per_trial": config_value(r.config, "reference", "samples"),
                "simulated": r.config.get("plant_simulated"),
                "interlocks": isinstance(config_value(r.config, "trials", "interlocks"), dict),
                "realtime": r.config.get("plant_realtime"),
                "command": owner.get("command"),
                "started": owner.get("started"),
            },
            "figures": run_figures(r),
            "table": rms_table(r),
            "panels": panels(r, time.time()),
        }
        text = _dumps(doc)
        self._snapshot = (key, text)
        return text

    async def snapshot(self) -> str:
        """The whole page's data as JSON text (see the module notes)."""
        return str(await self.locked(self._build))


class IndexHub(Hub):
    """The live index of the root."""

    def __init__(self, index: Index, interval: float = defaults.MONITOR_SCAN) -> None:
        super().__init__(interval)
        self.index = index
        self._text = ""

    async def lines(self) -> str:
        """The index as JSON text."""
        return _dumps({"root": str(self.index.root), "folders": await self.locked(self.index.scan)})

    async def tick(self) -> None:
        text = await self.lines()
        if text != self._text:
            self._text = text
            self.send("index", text)


class StudyHub(Hub):
    """The live view of one study folder."""

    def __init__(self, index: Index, path: Path, interval: float = 1.0) -> None:
        super().__init__(interval)
        self.reader = index.study(path)
        self._text = ""

    async def summary(self) -> str:
        """The study's summary as JSON text."""
        doc = await asyncio.to_thread(self.reader.summary)
        doc.pop("updated", None)
        return _dumps(doc)

    async def tick(self) -> None:
        text = await self.summary()
        if text != self._text:
            self._text = text
            self.send("study", text)
