"""The messages between the server (the parent) and its worker process (the child).

Every message is a frozen dataclass, pickled over a ``multiprocessing`` queue: the parent sends
``Submit`` (a job of a kind of ``app.worker.kinds``), ``Cancel`` and ``Stop``; the child answers
``Ready`` once, then per job ``Started``, any number of ``Progress`` (and, for an evolution,
``EvolutionState`` and ``Generation``), and one of ``Result``, ``Failed`` or ``Cancelled``;
``Stopped`` when it exits. A reply's ``event`` is the name a job's listener hears it by.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Union

# --- parent -> child ---------------------------------------------------------------------------

@dataclass(frozen=True)
class Submit:
    """Run ``job`` (a job dataclass of ``app.worker.kinds``) under the parent's ``job_id``."""

    job_id: int
    job: Any


@dataclass(frozen=True)
class Cancel:
    """Cancel job ``job_id`` (queued: dropped; running: at its next progress report)."""

    job_id: int


@dataclass(frozen=True)
class Stop:
    """Exit: a running job is abandoned at its next progress report."""


Request = Union[Submit, Cancel, Stop]


# --- child -> parent ---------------------------------------------------------------------------

@dataclass(frozen=True)
class Ready:
    """The worker process runs and reads requests."""

    pid: int


@dataclass(frozen=True)
class Stopped:
    """The worker process is about to exit (asked to, or its parent is gone)."""

    pid: int


@dataclass(frozen=True)
class JobReply:
    """A reply about one job; ``event`` is what a listener hears it as."""

    job_id: int
    event: ClassVar[str] = ""

    def data(self):
        """What a listener receives with the event."""
        return None


@dataclass(frozen=True)
class Started(JobReply):
    """The job left the queue and runs."""

    event: ClassVar[str] = "started"


@dataclass(frozen=True)
class Progress(JobReply):
    """``done`` of ``total`` units of the job are finished."""

    done: int = 0
    total: int = 0
    event: ClassVar[str] = "progress"


@dataclass(frozen=True)
class EvolutionState(JobReply):
    """An evolution (re)started: where its checkpoint stands, with every generation so far."""

    generation: int = 0
    generations: int = 0
    history: tuple = ()
    event: ClassVar[str] = "evolution"

    def data(self) -> dict:
        """``{"generation", "generations", "history"}``."""
        return {"generation": self.generation, "generations": self.generations,
                "history": list(self.history)}


@dataclass(frozen=True)
class Generation(JobReply):
    """An evolution finished a generation (``engine.evolution.GenerationReport.to_dict``)."""

    report: dict = None
    event: ClassVar[str] = "generation"

    def data(self) -> dict:
        """The generation's report."""
        return self.report


@dataclass(frozen=True)
class Result(JobReply):
    """The job is done; ``result`` is its JSON result."""

    result: dict = None
    event: ClassVar[str] = "result"

    def data(self) -> dict:
        """The job's result."""
        return self.result


@dataclass(frozen=True)
class Failed(JobReply):
    """The job raised; ``message`` says why (``traceback`` for the log)."""

    message: str = ""
    traceback: str = ""
    event: ClassVar[str] = "error"

    def data(self) -> str:
        """The reason."""
        return self.message


@dataclass(frozen=True)
class Cancelled(JobReply):
    """The job was cancelled (or abandoned by a stop)."""

    event: ClassVar[str] = "cancelled"


Reply = Union[Ready, Stopped, JobReply]
