"""The lab's web server: every action of the lab as an HTTP endpoint, and the page at ``/``.

``create_app(LabConfig(...))`` builds the FastAPI app. Nothing starts at import: the lab state,
the viser scene server, the replay loop and the worker process start in the app's lifespan and
stop with it (so tests, and ``ctrnn-lab serve``, own their lifetime). The browser is one client
of this API; scripts are others (the OpenAPI page at ``/docs`` lists every endpoint).

Beyond the trial and the maps: the genome library (``/api/library``: shipped genomes read-only,
saved and uploaded ones in the server's data folder, ``app.library``), evolution in the worker
(``/api/evolution``, its generation reports streamed as server-sent events,
``app.evolution_job``) and the worker's health (``/api/state``'s ``worker``: a worker that dies
is replaced, ``app.worker``).

Pydantic models live only here, at the HTTP edge: they parse requests into the plain values
that ``app.state.Lab`` checks against the engine's ranges. Every mistake a caller can make is
a 4xx answer whose ``error`` says what is wrong; a 500 is a bug.
"""

from __future__ import annotations

import asyncio
import json
import time
from contextlib import asynccontextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Optional, Union

from fastapi import FastAPI, Query, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, StreamingResponse
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, ConfigDict, Field

from app.errors import TooLarge
from app.library import MAX_UPLOAD_BYTES, GenomeLibrary, check_file_name, default_data_dir
from app.resources import shipped_genomes_dir, static_dir
from app.state import Lab, LabError, NotFound

STATIC_DIR = static_dir()
DEFAULT_GENOME_DIR = shipped_genomes_dir()
DEFAULT_GENOME = "bottleneck-best"


@dataclass
class LabConfig:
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


# --- request bodies ----------------------------------------------------------------------------

class _Body(BaseModel):
    model_config = ConfigDict(extra="forbid")


Pair = tuple[float, float]


class GenomeChoice(_Body):
    name: str = Field(description="a genome file's name in the genome folder, without .json")


class ControlsPatch(_Body):
    speed: Optional[Union[float, Literal["max"]]] = Field(
        None, description="times real time, 0.25-32 (1 = one 32 ms step per 32 ms), or 'max'")
    sensor_noise: Optional[bool] = None
    motor_noise: Optional[bool] = None
    seed: Optional[int] = Field(None, description="noise seed of the next trials")
    tn0: Optional[Pair] = Field(None, description="TN slider values (next trial)")


class TrialStart(_Body):
    session: Optional[int] = Field(None, description="start from this evolved TN pair (1-12)")
    tn0: Optional[Pair] = Field(None, description="or from these TN initial states")
    bn_clamp: Optional[Pair] = Field(None, description="BN gammas held the whole trial; "
                                     "null: none; absent: the lab's clamp control")
    cut_upper: Optional[bool] = None
    cut_lower: Optional[bool] = None
    stop_at_checkpoint: bool = Field(False, description="end the trial at P1 / P2 (BN map)")
    play: bool = True
    origin: Literal["controls", "session", "tn-map", "bn-map", "url", "script"] = "script"
    genome: Optional[str] = Field(None, description="load this genome first (a shared URL)")
    sensor_noise: Optional[bool] = Field(None, description="sensor noise of this trial and "
                                         "the next ones (absent: the lab's control)")
    motor_noise: Optional[bool] = None
    seed: Optional[int] = Field(None, description="noise seed of this trial and the next ones")
    schedule: Optional[list[dict]] = Field(
        None, description="cuts and clamps at given steps: {step, kind: 'lesion', cut_upper, "
                          "cut_lower} or {step, kind: 'clamp', bn: [BN1, BN2] or null}")


class StepRequest(_Body):
    steps: int = Field(1, description="control steps to advance (the trial pauses)")


class LesionPatch(_Body):
    cut_upper: Optional[bool] = None
    cut_lower: Optional[bool] = None


