"""The monitor's web application (aiohttp): pages, data, live events; read-only.

Routes (every one GET or HEAD; any other method is refused with 405 before
routing, so no endpoint writes or deletes anything):

==============================  ===================================================
``/``                           the index (``static/index.html``)
``/run/<path>``                 a run's page; ``/study/<path>`` a study's page
``/static/<name>``              the page's script and style, and plotly.js as the
                                ``plotly`` package ships it (nothing from the network)
``/api/index``                  the index (JSON); ``/api/events/index`` its updates
``/api/run/<path>``             a run's snapshot (JSON); ``/api/events/run/<path>``
                                its live events (server-sent events)
``/api/study/<path>``           a study's summary; ``/api/events/study/<path>``
``/api/figure/<path>?n=N``      figure N of a study's spec, drawn now (PNG)
==============================  ===================================================

``<path>`` is a folder relative to the root, checked by
:func:`~workbench.monitor.paths.resolve` (403 for anything outside the root).
On a loopback address the ``Host`` header must name that address (a page on
another site that rebinds its DNS name to 127.0.0.1 gets 403). Every response
carries a content security policy that allows only the monitor's own scripts.
"""

from __future__ import annotations

import asyncio
import contextlib
import ipaddress
import json
import os
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from aiohttp import web

from ..core import defaults
from ..core.errors import OptionError, check_range
from .index import Index, is_run_folder
from .live import Event, Hub, IndexHub, RunHub, StudyHub, frame
from .paths import PathRefused, relative, resolve
from .studies import is_study_folder

__all__ = ["MonitorSettings", "build_app", "is_loopback", "plotly_js"]

_STATIC = {"monitor.js": "text/javascript", "monitor.css": "text/css"}
_PAGES = ("index.html", "run.html", "study.html")
_CSP = (
    "default-src 'none'; script-src 'self'; style-src 'self' 'unsafe-inline'; "
    "img-src 'self' data: blob:; connect-src 'self'; font-src 'self' data:; "
    "base-uri 'none'; form-action 'none'; frame-ancestors 'none'"
)


def is_loopback(host: str) -> bool:
    """Whether ``host`` (an address or ``localhost``) reaches this machine only."""
    if host.strip().lower() in ("localhost", "localhost."):
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def plotly_js() -> Path:
    """plotly.js as the ``plotly`` package ships it."""
    import plotly

    return Path(plotly.__file__).parent / "package_data" / "plotly.min.js"


@dataclass(frozen=True)
class MonitorSettings:
    """What the monitor serves and where.

    Parameters
    ----------
    root : Path
        The folder whose run and study folders may be shown (nothing outside it).
    runs : tuple of Path
        Folders to list on the index instead of searching the root (each inside it).
    host : str
        Address to bind to (loopback unless asked otherwise).
    port : int
        TCP port (0: a free one).
    poll : float
        Seconds between two looks at a watched run's files (0.01 to 10).
    linger : float or None
        Stop this many seconds after every folder of ``runs`` has stopped
        running (None: serve until Ctrl-C).
    """

    root: Path
    runs: tuple[Path, ...] = ()
    host: str = defaults.MONITOR_HOST
    port: int = defaults.MONITOR_PORT
    poll: float = defaults.MONITOR_POLL
    linger: float | None = None
    _real: Path = field(init=False, repr=False, compare=False, default=Path())

    def __post_init__(self) -> None:
        root = Path(self.root)
        if not root.is_dir():
            raise OptionError("root", "an existing folder", str(self.root))
        real = Path(os.path.realpath(root))
        object.__setattr__(self, "_real", real)
        runs = []
        for run in self.runs:
            p = Path(run)
            if not (p.is_dir() and (is_run_folder(p) or is_study_folder(p))):
                raise OptionError("run_dir", "a run or study folder", str(run))
            try:
                resolve(real, relative(real, p))
            except (ValueError, PathRefused):
                raise OptionError("run_dir", f"a folder inside --root {root}", str(run)) from None
            runs.append(Path(os.path.realpath(p)))
        object.__setattr__(self, "runs", tuple(runs))
        if isinstance(self.port, bool) or not isinstance(self.port, int):
            raise OptionError("port", "an integer in [0, 65535]", self.port)
        if not 0 <= self.port <= 65535:
            raise OptionError("port", "an integer in [0, 65535]", self.port)
        if not str(self.host).strip():
            raise OptionError("host", "an address to bind to, e.g. 127.0.0.1", self.host)
        object.__setattr__(self, "poll", check_range("poll", self.poll, 0.01, 10.0, unit="s"))
        if self.linger is not None:
            object.__setattr__(
                self, "linger", check_range("linger", self.linger, 0.0, 1e7, unit="s")
            )

    @property
    def real_root(self) -> Path:
        """The root's real path."""
        return self._real


