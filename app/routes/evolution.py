"""Routes of evolution in the worker: start, cancel, resume, the runs, replay and save a run's
genomes, and the live event stream the page follows (``app.evolution_job``)."""

from __future__ import annotations

import asyncio
import json
import time
from typing import Optional

from fastapi import APIRouter, Query, Request
from fastapi.responses import JSONResponse, StreamingResponse

from app.errors import LabError
from app.routes.deps import EvolutionDep, LabDep, WorkerDep
from app.schemas import EvolutionPick, EvolutionResume, EvolutionStart

router = APIRouter(prefix="/api/evolution", tags=["evolution"])


def sse(event: str, data: dict, seq: int) -> str:
    """One server-sent event (``EventSource`` dispatches it by ``event``)."""
    return f"id: {seq}\nevent: {event}\ndata: {json.dumps(data)}\n\n"


@router.get("", summary="The current (or last) evolution: status and every generation's report")
def evolution(evo: EvolutionDep):
    """Status, config, every generation's report, best and champion names."""
    return evo.status()


@router.post("", status_code=202,
             summary="Start an evolution in the worker (one at a time: 409 while one runs)")
def evolution_start(body: EvolutionStart, evo: EvolutionDep, worker: WorkerDep):
    """The new run's status (202)."""
    return JSONResponse(status_code=202, content=evo.start(body.run_config()))


@router.post("/cancel", summary="Cancel the running evolution (after the generation it is "
                                "evaluating; resumable)")
def evolution_cancel(evo: EvolutionDep):
    """The run's status (cancelling)."""
    return evo.cancel()


@router.post("/resume", status_code=202,
             summary="Resume a cancelled or interrupted run from its last checkpoint")
def evolution_resume(evo: EvolutionDep, worker: WorkerDep,
                     body: Optional[EvolutionResume] = None):
    """The resumed run's status (202)."""
    return JSONResponse(status_code=202, content=evo.resume((body or EvolutionResume()).run))


@router.get("/runs", summary="Every run in the data folder, newest first")
def evolution_runs(evo: EvolutionDep):
    """The runs folder and its runs."""
    return {"folder": str(evo.runs_dir), "runs": evo.runs()}


@router.post("/replay", summary="Replay a run's best individual in the scene (also while the "
                                "run goes on)")
def evolution_replay(evo: EvolutionDep, lab: LabDep, body: Optional[EvolutionPick] = None):
    """The lab state with the run's genome playing session 1."""
    body = body or EvolutionPick()
    if body.name is not None:  # a name given and silently dropped would be a surprise
        raise LabError("replay takes run and generation only; name is save's (the library "
                       "name to save under)")
    lab.start_trial(genome=evo.genome_name(body.run, body.generation), session=1, play=True,
                    origin="script")
    return lab.snapshot()


@router.post("/save", status_code=201,
             summary="Save a run's champion (or the best of a generation) into the library")
def evolution_save(evo: EvolutionDep, body: Optional[EvolutionPick] = None):
    """The saved genome's library entry (201)."""
    body = body or EvolutionPick()
    return JSONResponse(status_code=201, content=evo.save(body.name, body.run, body.generation))


@router.get("/events", response_class=StreamingResponse,
            summary="Server-sent events: a snapshot, then every generation and status change")
async def evolution_events(request: Request, evo: EvolutionDep, follow: bool = Query(
        True, description="false: the snapshot only, then the stream ends")):
    """The event stream (text/event-stream)."""
    config = request.app.state.config

    stopping = request.app.state.stopping  # set when the server is asked to stop

    async def stream():
        snapshot = evo.status()
        seq = snapshot["seq"]
        yield sse("snapshot", {"kind": "snapshot", "state": snapshot}, seq)
        beat = time.monotonic()
        while follow:
            if stopping.is_set() or await request.is_disconnected():
                return  # a stopping server ends its streams (the browser reconnects later)
            for e in evo.events_since(seq):
                seq = e["seq"]
                yield sse(e["kind"], e, seq)
                beat = time.monotonic()
            if time.monotonic() - beat > config.sse_heartbeat_s:
                beat = time.monotonic()
                yield ": keep-alive\n\n"
            await asyncio.sleep(config.sse_poll_s)

    return StreamingResponse(stream(), media_type="text/event-stream",
                             headers={"Cache-Control": "no-cache"})