class ClampRequest(_Body):
    bn: Optional[Pair] = Field(..., description="BN1, BN2 gamma in [-10, 10]; null releases")


class MapRequest(_Body):
    grid: int = Field(21, description="cells per side")
    window: Optional[tuple[float, float, float, float]] = Field(
        None, description="x0, x1, y0, y1 (default [-10, 10]^2)")
    sensor_noise: bool = False
    motor_noise: bool = False
    seed: int = 0
    session: int = Field(1, description="BN map only: the session whose TN pair starts the "
                                        "(cut) upper level")


class EvolutionStart(_Body):
    network: Literal["bottleneck", "full"] = "bottleneck"
    seed: int = Field(1, description="the run's seed (MODEL.md section 6)")
    generations: int = Field(200, description="generations to evolve (the paper: 200)")
    set: list[str] = Field([], description="conditions other than the model's default, "
                                           "as NAME=VALUE (as evolve --set)")


class EvolutionResume(_Body):
    run: Optional[str] = Field(None, description="the run to resume (default: the last one)")


class EvolutionPick(_Body):
    run: Optional[str] = Field(None, description="default: the current run")
    generation: Optional[int] = Field(None, description="the best of this generation "
                                      "(default: the champion of a finished run, else the "
                                      "newest generation's best)")
    name: Optional[str] = Field(None, description="save: the library name "
                                                  "(default RUN-champion or RUN-genN)")


class BatchRequest(_Body):
    repeats: int = Field(10, description="evaluations of 12 sessions x 2 trials")
    seed: int = 0
    sensor_noise: bool = True
    motor_noise: bool = True


# --- the app ------------------------------------------------------------------------------------

def _error(status: int, message: str, **extra) -> JSONResponse:
    return JSONResponse(status_code=status, content={"error": message, **extra})


def _validation_message(errors) -> str:
    parts = []
    for e in errors:
        loc = ".".join(str(x) for x in e.get("loc", ()) if x != "body") or "body"
        msg = e.get("msg", "invalid")
        if e.get("type") == "json_invalid":
            ctx = e.get("ctx", {}).get("error", "")
            msg = f"the body is not valid JSON ({ctx})" if ctx else "the body is not valid JSON"
            loc = "body"
        parts.append(f"{loc}: {msg}")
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


def _sse(event: str, data: dict, seq: int) -> str:
    """One server-sent event (``EventSource`` dispatches it by ``event``)."""
    return f"id: {seq}\nevent: {event}\ndata: {json.dumps(data)}\n\n"