# -- the application's state -------------------------------------------------------------
class _State:
    def __init__(self, settings: MonitorSettings) -> None:
        self.settings = settings
        self.root = settings.real_root
        self.index = Index(self.root, list(settings.runs))
        self.index_hub = IndexHub(self.index)
        self.runs: dict[Path, RunHub] = {}
        self.studies: dict[Path, StudyHub] = {}
        self.hosts: set[str] = set()  # Host headers accepted (set once bound)

    def hubs(self) -> list[Hub]:
        return [self.index_hub, *self.runs.values(), *self.studies.values()]


_KEY = web.AppKey("monitor", _State)


def _state(request: web.Request) -> _State:
    return request.app[_KEY]


def _folder(request: web.Request, kind: str) -> tuple[Path, str]:
    """The folder the request names (403 outside the root, 404 if not a ``kind`` folder)."""
    st = _state(request)
    rel = request.match_info.get("path", "")
    try:
        path = resolve(st.root, rel)
    except PathRefused as exc:
        raise web.HTTPForbidden(text=f"refused: {exc}\n") from None
    ok = is_run_folder(path) if kind == "run" else is_study_folder(path)
    if not path.is_dir() or not ok:
        raise web.HTTPNotFound(text=f"no {kind} folder {rel!r} under the root\n")
    return path, relative(st.root, path)


def _run_hub(request: web.Request) -> RunHub:
    st = _state(request)
    path, rel = _folder(request, "run")
    hub = st.runs.get(path)
    if hub is None or hub.closed:
        hub = st.runs[path] = RunHub(path, rel, st.settings.poll)
    return hub


def _study_hub(request: web.Request) -> StudyHub:
    st = _state(request)
    path, _ = _folder(request, "study")
    hub = st.studies.get(path)
    if hub is None or hub.closed:
        hub = st.studies[path] = StudyHub(st.index, path)
    return hub


# -- middlewares ---------------------------------------------------------------------------
Handler = Callable[[web.Request], Awaitable[web.StreamResponse]]


@web.middleware
async def _guard(request: web.Request, handler: Handler) -> web.StreamResponse:
    """GET and HEAD only; the Host header checked on loopback; security headers."""
    if request.method not in ("GET", "HEAD"):
        raise web.HTTPMethodNotAllowed(request.method, ["GET", "HEAD"], text="read-only\n")
    hosts = _state(request).hosts
    if hosts and request.host.lower() not in hosts:
        raise web.HTTPForbidden(text="unexpected Host header\n")
    response = await handler(request)
    response.headers["Content-Security-Policy"] = _CSP
    response.headers["X-Content-Type-Options"] = "nosniff"
    response.headers["Referrer-Policy"] = "no-referrer"
    response.headers["X-Frame-Options"] = "DENY"
    response.headers.setdefault("Cache-Control", "no-store")
    return response


# -- pages and files -----------------------------------------------------------------------
def _static_bytes(name: str) -> bytes:
    return resources.files("workbench.monitor").joinpath("static", name).read_bytes()


def _page(name: str) -> web.Response:
    return web.Response(body=_static_bytes(name), content_type="text/html", charset="utf-8")


async def index_page(request: web.Request) -> web.Response:
    return _page("index.html")


async def run_page(request: web.Request) -> web.Response:
    _folder(request, "run")
    return _page("run.html")


async def study_page(request: web.Request) -> web.Response:
    _folder(request, "study")
    return _page("study.html")


async def static_file(request: web.Request) -> web.StreamResponse:
    name = request.match_info["name"]
    if name == "plotly.min.js":
        response = web.FileResponse(plotly_js(), headers={"Content-Type": "text/javascript"})
        response.headers["Cache-Control"] = "max-age=86400"
        return response
    if name not in _STATIC:
        raise web.HTTPNotFound(text="no such file\n")
    return web.Response(body=_static_bytes(name), content_type=_STATIC[name], charset="utf-8")


