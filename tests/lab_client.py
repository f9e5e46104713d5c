"""An in-process lab for API tests: the real app and worker process behind FastAPI's TestClient."""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path

from fastapi.testclient import TestClient

from app.server import LabConfig, create_app


@contextmanager
def lab_client(genome_dir: Path, genome: str, data_dir: Path):
    """A TestClient of a lab on ``genome_dir`` showing ``genome``, once its worker is ready.

    One worker thread and no viser port of its own (``viser_port=0``); requests come from
    http://127.0.0.1, as a page of the lab's own would.
    """
    app = create_app(LabConfig(genome_dir=genome_dir, genome=genome, viser_port=0,
                               worker_threads=1, data_dir=data_dir))
    with TestClient(app, base_url="http://127.0.0.1") as c:
        assert c.app.state.worker.ready.wait(60), "the worker process did not start"
        yield c


def assert_error(r, status: int, *words: str) -> str:
    """The response has ``status`` and an ``error`` message holding every one of ``words``
    (case aside); the message."""
    assert r.status_code == status, (r.status_code, r.text)
    msg = r.json()["error"]
    for w in words:
        assert w.lower() in msg.lower(), (w, msg)
    return msg
