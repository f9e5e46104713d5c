"""Routes of maps and jobs: TN and BN maps, the TN map's boundary dimension and batches
computed in the worker, the job table and its queue (bounded: ``app.limits.MAX_QUEUED_JOBS``,
then 429; an identical map or dimension request already queued or running is answered with
that job)."""

from __future__ import annotations

from typing import Literal

from fastapi import APIRouter
from fastapi.responses import JSONResponse

from app.errors import LabError
from app.lab import Lab
from app.lab.maps import fingerprint
from app.routes.deps import JobsDep, LabDep, MaybeWorkerDep, WorkerDep, need_worker
from app.schemas import BatchRequest, MapRequest, TnDimensionRequest
from app.worker import BatchJob, BnMapJob, TnDimensionJob, TnMapJob, Worker
from engine.constants import BN_CLAMP_RANGE
from engine.live import tn0_range

router = APIRouter(prefix="/api", tags=["maps and jobs"])


def submit_map(kind: Literal["tn", "bn"], body: MapRequest, lab: Lab, worker: Worker,
               current: tuple | None = None) -> dict:
    """Show the current genome's ``kind`` map of these settings if it is kept (an entry with
    ``"cached": true``), else submit it to the worker (its job entry). ``current``: the
    (name, genome) to map, taken by the caller (default: the lab's now)."""
    name, genome = current or lab.current_genome("a BN clamp map" if kind == "bn" else None)
    window = body.window_or_default
    _check_replayable(kind, window)
    settings = dict(grid=body.grid, window=list(window), sensor_noise=body.sensor_noise,
                    motor_noise=body.motor_noise, seed=body.seed, session=body.session)
    kept = lab.show_cached_map(kind, genome=name, **settings)
    if kept is not None:
        return {"id": kept["job"], "kind": f"{kind}_map", "status": "done", "cached": True,
                "genome": name, "grid": body.grid, "window": list(window)}
    genome_dict = genome.to_dict()
    common = dict(genome=genome_dict, genome_name=name, grid=body.grid, window=window,
                  sensor_noise=body.sensor_noise, motor_noise=body.motor_noise, seed=body.seed)
    job = TnMapJob(**common) if kind == "tn" else BnMapJob(**common, session=body.session)
    # the same map of the same genome (by name, whose result it is stored under, and by
    # behaviour, its fingerprint: a name may be re-used) is the same job
    key = (f"{kind}_map", name, fingerprint(genome), body.grid, tuple(window),
           body.sensor_noise, body.motor_noise, body.seed, body.session if kind == "bn" else None)

    def done(entry):
        lab.store_map(kind, name, {"job": entry["id"], "genome": name, **settings,
                                   "map": entry["result"]["map"],
                                   "figure": entry["result"]["figure"]}, genome)

    return worker.submit(job, {"genome": name, "grid": body.grid, "window": list(window)},
                         on_result=done, key=key)


def _check_replayable(kind: Literal["tn", "bn"], window) -> None:
    """A map of the lab lies within the range its cells are replayed in (a click on a cell
    starts a trial from its TN pair, or with its BN clamp): a cell outside would be shown and
    then refused when clicked; ``ctrnn-lab tn-map`` takes any window."""
    lo, hi = tn0_range() if kind == "tn" else BN_CLAMP_RANGE
    x0, x1, y0, y1 = window
    if min(x0, y0) < lo or max(x1, y1) > hi:
        what = "TN" if kind == "tn" else "BN clamp"
        raise LabError(f"window must lie within the {what} range [{lo:g}, {hi:g}] on both "
                       f"axes (a cell is replayed from its values), got {x0:g}..{x1:g}, "
                       f"{y0:g}..{y1:g}")


def _submit_map(kind: Literal["tn", "bn"], body: MapRequest, lab: Lab, worker: Worker):
    entry = submit_map(kind, body, lab, worker)
    return JSONResponse(status_code=200 if entry.get("cached") else 202, content=entry)


@router.post("/maps/tn", status_code=202,
             summary="Compute a TN initial-state map (Fig. 6) in the worker")
def tn_map(body: MapRequest, lab: LabDep, worker: WorkerDep):
    """The job (202); its result is stored as the genome's latest TN map."""
    return _submit_map("tn", body, lab, worker)