async def no_icon(request: web.Request) -> web.Response:
    return web.Response(status=204)


def _json(text: str) -> web.Response:
    return web.Response(text=text, content_type="application/json")


async def api_index(request: web.Request) -> web.Response:
    return _json(await _state(request).index_hub.lines())


async def api_run(request: web.Request) -> web.Response:
    return _json(await _run_hub(request).snapshot())


async def api_study(request: web.Request) -> web.Response:
    return _json(await _study_hub(request).summary())


async def api_figure(request: web.Request) -> web.Response:
    hub = _study_hub(request)
    try:
        n = int(request.query.get("n", "0"))
    except ValueError:
        raise web.HTTPBadRequest(text="n must be an integer\n") from None
    png = await asyncio.to_thread(hub.reader.figure, n)
    if png is None:
        raise web.HTTPNotFound(text="no such figure, or not enough tasks to draw it yet\n")
    return web.Response(body=png, content_type="image/png")


# -- live events ---------------------------------------------------------------------------
async def _stream(request: web.Request, hub: Hub, first: list[Event]) -> web.StreamResponse:
    """One page's event stream (aiohttp-sse's response: headers, pings, a kernel timeout for
    a peer that stopped reading); the frames are the hub's, encoded once for all pages."""
    from aiohttp_sse import sse_response

    q = hub.listen()
    try:
        async with sse_response(request, ping_interval=5.0) as resp:
            for event in first:
                if event is not None:
                    await resp.write(event)
            while True:
                event = await q.get()
                if event is None:
                    break
                await resp.write(event)
    except (ConnectionResetError, asyncio.CancelledError):
        pass
    finally:
        hub.leave(q)
    return resp


async def events_index(request: web.Request) -> web.StreamResponse:
    hub = _state(request).index_hub
    return await _stream(request, hub, [frame("index", await hub.lines())])


async def events_run(request: web.Request) -> web.StreamResponse:
    hub = _run_hub(request)
    hello = json.dumps({"path": hub.rel})
    return await _stream(request, hub, [frame("hello", hello)])


async def events_study(request: web.Request) -> web.StreamResponse:
    hub = _study_hub(request)
    return await _stream(request, hub, [frame("study", await hub.summary())])


# -- the application -----------------------------------------------------------------------
def build_app(settings: MonitorSettings) -> web.Application:
    """The monitor's application for ``settings`` (not yet bound to an address)."""
    app = web.Application(middlewares=[_guard], client_max_size=1024)
    app[_KEY] = _State(settings)
    r = app.router
    r.add_get("/", index_page)
    r.add_get("/run/{path:.+}", run_page)
    r.add_get("/study/{path:.+}", study_page)
    r.add_get("/static/{name}", static_file)
    r.add_get("/favicon.ico", no_icon)
    r.add_get("/api/index", api_index)
    r.add_get("/api/run/{path:.+}", api_run)
    r.add_get("/api/study/{path:.+}", api_study)
    r.add_get("/api/figure/{path:.+}", api_figure)
    r.add_get("/api/events/index", events_index)
    r.add_get("/api/events/run/{path:.+}", events_run)
    r.add_get("/api/events/study/{path:.+}", events_study)

    async def close_streams(app: web.Application) -> None:
        for hub in app[_KEY].hubs():
            hub.close()

    app.on_shutdown.append(close_streams)
    return app


def accept_hosts(app: web.Application, host: str, port: int) -> None:
    """Accept only these Host headers (a loopback bind: its own names) from now on."""
    if not is_loopback(host):
        return
    names = {"127.0.0.1", "localhost", "[::1]", host.lower()}
    if ":" in host and not host.startswith("["):
        names.add(f"[{host.lower()}]")
    app[_KEY].hosts = {f"{n}:{port}" for n in names} | ({n for n in names} if port == 80 else set())


def runs_ended(app: web.Application) -> bool:
    """Whether every folder given on the command line has stopped running."""
    from ..runfolder import run_state

    st = app[_KEY]
    with contextlib.suppress(OSError):
        return all(run_state(p) != "running" for p in st.settings.runs if is_run_folder(p))
    return False
