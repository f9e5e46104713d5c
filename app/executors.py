"""Where a study's runs execute: a local process pool or a Dask cluster.

The engine's ``run_experiment`` takes any ``RunExecutor`` (``engine.experiment``); the
command line chooses one of these. A Dask scheduler runs pickled code sent by its clients and
unpickles what its workers return: connect only to a scheduler you trust.
"""

from __future__ import annotations

import re
import socket
import struct
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from multiprocessing import get_context
from typing import Callable, Iterator

#: The scheduler addresses accepted: tcp://HOST:PORT (a host name, IPv4 or [IPv6]).
SCHEDULER_RE = re.compile(r"tcp://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):([0-9]{1,5})")
#: A Dask message's first 8 bytes give its length; a larger one is not a Dask handshake.
_MAX_HANDSHAKE_BYTES = 1 << 24


class ExecutorError(ValueError):
    """An executor that cannot be set up; the message says why."""


class ProcessPoolRunExecutor:
    """Runs in ``workers`` spawned processes (numba's threads do not survive a fork)."""

    remote = False

    def __init__(self, workers: int):
        self.workers = max(1, int(workers))

    def map_unordered(self, fn: Callable, calls: list[tuple]) -> Iterator:
        """Submit every call; yield each result as its process finishes it."""
        if not calls:
            return
        with ProcessPoolExecutor(max_workers=min(self.workers, len(calls)),
                                 mp_context=get_context("spawn")) as pool:
            pending = {pool.submit(fn, *args) for args in calls}
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    yield fut.result()


def parse_scheduler(address: str) -> tuple[str, int]:
    """``tcp://host:port`` -> (host, port), or ExecutorError saying what is accepted."""
    m = SCHEDULER_RE.fullmatch(address.strip())
    if not m or not 0 < int(m.group(2)) < 65536:
        raise ExecutorError(f"--scheduler must be tcp://HOST:PORT (e.g. tcp://10.0.0.5:8786), "
                            f"got {address[:80]!r}")
    return m.group(1).strip("[]"), int(m.group(2))


def probe_scheduler(address: str, timeout_s: float = 5.0) -> None:
    """Check that a Dask scheduler answers at ``address`` before a client connects.

    A Dask server greets each new connection with a handshake whose first 8 bytes are its
    length; something else listening there (a web server waits for a request, another
    protocol sends a banner) would otherwise be read as a huge length by the Dask client.
    """
    host, port = parse_scheduler(address)
    try:
        with socket.create_connection((host, port), timeout=timeout_s) as sock:
            sock.settimeout(timeout_s)
            head = b""
            while len(head) < 8:
                chunk = sock.recv(8 - len(head))
                if not chunk:
                    break
                head += chunk
    except socket.timeout:
        raise ExecutorError(f"no Dask scheduler answered at {address} within {timeout_s:g} s "
                            "(something listens there but sent no Dask handshake)") from None
    except OSError as e:
        raise ExecutorError(f"cannot reach the Dask scheduler at {address}: "
                            f"{e.strerror or e}") from None
    if len(head) < 8:
        raise ExecutorError(f"{address} closed the connection: not a Dask scheduler")
    (length,) = struct.unpack("<Q", head)
    if length > _MAX_HANDSHAKE_BYTES:
        raise ExecutorError(f"{address} does not speak Dask's protocol (its greeting announces "
                            f"{length} bytes)")


class DaskRunExecutor:
    """Runs on an existing Dask cluster. ``remote``: each run evolves in a scratch folder on
    its worker and returns its files, which the client writes into the study folder."""

    remote = True

    def __init__(self, address: str, timeout_s: float = 10.0):
        probe_scheduler(address, timeout_s=min(timeout_s, 5.0))
        self.address = address
        self.timeout_s = timeout_s

    def map_unordered(self, fn: Callable, calls: list[tuple]) -> Iterator:
        """Submit every call to the cluster; yield each result as it arrives."""
        from dask.distributed import Client, as_completed

        try:
            client = Client(self.address, timeout=f"{self.timeout_s:g}s")
        except (OSError, TimeoutError) as e:
            raise ExecutorError(f"cannot reach the Dask scheduler at {self.address}: "
                                f"{e}") from None
        try:
            futures = [client.submit(fn, *args, pure=False) for args in calls]
            for fut in as_completed(futures):
                yield fut.result()
        finally:
            client.close()