@router.post("/maps/bn", status_code=202,
             summary="Compute a BN clamp map (Fig. 4) in the worker")
def bn_map(body: MapRequest, lab: LabDep, worker: WorkerDep):
    """The job (202); its result is stored as the genome's latest BN map."""
    return _submit_map("bn", body, lab, worker)


@router.post("/maps/tn/dimension", status_code=202,
             summary="The boundary dimension of the current genome's TN map over a window "
                     "(MODEL.md section 11), in the worker")
def tn_dimension(body: TnDimensionRequest, lab: LabDep, worker: MaybeWorkerDep):
    """The job (202; its result: ``engine.tn_dimension``'s alpha, alpha_se,
    boundary_dimension and per level eps, n_points, n_uncertain, fraction_uncertain, with a
    figure), or, where the same genome, window and settings were computed before, that
    result at once (200, ``"cached": true``). The same request queued or running is answered
    with that job. Without a genome: 409; without a worker: 422."""
    name, genome = lab.current_genome()
    window = tuple(body.window_or_default)
    settings = (window, body.max_points, body.levels, body.seed)
    describe = {"genome": name, "window": list(window), "max_points": body.max_points,
                "levels": body.levels, "seed": body.seed}
    with lab.lock:
        kept = lab.maps.find_result(name, "tn_dimension", settings)
    if kept is not None:
        return JSONResponse(status_code=200, content={
            "id": kept["job"], "kind": "tn_dimension", "status": "done", "cached": True,
            **describe, "result": kept["result"]})
    worker = need_worker(worker)
    genome_dict = genome.to_dict()
    job = TnDimensionJob(genome_dict, name, window, body.max_points, body.levels, body.seed)

    def done(entry):
        with lab.lock:
            lab.maps.keep_result(name, "tn_dimension", settings,
                                 {"job": entry["id"], "result": entry["result"]}, genome)

    entry = worker.submit(job, describe, on_result=done,
                          key=("tn_dimension", name, fingerprint(genome), *settings))
    return JSONResponse(status_code=202, content=entry)


@router.get("/maps/{kind}", summary="The latest finished map of the current genome")
def get_map(kind: Literal["tn", "bn"], lab: LabDep):
    """Job, grid, window, genome, noise settings and the map's cells (outcome, sequence,
    steps per cell)."""
    return {k: v for k, v in lab.latest_map(kind).items() if k != "figure"}


@router.get("/maps/{kind}/figure", summary="That map as a plotly figure (app.figures)")
def get_map_figure(kind: Literal["tn", "bn"], lab: LabDep):
    """Job, grid, window and figure."""
    entry = lab.latest_map(kind)
    return {"job": entry["job"], "grid": entry["grid"], "window": entry["window"],
            "figure": entry["figure"]}


@router.post("/batch", status_code=202,
             summary="Re-evaluate the genome N times with fresh noise, in the worker")
def batch(body: BatchRequest, lab: LabDep, worker: WorkerDep):
    """The job (202); its result has every repeat's goals and the mean."""
    name, genome = lab.current_genome()
    job = BatchJob(genome.to_dict(), name, body.repeats, body.seed, body.sensor_noise,
                   body.motor_noise)
    entry = worker.submit(job, {"genome": name, "repeats": body.repeats})
    return JSONResponse(status_code=202, content=entry)


@router.get("/queue", summary="The worker's queue: queued and running jobs, and how many may "
                             "wait (then 429)")
def job_queue(worker: MaybeWorkerDep):
    """Queued jobs in the order they run, running ones, and ``max_queued``; each can be
    cancelled (``POST /api/jobs/{id}/cancel``)."""
    if worker is None:
        return {"max_queued": 0, "queued": [], "running": []}
    return worker.queue()


@router.get("/jobs", summary="Jobs of the worker (without their results)")
def jobs(worker: MaybeWorkerDep):
    """Every job kept."""
    return {"jobs": worker.listing() if worker else []}


@router.get("/jobs/{job_id}", summary="One job: status, progress and, when done, result")
def job(job_id: int, jobs: JobsDep):
    """The job (with its result once done)."""
    return jobs.job(job_id)


@router.post("/jobs/{job_id}/cancel", summary="Cancel a queued or running job")
def cancel(job_id: int, jobs: JobsDep):
    """The job, cancelling."""
    return jobs.cancel(job_id)