def create_app(config: LabConfig | None = None) -> FastAPI:
    config = config or LabConfig()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        import viser

        from app.replay import ReplayLoop
        from app.scene import LabScene
        from app.worker import Worker

        from app.evolution_job import EvolutionManager

        started = time.monotonic()
        data_dir = Path(config.data_dir) if config.data_dir is not None else default_data_dir()
        library = GenomeLibrary(config.genome_dir, config.extra_genomes,
                                saved=data_dir / "genomes", runs=data_dir / "runs")
        lab = Lab(config.genome_dir, config.genome, library=library)
        lab.warm_up()
        worker = None
        if config.worker:
            worker = Worker(config.worker_threads)
            worker.start()
        evolution = EvolutionManager(worker, data_dir / "runs", library)
        server = viser.ViserServer(host=config.host, port=config.viser_port, verbose=False)
        scene = LabScene(server)
        if lab.genome is not None:
            from engine.maze import build_maze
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
            replay.stop()
            if worker is not None:
                worker.stop()
            server.stop()

    app = FastAPI(title="ctrnn-lab", lifespan=lifespan,
                  description="The lab of Paine & Tani (2005): an evolved CTRNN drives a "
                              "simulated Khepera II through an 8-goal H-maze. Every action of "
                              "the page is an endpoint here, so experiments can be scripted.")

    @app.exception_handler(LabError)
    async def lab_error(request: Request, exc: LabError):
        return _error(exc.status, exc.message)

    @app.exception_handler(RequestValidationError)
    async def validation_error(request: Request, exc: RequestValidationError):
        errors = exc.errors()
        return _error(422, _validation_message(errors), detail=_jsonable(errors))

    def lab_of(request: Request) -> Lab:
        return request.app.state.lab

    def worker_of(request: Request):
        w = request.app.state.worker
        if w is None or not w.available:
            raise LabError("the background worker is not running (maps, batches and "
                           "evolution need it)")
        return w

    def jobs_of(request: Request):
        w = request.app.state.worker
        if w is None:
            raise LabError("the background worker is not running (maps and batches need it)")
        return w

    # --- page and assets -----------------------------------------------------------------
    @app.get("/", include_in_schema=False)
    def index():
        return FileResponse(STATIC_DIR / "index.html")

    @app.get("/vendor/plotly.min.js", include_in_schema=False)
    def plotly_js():
        import plotly
        path = Path(plotly.__file__).parent / "package_data" / "plotly.min.js"
        return FileResponse(path, media_type="application/javascript",
                            headers={"Cache-Control": "max-age=86400"})

    app.mount("/static", StaticFiles(directory=STATIC_DIR), name="static")

    # --- state ------------------------------------------------------------------------------
    @app.get("/api/state", summary="The whole lab state (what every tab shows)")
    def get_state(request: Request):
        d = lab_of(request).snapshot()
        w = request.app.state.worker
        d["worker"] = {**(w.status() if w else {"alive": False, "pid": None, "restarts": 0,
                                                "last_death": None}),
                       "jobs": w.listing()[-5:] if w else []}
        d["scene"] = request.app.state.scene.stats()
        d["evolution"] = request.app.state.evolution.status(with_history=False)
        return d

    @app.get("/api/genomes", summary="Every genome the lab can load: shipped and saved")
    def genomes(request: Request):
        lab = lab_of(request)
        return {"folder": str(lab.library.folder), "saved_folder": str(lab.library.saved),
                "current": lab.genome_name, "genomes": lab.library.listing()}

    @app.post("/api/genome", summary="Load a genome (starts a paused session-1 trial)")
    def select_genome(body: GenomeChoice, request: Request):
        lab = lab_of(request)
        lab.select_genome(body.name)
        return lab.snapshot()

    @app.post("/api/controls", summary="Speed (now), noise, seed and TN sliders (next trial)")
    def controls(body: ControlsPatch, request: Request):
        lab = lab_of(request)
        kw = {}
        if "speed" in body.model_fields_set:
            if body.speed is None:
                raise LabError("speed must be a number 0.25-32 or 'max'")
            kw["speed"] = body.speed
        lab.update_controls(sensor_noise=body.sensor_noise, motor_noise=body.motor_noise,
                            seed=body.seed, tn0=body.tn0, **kw)
        return lab.snapshot()["controls"]

    # --- trials -----------------------------------------------------------------------------
    @app.post("/api/trial", summary="Start a trial from home (replaces the current one)")
    def start_trial(body: TrialStart, request: Request):
        lab = lab_of(request)
        if body.session is not None and body.tn0 is not None:
            raise LabError("give a session or TN initial states (tn0), not both")
        kw = {}
        if "bn_clamp" in body.model_fields_set:
            kw["bn_clamp"] = body.bn_clamp
        lab.start_trial(session=body.session, tn0=body.tn0, cut_upper=body.cut_upper,
                        cut_lower=body.cut_lower, stop_at_checkpoint=body.stop_at_checkpoint,
                        play=body.play, origin=body.origin, genome=body.genome,
                        sensor_noise=body.sensor_noise, motor_noise=body.motor_noise,
                        seed=body.seed, schedule=body.schedule, **kw)
        return lab.trial_status()

    @app.get("/api/trial", summary="The current trial: step, pose, lesion, clamp, outcome")
    def trial(request: Request):
        return lab_of(request).trial_status()

    @app.post("/api/play", summary="Play the current trial at the lab's speed")
    def play(request: Request):
        lab_of(request).play()
        return lab_of(request).trial_status()

    @app.post("/api/pause", summary="Pause the current trial")
    def pause(request: Request):
        lab_of(request).pause()
        return lab_of(request).trial_status()

    @app.post("/api/step", summary="Pause and advance the current trial by some steps")
    def step(request: Request, body: Optional[StepRequest] = None):
        lab_of(request).step((body or StepRequest()).steps)
        return lab_of(request).trial_status()

    @app.post("/api/reset", summary="The current trial again from home, paused")
    def reset(request: Request):
        lab_of(request).reset()
        return lab_of(request).trial_status()

    @app.post("/api/lesion", summary="Cut or restore a level (from the running trial's next step)")
    def lesion(body: LesionPatch, request: Request):
        lab = lab_of(request)
        lab.set_lesion(cut_upper=body.cut_upper, cut_lower=body.cut_lower)
        return lab.trial_status()

    @app.post("/api/clamp", summary="Clamp the BNs (from the running trial's next step)")
    def clamp(body: ClampRequest, request: Request):
        lab = lab_of(request)
        lab.set_clamp(body.bn)
        return lab.trial_status()

    @app.get("/api/trace", summary="The current trial's per-step record, from step `since`")
    def trace(request: Request, since: int = Query(0, ge=0),
              trial_id: Optional[int] = Query(None)):
        from app.figures import NEURON_COLOURS, SENSOR_COLOURS

        d = lab_of(request).trace(since, trial_id)
        d["colours"] = {"neurons": NEURON_COLOURS, "sensors": list(SENSOR_COLOURS)}
        return d

    @app.get("/api/history", summary="Outcomes of the last finished trials")
    def history(request: Request):
        return {"trials": list(lab_of(request).history)}

    @app.get("/api/scene", summary="The 3-D scene: viser port, connected viewers, frame rate")
    def scene(request: Request):
        return request.app.state.scene.stats()

    # --- maps and batches (in the worker) -----------------------------------------------------
    def _map_job(kind: str, body: MapRequest, request: Request):
        from engine.analysis import DEFAULT_WINDOW, AnalysisError, grid_axes

        lab = lab_of(request)
        worker = worker_of(request)
        window = tuple(body.window) if body.window is not None else DEFAULT_WINDOW
        try:
            grid_axes(body.grid, window)
        except AnalysisError as e:
            raise LabError(str(e)) from None
        if body.seed < 0:
            raise LabError(f"seed must be >= 0, got {body.seed}")
        name, genome = lab.current_genome("a BN clamp map" if kind == "bn_map" else None)
        n = genome.params.tn0.shape[0]
        if kind == "bn_map" and not 1 <= body.session <= n:
            raise LabError(f"session must be 1-{n}, got {body.session}")
        payload = {"genome": genome.to_dict(), "genome_name": name, "grid": body.grid,
                   "window": window, "sensor_noise": body.sensor_noise,
                   "motor_noise": body.motor_noise, "seed": body.seed, "session": body.session}
        short = "tn" if kind == "tn_map" else "bn"

        def done(job):
            lab.store_map(short, name, {"job": job["id"], "grid": body.grid, "genome": name,
                                        "map": job["result"]["map"],
                                        "figure": job["result"]["figure"]})

        job = worker.submit(kind, payload, {"genome": name, "grid": body.grid,
                                            "window": list(window)}, on_result=done)
        return JSONResponse(status_code=202, content=job)

    @app.post("/api/maps/tn", status_code=202,
              summary="Compute a TN initial-state map (Fig. 6) in the worker")
    def tn_map(body: MapRequest, request: Request):
        return _map_job("tn_map", body, request)

    @app.post("/api/maps/bn", status_code=202,
              summary="Compute a BN clamp map (Fig. 4) in the worker")
    def bn_map(body: MapRequest, request: Request):
        return _map_job("bn_map", body, request)

    @app.get("/api/maps/{kind}", summary="The latest finished map of the current genome")
    def get_map(kind: Literal["tn", "bn"], request: Request):
        entry = lab_of(request).latest_map(kind)
        return {k: v for k, v in entry.items() if k != "figure"}

    @app.get("/api/maps/{kind}/figure", summary="That map as a plotly figure (app.figures)")
    def get_map_figure(kind: Literal["tn", "bn"], request: Request):
        entry = lab_of(request).latest_map(kind)
        return {"job": entry["job"], "figure": entry["figure"]}

    @app.post("/api/batch", status_code=202,
              summary="Re-evaluate the genome N times with fresh noise, in the worker")
    def batch(body: BatchRequest, request: Request):
        from app.worker import MAX_REPEATS

        lab = lab_of(request)
        worker = worker_of(request)
        if not 1 <= body.repeats <= MAX_REPEATS:
            raise LabError(f"repeats must be 1-{MAX_REPEATS}, got {body.repeats}")
        if body.seed < 0:
            raise LabError(f"seed must be >= 0, got {body.seed}")
        name, genome = lab.current_genome()
        payload = {"genome": genome.to_dict(), "genome_name": name, "repeats": body.repeats,
                   "seed": body.seed, "sensor_noise": body.sensor_noise,
                   "motor_noise": body.motor_noise}
        job = worker.submit("batch", payload, {"genome": name, "repeats": body.repeats})
        return JSONResponse(status_code=202, content=job)

    @app.get("/api/jobs", summary="Jobs of the worker (without their results)")
    def jobs(request: Request):
        w = request.app.state.worker
        return {"jobs": w.listing() if w else []}

    @app.get("/api/jobs/{job_id}", summary="One job: status, progress and, when done, result")
    def job(job_id: int, request: Request):
        try:
            return jobs_of(request).job(job_id)
        except KeyError:
            raise NotFound(f"no job {job_id} (finished jobs are kept a while)") from None

    @app.post("/api/jobs/{job_id}/cancel", summary="Cancel a queued or running job")
    def cancel(job_id: int, request: Request):
        try:
            return jobs_of(request).cancel(job_id)
        except KeyError:
            raise NotFound(f"no job {job_id}") from None

    # --- the genome library ---------------------------------------------------------------------
    def library_of(request: Request) -> GenomeLibrary:
        return request.app.state.library

    @app.get("/api/library", summary="The genome library: shipped (read-only) and saved "
                                     "genomes with their metadata")
    def library(request: Request):
        lib = library_of(request)
        return {"shipped_folder": str(lib.folder), "saved_folder": str(lib.saved),
                "max_upload_bytes": MAX_UPLOAD_BYTES, "current": lab_of(request).genome_name,
                "genomes": lib.listing()}

    @app.post("/api/library", status_code=201,
              summary="Upload a genome file: the request body is the file, ?filename=NAME.json",
              description="The file is checked exactly as loading it would be (format and "
                          "model version, network kind, bit count, parameters, conditions); a "
                          "refused file changes nothing. 400: a bad file name; 409: the name "
                          "is taken; 413: larger than the limit; 422: not a usable genome.")
    async def upload(request: Request,
                     filename: str = Query(..., description="the file's name, NAME.json")):
        lib = library_of(request)
        name = check_file_name(filename)
        await run_in_threadpool(lib.check_new, name)
        too_large = (f"{filename}: more than {MAX_UPLOAD_BYTES} bytes, the most a genome file "
                     "may hold; nothing was saved")
        declared = request.headers.get("content-length", "")
        if declared.isdigit() and int(declared) > MAX_UPLOAD_BYTES:
            raise TooLarge(too_large)  # refused before reading a byte of it
        data = bytearray()
        async for chunk in request.stream():  # a body without a length: stop at the limit
            data += chunk
            if len(data) > MAX_UPLOAD_BYTES:
                raise TooLarge(too_large)
        entry = await run_in_threadpool(lib.add, filename, bytes(data))
        return JSONResponse(status_code=201, content=entry)

    @app.get("/api/library/{name}", summary="One genome's metadata")
    def library_entry(name: str, request: Request):
        return library_of(request).entry(name)

    @app.get("/api/library/{name}/file", summary="Download a genome file")
    def library_file(name: str, request: Request):
        path = library_of(request).file_path(name)
        filename = name.replace(":", "-") + ".json"  # run:RUN:GEN -> run-RUN-GEN.json
        return FileResponse(path, media_type="application/json", filename=filename)

    @app.delete("/api/library/{name}", summary="Delete a saved genome (shipped ones are "
                                               "read-only)")
    def library_delete(name: str, request: Request):
        library_of(request).delete(name)
        return {"deleted": name}

    # --- evolution (in the worker) --------------------------------------------------------------
    def evolution_of(request: Request):
        return request.app.state.evolution

    @app.get("/api/evolution", summary="The current (or last) evolution: status and every "
                                       "generation's report")
    def evolution(request: Request):
        return evolution_of(request).status()

    @app.post("/api/evolution", status_code=202,
              summary="Start an evolution in the worker (one at a time: 409 while one runs)")
    def evolution_start(body: EvolutionStart, request: Request):
        worker_of(request)
        d = evolution_of(request).start(body.network, body.seed, body.generations, body.set)
        return JSONResponse(status_code=202, content=d)

    @app.post("/api/evolution/cancel", summary="Cancel the running evolution (after the "
                                               "generation it is evaluating; resumable)")
    def evolution_cancel(request: Request):
        return evolution_of(request).cancel()

    @app.post("/api/evolution/resume", status_code=202,
              summary="Resume a cancelled or interrupted run from its last checkpoint")
    def evolution_resume(request: Request, body: Optional[EvolutionResume] = None):
        worker_of(request)
        d = evolution_of(request).resume((body or EvolutionResume()).run)
        return JSONResponse(status_code=202, content=d)

    @app.get("/api/evolution/runs", summary="Every run in the data folder, newest first")
    def evolution_runs(request: Request):
        return {"folder": str(evolution_of(request).runs_dir),
                "runs": evolution_of(request).runs()}

    @app.post("/api/evolution/replay", summary="Replay a run's best individual in the scene "
                                               "(also while the run goes on)")
    def evolution_replay(request: Request, body: Optional[EvolutionPick] = None):
        body = body or EvolutionPick()
        name = evolution_of(request).genome_name(body.run, body.generation)
        lab = lab_of(request)
        lab.start_trial(genome=name, session=1, play=True, origin="script")
        return lab.snapshot()

    @app.post("/api/evolution/save", status_code=201,
              summary="Save a run's champion (or the best of a generation) into the library")
    def evolution_save(request: Request, body: Optional[EvolutionPick] = None):
        body = body or EvolutionPick()
        entry = evolution_of(request).save(body.name, body.run, body.generation)
        return JSONResponse(status_code=201, content=entry)

    @app.get("/api/evolution/events",
             summary="Server-sent events: a snapshot, then every generation and status change",
             response_class=StreamingResponse)
    async def evolution_events(request: Request, follow: bool = Query(
            True, description="false: the snapshot only, then the stream ends")):
        evo = evolution_of(request)

        async def stream():
            snapshot = evo.status()
            seq = snapshot["seq"]
            yield _sse("snapshot", {"kind": "snapshot", "state": snapshot}, seq)
            beat = time.monotonic()
            while follow:
                if await request.is_disconnected():
                    return
                for e in evo.events_since(seq):
                    seq = e["seq"]
                    yield _sse(e["kind"], e, seq)
                    beat = time.monotonic()
                if time.monotonic() - beat > config.sse_heartbeat_s:
                    beat = time.monotonic()
                    yield ": keep-alive\n\n"
                await asyncio.sleep(config.sse_poll_s)

        return StreamingResponse(stream(), media_type="text/event-stream",
                                 headers={"Cache-Control": "no-cache"})

    return app

