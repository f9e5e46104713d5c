"""Routes of the trial and its controls: the lab's state, genome (and its graph), controls, the
current trial (start, play, pause, step, reset, cut, clamp), its trace and the finished
trials."""

from __future__ import annotations

from typing import Optional

from fastapi import APIRouter, Query

from app.routes.deps import EvolutionDep, LabDep, LibraryDep, MaybeWorkerDep, SceneDep
from app.schemas import (
    ClampRequest,
    ControlsPatch,
    GenomeChoice,
    LesionPatch,
    StepRequest,
    TrialStart,
)

router = APIRouter(prefix="/api", tags=["trial and controls"])
NO_WORKER = {"alive": False, "pid": None, "restarts": 0, "last_death": None}


@router.get("/state", summary="The whole lab state (what every tab shows)")
def get_state(lab: LabDep, worker: MaybeWorkerDep, scene: SceneDep, evolution: EvolutionDep):
    """The lab, its controls and limits, the trial, the worker, the scene and the evolution."""
    d = lab.snapshot()
    d["worker"] = {**(worker.status() if worker else NO_WORKER),
                   # every queued and running job, and the last finished ones
                   "jobs": worker.recent(5) if worker else []}
    d["scene"] = scene.stats()
    d["evolution"] = evolution.status(with_history=False)
    return d


@router.get("/genomes", summary="Every genome the lab can load: shipped and saved")
def genomes(lab: LabDep, library: LibraryDep):
    """The library's genomes (shipped, saved, from the command line) and the loaded one."""
    return {"folder": str(library.folder), "saved_folder": str(library.saved),
            "current": lab.genome_name, "genomes": library.listing()}


@router.post("/genome", summary="Load a genome (starts a paused session-1 trial)")
def select_genome(body: GenomeChoice, lab: LabDep):
    """The lab state after loading the genome."""
    lab.select_genome(body.name)
    return lab.snapshot()


@router.get("/genome/graph", summary="The loaded genome's graph: neurons by role, enabled "
                                   "connections, graph measures (MODEL.md section 10)")
def genome_graph(lab: LabDep):
    """Every neuron with its role (a masked genome's from the levels that emerged), the
    enabled connections as [i, j, w_ij] (from j into i), engine.graph.graph_measures
    (connections, modularity Q, the separator between TNs and motors, emerged bottleneck),
    the bottlenecks the level controls cut, and why they are off (null: they work)."""
    return lab.graph()


@router.post("/controls", summary="Speed (now), noise, seed and TN sliders (next trial)")
def controls(body: ControlsPatch, lab: LabDep):
    """The controls after the change."""
    speed = {"speed": body.speed} if "speed" in body.model_fields_set else {}
    lab.update_controls(sensor_noise=body.sensor_noise, motor_noise=body.motor_noise,
                        seed=body.seed, tn0=body.tn0, **speed)
    return lab.snapshot()["controls"]


@router.post("/trial", summary="Start a trial from home (replaces the current one)")
def start_trial(body: TrialStart, lab: LabDep):
    """The new trial."""
    lab.start_trial(**body.lab_arguments())
    return lab.trial_status()


@router.get("/trial", summary="The current trial: step, pose, lesion, clamp, outcome")
def trial(lab: LabDep):
    """The current trial."""
    return lab.trial_status()


@router.post("/play", summary="Play the current trial at the lab's speed")
def play(lab: LabDep):
    """The trial, playing."""
    lab.play()
    return lab.trial_status()


@router.post("/pause", summary="Pause the current trial")
def pause(lab: LabDep):
    """The trial, paused."""
    lab.pause()
    return lab.trial_status()


@router.post("/step", summary="Pause and advance the current trial by some steps")
def step(lab: LabDep, body: Optional[StepRequest] = None):
    """The trial after the steps."""
    lab.step((body or StepRequest()).steps)
    return lab.trial_status()


@router.post("/reset", summary="The current trial again from home, paused")
def reset(lab: LabDep):
    """The new trial (the same setup, from home)."""
    lab.reset()
    return lab.trial_status()


@router.post("/lesion", summary="Cut or restore a level (from the running trial's next step)")
def lesion(body: LesionPatch, lab: LabDep):
    """The trial with its levels now."""
    lab.set_lesion(cut_upper=body.cut_upper, cut_lower=body.cut_lower,
                   cut_bottlenecks=body.cut_bottlenecks)
    return lab.trial_status()


@router.post("/clamp", summary="Clamp the BNs (from the running trial's next step)")
def clamp(body: ClampRequest, lab: LabDep):
    """The trial with its clamp now."""
    lab.set_clamp(body.bn, body.bottleneck)
    return lab.trial_status()


@router.get("/trace", summary="The current trial's per-step record, from step `since`")
def trace(lab: LabDep, since: int = Query(0, ge=0), trial_id: Optional[int] = Query(None)):
    """Per-step activity, inputs, commands and poses, and the marks up to the shown step."""
    from app.figures import NEURON_COLOURS, SENSOR_COLOURS

    d = lab.trace(since, trial_id)
    d["colours"] = {"neurons": NEURON_COLOURS, "sensors": list(SENSOR_COLOURS)}
    return d


@router.get("/history", summary="Outcomes of the last finished trials")
def history(lab: LabDep):
    """The last finished trials, oldest first."""
    return {"trials": list(lab.history)}


@router.get("/scene", summary="The 3-D scene: viser port, connected viewers, frame rate")
def scene(scene: SceneDep):
    """Frames pushed, viewers, port and the last frame."""
    return scene.stats()
