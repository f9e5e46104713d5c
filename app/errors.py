"""Errors a lab user can fix: each carries the HTTP status it maps to and a message that says
what is wrong (the server turns them into 4xx answers with an ``error`` field)."""

from __future__ import annotations


class LabError(Exception):
    """A request the lab cannot honour; ``status`` is the HTTP status it maps to."""

    status = 422

    def __init__(self, message: str, status: int | None = None):
        super().__init__(message)
        self.message = message
        if status is not None:
            self.status = status


class BadRequest(LabError):
    status = 400


class Forbidden(LabError):
    status = 403


class NotFound(LabError):
    status = 404


class Conflict(LabError):
    status = 409


class TooLarge(LabError):
    status = 413
