"""Serving the monitor: bind, print the URL, serve until Ctrl-C (or the runs ended).

:func:`serve` runs the application of :mod:`workbench.monitor.app` on its own
asyncio loop in this process (the monitor is a process of its own, apart from
any run: a run never waits for it). Ctrl-C and SIGTERM stop it cleanly: the
live streams are ended, the connections closed, the files let go.
"""

from __future__ import annotations

import asyncio
import errno
import json
import signal
import sys
from typing import TextIO

from ..core.errors import OptionError
from .app import MonitorSettings, accept_hosts, build_app, is_loopback, runs_ended
from .index import is_run_folder
from .paths import relative

__all__ = ["serve", "url_of", "Background", "OPEN_WARNING"]

#: Printed when the monitor binds to an address other hosts can reach.
OPEN_WARNING = (
    "warning: --host {host} is not a loopback address: anyone who can reach it can read "
    "every run under {root} (the monitor has no login); use 127.0.0.1 unless that is meant"
)


def url_of(host: str, port: int, path: str = "/") -> str:
    """``http://HOST:PORT/path`` (an IPv6 address in brackets)."""
    h = f"[{host}]" if ":" in host and not host.startswith("[") else host
    if h in ("0.0.0.0", "[::]"):
        h = "127.0.0.1" if h == "0.0.0.0" else "[::1]"
    return f"http://{h}:{port}{path}"


async def _open(settings: MonitorSettings, err: TextIO) -> tuple[object, object, dict]:
    """Bind and start the application: ``(runner, app, doc)``, doc the URLs (``--json``)."""
    from aiohttp import web

    app = build_app(settings)
    runner = web.AppRunner(
        app, handle_signals=False, access_log=None, handler_cancellation=True, shutdown_timeout=2.0
    )
    await runner.setup()
    site = web.TCPSite(runner, settings.host, settings.port)
    try:
        await site.start()
    except (OSError, UnicodeError, ValueError) as exc:
        await runner.cleanup()
        why = getattr(exc, "strerror", None) or str(exc)
        if isinstance(exc, OSError) and exc.errno in (errno.EADDRINUSE, errno.EACCES):
            raise OptionError(
                "port", "a free port on that address (0: any free one)", f"{settings.port} ({why})"
            ) from None
        raise OptionError(
            "host",
            "an address of this machine to bind to, e.g. 127.0.0.1",
            f"{settings.host} ({why})",
        ) from None
    port = int(runner.addresses[0][1])
    accept_hosts(app, settings.host, port)
    root = settings.real_root
    if not is_loopback(settings.host):
        err.write(OPEN_WARNING.format(host=settings.host, root=root) + "\n")
        err.flush()
    pages = {}
    for p in settings.runs:
        rel = relative(root, p)
        kind = "run" if is_run_folder(p) else "study"
        pages[rel] = url_of(settings.host, port, f"/{kind}/{rel}")
    return runner, app, {"url": url_of(settings.host, port), "root": str(root), "pages": pages}


async def _serve(
    settings: MonitorSettings, out: TextIO, err: TextIO, as_json: bool = False
) -> None:
    runner, app, doc = await _open(settings, err)
    if as_json:  # one line for a script: where the monitor and each folder's page are
        out.write(json.dumps(doc) + "\n")
    else:
        out.write(f"workbench monitor: {doc['url']} (root {doc['root']}; Ctrl-C to stop)\n")
        for rel, url in doc["pages"].items():
            out.write(f"  {rel}: {url}\n")
    out.flush()
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    for s in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(s, stop.set)
    linger = None
    if settings.linger is not None and settings.runs:
        linger = loop.create_task(_linger(app, settings.linger, stop))
    try:
        await stop.wait()
    finally:
        for s in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(s)
        if linger is not None:
            linger.cancel()
        await runner.cleanup()  # type: ignore[attr-defined]


class Background:
    """The monitor served from a thread of this process (a notebook's), until :meth:`stop`.

    Parameters
    ----------
    settings : MonitorSettings
        Root, folders, address, port (0: any free one).
    err : text stream, optional
        Where a warning goes (an address other hosts can reach), stderr by default.

    Attributes
    ----------
    doc : dict
        ``url``, ``root`` and ``pages``: what ``workbench monitor --json`` prints.
    """

    def __init__(self, settings: MonitorSettings, err: TextIO | None = None) -> None:
        import threading

        self._loop = asyncio.new_event_loop()
        self._ready = threading.Event()
        self._failed: BaseException | None = None
        self._stop: asyncio.Event | None = None
        self.doc: dict = {}
        self._thread = threading.Thread(
            target=self._main, args=(settings, err or sys.stderr), name="monitor", daemon=True
        )
        self._thread.start()
        if not self._ready.wait(60.0):  # pragma: no cover - a bind takes milliseconds
            raise RuntimeError("the monitor did not start within 60 s")
        if self._failed is not None:
            raise self._failed

    def _main(self, settings: MonitorSettings, err: TextIO) -> None:
        asyncio.set_event_loop(self._loop)
        try:
            self._loop.run_until_complete(self._run(settings, err))
        finally:
            self._loop.close()

    async def _run(self, settings: MonitorSettings, err: TextIO) -> None:
        try:
            runner, _, self.doc = await _open(settings, err)
        except BaseException as exc:  # the bind's OptionError, raised in the caller's thread
            self._failed = exc
            self._ready.set()
            return
        self._stop = asyncio.Event()
        self._ready.set()
        try:
            await self._stop.wait()
        finally:
            await runner.cleanup()  # type: ignore[attr-defined]

    def stop(self, timeout: float = 10.0) -> None:
        """Stop serving: the streams ended, the connections closed (waits up to ``timeout`` s)."""
        if self._thread.is_alive() and self._stop is not None:
            self._loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(timeout)


async def _linger(app: object, seconds: float, stop: asyncio.Event) -> None:
    """Set ``stop`` once the runs given have not been running for ``seconds`` (a run that
    starts running again, a resumed one, starts the count anew)."""
    loop = asyncio.get_running_loop()
    since = loop.time()
    while loop.time() - since < seconds:
        if not await asyncio.to_thread(runs_ended, app):  # type: ignore[arg-type]
            since = loop.time()
        await asyncio.sleep(min(1.0, max(seconds, 0.05)))
    stop.set()


def serve(
    settings: MonitorSettings,
    out: TextIO | None = None,
    err: TextIO | None = None,
    as_json: bool = False,
) -> None:
    """Serve the monitor until Ctrl-C or SIGTERM (or the runs ended, with ``linger``).

    Parameters
    ----------
    settings : MonitorSettings
        Root, folders, address, port.
    out, err : text streams, optional
        Where the URL and the warnings go (stdout, stderr).
    as_json : bool
        Print the URLs as one JSON line (``url``, ``root``, ``pages``) instead of text.

    Raises
    ------
    OptionError
        ``port`` if the port is taken, ``host`` if the address cannot be bound.
    """
    asyncio.run(_serve(settings, out or sys.stdout, err or sys.stderr, as_json))
