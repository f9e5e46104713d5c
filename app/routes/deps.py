"""What a route needs from the running app, as FastAPI dependencies (``Annotated`` types).

The lifespan (``app.server``) puts the lab's objects on ``app.state``; a route names what it
needs (``lab: LabDep``) instead of reaching into ``request.app.state`` itself.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from app.errors import LabError
from app.evolution_job import EvolutionManager
from app.lab import Lab
from app.library import GenomeLibrary
from app.scene import LabScene
from app.worker import Worker


def get_lab(request: Request) -> Lab:
    """The lab state."""
    return request.app.state.lab


def get_library(request: Request) -> GenomeLibrary:
    """The genome library."""
    return request.app.state.library


def get_evolution(request: Request) -> EvolutionManager:
    """The evolution manager."""
    return request.app.state.evolution


def get_scene(request: Request) -> LabScene:
    """The 3-D scene."""
    return request.app.state.scene


def get_worker_or_none(request: Request) -> Worker | None:
    """The worker, or None where the lab runs without one."""
    return request.app.state.worker


def need_worker(w: Worker | None) -> Worker:
    """``w``, the lab's worker, ready for jobs.

    Args:
        w: the worker, or None where the lab runs without one.

    Raises:
        LabError: 422, the worker is not running.
    """
    if w is None or not w.available:
        raise LabError("the background worker is not running (maps, batches and "
                       "evolution need it)")
    return w


def get_worker(request: Request) -> Worker:
    """The worker, ready for jobs (422 where it is not running)."""
    return need_worker(request.app.state.worker)


def get_job_table(request: Request) -> Worker:
    """The worker's job table (422 where the lab runs without a worker)."""
    w = request.app.state.worker
    if w is None:
        raise LabError("the background worker is not running (maps and batches need it)")
    return w


LabDep = Annotated[Lab, Depends(get_lab)]
LibraryDep = Annotated[GenomeLibrary, Depends(get_library)]
EvolutionDep = Annotated[EvolutionManager, Depends(get_evolution)]
SceneDep = Annotated[LabScene, Depends(get_scene)]
WorkerDep = Annotated[Worker, Depends(get_worker)]
MaybeWorkerDep = Annotated[Worker | None, Depends(get_worker_or_none)]
JobsDep = Annotated[Worker, Depends(get_job_table)]
