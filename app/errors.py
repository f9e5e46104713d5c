"""Errors a lab user can fix, and the one table that maps each engine error to its HTTP status.

The lab's own errors (``LabError`` and its subclasses) carry their status. The engine raises
its own classes (a ``LesionError`` for a cut on a network without levels, a ``TrialSetupError``
for TN initial states out of range, ...); ``ERROR_STATUS`` says what each one means over HTTP,
and ``install_error_handlers`` registers one handler per class, so no route catches and
translates errors itself. Every answer is ``{"error": message}`` with a message that says what
is wrong; a 500 is a bug.
"""

from __future__ import annotations

from engine.analysis import AnalysisError
from engine.conditions import ConditionError
from engine.evolution import RunError, RunNameError, RunNotFound
from engine.genome_file import GenomeFileError
from engine.live import TrialSetupError
from engine.trial import LesionError


class LabError(Exception):
    """A request the lab cannot honour; ``status`` is the HTTP status it maps to."""

    status = 422

    def __init__(self, message: str, status: int | None = None):
        super().__init__(message)
        self.message = message
        if status is not None:
            self.status = status


class BadRequest(LabError):
    """400: a malformed name or request."""

    status = 400


class Forbidden(LabError):
    """403: a write the lab never makes (a shipped genome)."""

    status = 403


class NotFound(LabError):
    """404: no such genome, run, job or map."""

    status = 404


class Conflict(LabError):
    """409: not now, or not for this genome (a running evolution, a network without levels)."""

    status = 409


class UnknownJob(NotFound):
    """404: no such job in the worker's table (never submitted, or finished long ago)."""


class TooLarge(LabError):
    """413: more bytes than a genome file may hold."""

    status = 413


class QueueFull(LabError):
    """429: the worker's queue holds as many jobs as it takes; wait, or cancel some."""

    status = 429


#: Each engine error class and its HTTP status; the nearest class in an error's MRO decides,
#: so a subclass listed here wins over its base.
ERROR_STATUS: dict[type[Exception], int] = {
    RunNameError: 400,
    RunNotFound: 404,
    LesionError: 409,
    TrialSetupError: 422,
    AnalysisError: 422,
    ConditionError: 422,
    RunError: 422,
    GenomeFileError: 422,
}


def status_of(exc: Exception) -> int:
    """The HTTP status of a lab or engine error (the nearest class in ``ERROR_STATUS``)."""
    if isinstance(exc, LabError):
        return exc.status
    for cls in type(exc).__mro__:
        if cls in ERROR_STATUS:
            return ERROR_STATUS[cls]
    raise TypeError(f"{type(exc).__name__} is not an error the lab answers") from exc


def message_of(exc: Exception) -> str:
    """The message an error answer carries."""
    return exc.message if isinstance(exc, LabError) else str(exc)


def install_error_handlers(app) -> None:
    """Answer every ``LabError`` and every class of ``ERROR_STATUS`` with its status, and the
    framework's own refusals (no such path, a method a path does not take) in the same form."""
    from fastapi.responses import JSONResponse
    from starlette.exceptions import HTTPException

    async def handler(request, exc):
        return JSONResponse(status_code=status_of(exc), content={"error": message_of(exc)})

    async def http_error(request, exc: HTTPException):
        path = request.url.path[:200]
        message = {404: f"no endpoint {path} (the API is listed at /docs)",
                   405: f"{request.method[:20]} is not a method of {path}"}.get(
            exc.status_code, str(exc.detail))
        return JSONResponse(status_code=exc.status_code, content={"error": message},
                            headers=getattr(exc, "headers", None))

    for cls in (LabError, *ERROR_STATUS):
        app.add_exception_handler(cls, handler)
    app.add_exception_handler(HTTPException, http_error)
