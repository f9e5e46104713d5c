"""The lab's web server: every action of the lab as an HTTP endpoint, and the page at ``/``.

``create_app(LabConfig(...))`` builds the FastAPI app from its routers (``app.routes``: trial
and controls, maps and jobs, library, evolution) and the one error table (``app.errors``).
Nothing starts at import: the lab state, the viser scene server, the replay loop and the worker
process start in the app's lifespan and stop with it (so tests, and ``ctrnn-lab serve``, own
their lifetime). The browser is one client of this API; scripts are others (the OpenAPI page at
``/docs`` lists every endpoint).

Every request passes the lab's door first (``app.security``): the Host must name the lab, a
change must come from the lab's own page (or from a client that is not a browser), bodies are
JSON of bounded size and nesting, and a lab bound to anything but loopback requires its token.
Request bodies are pydantic models (``app.schemas``), only here at the HTTP edge; their bounds
are the engine's. Every mistake a caller can make is a 4xx answer whose ``error`` says what is
wrong; a 500 is a bug.
"""

from __future__ import annotations

import threading
import time
from contextlib import asynccontextmanager
from dataclasses import dataclass
from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from app.errors import install_error_handlers
from app.lab.pacing import Clock
from app.resources import shipped_genomes_dir, static_dir
from app.routes import API_ROUTERS
from app.routes.page import mount_page
from app.security import TOKEN_HEADER, DoorPolicy, LabGuard, is_loopback, new_token

STATIC_DIR = static_dir()
DEFAULT_GENOME_DIR = shipped_genomes_dir()
DEFAULT_GENOME = "bottleneck-best"
WORKER_STOP_S = 0.5  # how long a stopping lab waits for its worker before it terminates it


@dataclass
class LabConfig:
    """How to build a lab: genome folder and preferred genome, ports, worker, data folder."""

    genome_dir: Path = DEFAULT_GENOME_DIR
    genome: str | None = DEFAULT_GENOME  # falls back to the first usable genome
    host: str = "127.0.0.1"
    viser_port: int = 8080  # taken: viser moves to the next free port (read back after start)
    worker: bool = True
    worker_threads: int | None = None
    fps: float = 60.0
    extra_genomes: tuple = ()  # genome files outside the folder (serve --genome PATH)
    # the user's data: saved genomes in DATA/genomes, evolution runs in DATA/runs
    # (None: default_data_dir(), ~/.local/share/ctrnn-lab)
    data_dir: Path | None = None
    sse_poll_s: float = 0.1  # how often an event stream looks for new events
    sse_heartbeat_s: float = 15.0
    clock: Clock = time.monotonic  # the lab's pacing clock (tests pass a fake one)
    # the token every /api request must carry (app.security); None on loopback, and a fresh
    # one is made for a lab bound to anything else
    token: str | None = None
    allow_hosts: tuple = ()  # more Host names the lab answers to (serve --allow-host)


#: pydantic's prefix to the message of a ValueError a validator raised: the message is the
#: lab's own, written for the user, and reads without it.
_VALUE_ERROR_PREFIX = "Value error, "


def _validation_message(errors) -> str:
    """One line for the user: each error as ``field: message``. A model-wide check (no field
    but the body) names its fields in its own message, so that one stands alone."""
    parts = []
    for e in errors:
        loc = ".".join(str(x) for x in e.get("loc", ()) if x != "body")
        msg = e.get("msg", "invalid")
        if e.get("type") == "value_error" and msg.startswith(_VALUE_ERROR_PREFIX):
            msg = msg[len(_VALUE_ERROR_PREFIX):]
        if e.get("type") == "json_invalid":
            ctx = e.get("ctx", {}).get("error", "")
            msg = f"the body is not valid JSON ({ctx})" if ctx else "the body is not valid JSON"
            loc = "body"
        elif not loc and e.get("type") != "value_error":
            loc = "body"
        parts.append(f"{loc}: {msg}" if loc else msg)
    return "; ".join(parts) or "invalid request"


