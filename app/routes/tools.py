"""Routes of the page's trial tools: the same trial with new noise, to the end at once, the
scene's mark of a step of the trace, N noisy repeats in the worker, and the maps a genome
opens with."""

from __future__ import annotations

from dataclasses import replace

from fastapi import APIRouter
from fastapi.responses import JSONResponse

from app.lab import Lab
from app.lab.lab import fresh_seed
from app.lab.maps import fingerprint
from app.routes.deps import LabDep, SceneDep, WorkerDep
from app.routes.maps import submit_map
from app.schemas import AgainRequest, MapRequest, MarkerRequest, RepeatRequest
from app.worker import Worker
from app.worker.kinds import RepeatJob
from engine.live import levels_unavailable

router = APIRouter(prefix="/api", tags=["trial and controls"])

DEFAULT_GRID = 21  # the paper's grid: the maps a genome opens with


@router.post("/trial/again", summary="The current trial's setup again with new noise "
                                     "(a fresh seed, or the one given)")
def trial_again(lab: LabDep, body: AgainRequest | None = None):
    """The new trial (the same TN pair, levels, noise switches, cuts and clamps at their
    steps; another seed)."""
    body = body or AgainRequest()
    lab.again(body.seed, play=body.play)
    return lab.trial_status()


@router.post("/trial/finish", summary="Compute the current trial to its end and show the end")
def trial_finish(lab: LabDep):
    """The trial, done."""
    lab.finish()
    return lab.trial_status()


@router.post("/scene/marker", summary="Mark the robot's pose at a step of the current trial "
                                      "in the 3-D scene (null: no mark)")
def scene_marker(body: MarkerRequest, lab: LabDep, scene: SceneDep):
    """The step marked (within the steps shown) and its pose."""
    if body.step is None:
        scene.mark(None)
        return {"step": None, "pose": None}
    step, pose, trial_id = lab.pose_at_step(body.step)
    scene.mark(pose, f"step {step}", trial_id)
    return {"step": step, "pose": {"x_mm": pose[0], "y_mm": pose[1], "heading_rad": pose[2]}}


@router.post("/repeat", status_code=202,
             summary="Run the current trial's setup N times with fresh noise, in the worker")
def repeat(lab: LabDep, worker: WorkerDep, body: RepeatRequest | None = None):
    """The job (202); its result has each repeat's seed and outcome, the outcomes counted
    and how many reached a goal."""
    body = body or RepeatRequest()
    name, genome = lab.current_genome()
    setup = lab.current_setup()
    sensor = setup.sensor_noise if body.sensor_noise is None else body.sensor_noise
    motor = setup.motor_noise if body.motor_noise is None else body.motor_noise
    if body.sensor_noise is None and body.motor_noise is None and not (sensor or motor):
        sensor = motor = True  # noise off: every repeat would be the same trial
    setup = replace(setup, sensor_noise=sensor, motor_noise=motor)
    seeds = tuple(fresh_seed() for _ in range(body.repeats))
    job = RepeatJob(genome.to_dict(), name, setup.to_dict(), seeds)
    entry = worker.submit(job, {"genome": name, "genome_fingerprint": fingerprint(genome),
                                "repeats": body.repeats, "setup": setup.to_dict()},
                          on_result=lambda _e: lab.worker_ready())
    return JSONResponse(status_code=202, content=entry)


def default_maps(lab: Lab, worker: Worker) -> list[dict]:
    """Make sure the current genome's maps at the paper's grid (the TN map; the BN map where
    the network has levels) are shown, computing those not kept and not computing already
    (``submit_map`` answers with the job of the same map of the same genome, by content,
    where one is queued or running)."""
    # one genome for both maps, taken once: a genome switched meanwhile (another tab) must
    # not get the TN map queued for one genome and the BN map refused for the next
    name, genome = lab.current_genome()
    kinds = ["tn"] + (["bn"] if levels_unavailable(genome.params.topology) is None else [])
    return [submit_map(kind, MapRequest(grid=DEFAULT_GRID), lab, worker, (name, genome))
            for kind in kinds]


@router.post("/maps/defaults", summary="The current genome's maps at the paper's grid (21 x 21):"
                                       " shown if kept, else computed in the worker")
def maps_defaults(lab: LabDep, worker: WorkerDep):
    """The jobs (or kept maps) of the TN map and, for a network with levels, the BN map."""
    return {"maps": default_maps(lab, worker)}