def _jsonable(errors):
    out = []
    for e in errors:
        e = dict(e)
        e.pop("ctx", None)
        e.pop("url", None)
        if "input" in e:
            e["input"] = repr(e["input"])[:200]
        out.append(e)
    return out


async def _validation_error(request: Request, exc: RequestValidationError):
    errors = exc.errors()
    return JSONResponse(status_code=422, content={"error": _validation_message(errors),
                                                  "detail": _jsonable(errors)})


@asynccontextmanager
async def lifespan(app: FastAPI):
    """Start the lab's parts (and stop them, in order, when the app stops)."""
    import viser

    from app.evolution_job import EvolutionManager
    from app.lab import Lab
    from app.library import GenomeLibrary, default_data_dir
    from app.replay import ReplayLoop
    from app.scene import LabScene
    from app.worker import Worker
    from engine.maze import build_maze

    config: LabConfig = app.state.config
    started = time.monotonic()
    data_dir = Path(config.data_dir) if config.data_dir is not None else default_data_dir()
    library = GenomeLibrary(config.genome_dir, config.extra_genomes,
                            saved=data_dir / "genomes", runs=data_dir / "runs")
    lab = Lab(config.genome_dir, config.genome, library=library, clock=config.clock)
    lab.warm_up()
    worker = None
    if config.worker:
        worker = Worker(config.worker_threads)
        worker.start()
    evolution = EvolutionManager(worker, data_dir / "runs", library)
    server = viser.ViserServer(host=config.host, port=config.viser_port, verbose=False)
    scene = LabScene(server)
    if lab.genome is not None:
        scene.build(build_maze(lab.genome.conditions))
    replay = ReplayLoop(lab, scene, config.fps)
    replay.start()
    app.state.lab, app.state.scene, app.state.worker = lab, scene, worker
    app.state.library, app.state.evolution, app.state.data_dir = library, evolution, data_dir
    app.state.viser, app.state.replay = server, replay
    app.state.started_s = time.monotonic() - started
    try:
        yield
    finally:
        # within the 3 s a stop may take: event streams end, the worker is asked to stop and
        # terminated if it does not within WORKER_STOP_S (a map is abandoned; an evolution
        # resumes from its last checkpoint, every write being atomic), then the scene
        app.state.stopping.set()
        replay.stop()
        if worker is not None:
            worker.stop(timeout=WORKER_STOP_S)
        server.stop()


def _document_token(app: FastAPI) -> None:
    """Name the token in the OpenAPI schema, so that /docs has an *Authorize* button."""
    from fastapi.openapi.utils import get_openapi

    def openapi():
        if app.openapi_schema is None:
            schema = get_openapi(title=app.title, version=app.version,
                                 description=app.description, routes=app.routes)
            schema.setdefault("components", {})["securitySchemes"] = {
                "labToken": {"type": "apiKey", "in": "header", "name": TOKEN_HEADER}}
            schema["security"] = [{"labToken": []}]
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi


def create_app(config: LabConfig | None = None) -> FastAPI:
    """The lab's FastAPI app (its parts start in the lifespan)."""
    app = FastAPI(title="ctrnn-lab", lifespan=lifespan,
                  description="The lab of Paine & Tani (2005): an evolved CTRNN drives a "
                              "simulated Khepera II through an 8-goal H-maze. Every action of "
                              "the page is an endpoint here, so experiments can be scripted.")
    config = app.state.config = config or LabConfig()
    app.state.stopping = threading.Event()  # set when the lab is asked to stop
    if config.token is None and not is_loopback(config.host):
        config.token = new_token()
    app.add_middleware(LabGuard, policy=DoorPolicy.for_host(config.host, config.token,
                                                            tuple(config.allow_hosts)))
    if config.token is not None:
        _document_token(app)
    install_error_handlers(app)
    app.add_exception_handler(RequestValidationError, _validation_error)
    for router in API_ROUTERS:
        app.include_router(router)
    mount_page(app, STATIC_DIR)
    return app
