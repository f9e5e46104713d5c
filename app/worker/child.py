"""The worker process's side: run jobs from the request queue, in order, until told to stop.

One-shot jobs run to the end (their progress reports are where a cancel or a stop is heard);
a background job (an evolution) advances one step whenever no other job waits, so a map asked
for meanwhile is computed between two generations. The process exits when asked, when its
parent process is gone, and never on Ctrl-C (the parent stops it in order).

A watchdog thread ends the process within ``PARENT_POLL_S`` of its parent's death, whatever
the main thread is doing: computing (the kernels release the GIL), waiting for a request, or
blocked sending a result into a pipe nobody reads any more (the process holds that pipe's
read end too, so the write never fails, and a normal exit would wait for it forever). It exits
with ``os._exit``: no clean-up can block; every file the worker writes is written atomically,
and the kernel releases a run folder's lock.
"""

from __future__ import annotations

import multiprocessing
import os
import queue
import signal
import threading
import time
import traceback

from app.worker.kinds import Background, kind_of
from app.worker.protocol import (
    Cancel,
    Cancelled,
    Failed,
    Progress,
    Ready,
    Result,
    Started,
    Stop,
    Stopped,
    Submit,
)

PROGRESS_EVERY_S = 0.1  # at most this often a progress reply per job (and always the last)
PARENT_POLL_S = 0.25  # how often the watchdog looks for the parent
ORPHAN_EXIT_STATUS = 3  # the exit status of a worker whose parent died


class _Cancelled(Exception):
    pass


class _Stop(Exception):
    pass


def _failure(job_id: int, e: Exception) -> Failed:
    msg = str(e) if isinstance(e, ValueError) else f"{type(e).__name__}: {e}"
    return Failed(job_id, msg, traceback.format_exc())


class WorkerLoop:
    """The state of one worker process: waiting jobs, cancelled ids, the background job."""

    def __init__(self, requests, replies, threads: int):
        self.requests, self.replies, self.threads = requests, replies, threads
        self.pending: list[Submit] = []
        self.cancelled: set[int] = set()
        self.stop = False
        self.background: Background | None = None
        self.background_kind = None

    def handle(self, msg) -> None:
        """Take one request."""
        if isinstance(msg, Stop):
            self.stop = True
        elif isinstance(msg, Cancel):
            self.cancelled.add(msg.job_id)
        elif isinstance(msg, Submit):
            self.pending.append(msg)
        else:
            raise TypeError(f"not a worker request: {msg!r}")

    def drain(self) -> None:
        """Take every request that has arrived."""
        while True:
            try:
                self.handle(self.requests.get_nowait())
            except queue.Empty:
                return

    def run(self) -> None:
        """Serve until told to stop (or the parent is gone)."""
        parent = multiprocessing.parent_process()
        self.replies.put(Ready(os.getpid()))
        while not self.stop:
            if not self.pending and self.background is None:
                try:
                    self.handle(self.requests.get(timeout=0.5))
                except queue.Empty:
                    if parent is not None and not parent.is_alive():
                        break
                continue
            self.drain()
            if self.stop:
                break
            if self.pending:
                self._start(self.pending.pop(0))
            else:
                self._step_background()
        if self.background is not None:
            self.background.close()
        self.replies.put(Stopped(os.getpid()))

    def _start(self, msg: Submit) -> None:
        job_id, job = msg.job_id, msg.job
        if job_id in self.cancelled:
            self.replies.put(Cancelled(job_id))
            return
        kind = kind_of(job)
        if kind.background:
            if self.background is not None:
                self.replies.put(Failed(job_id, f"another {self.background_kind.title} is "
                                        f"running in the worker (job {self.background.job_id});"
                                        " one at a time"))
                return
            self.replies.put(Started(job_id))
            try:
                self.background = kind.begin(job_id, job, self.threads)
            except Exception as e:
                self.replies.put(_failure(job_id, e))
                return
            self.background_kind = kind
            for reply in self.background.opening():
                self.replies.put(reply)
            return
        self.replies.put(Started(job_id))
        try:
            result = kind.run(job, self.threads, self._progress_of(job_id))
        except _Cancelled:
            self.replies.put(Cancelled(job_id))
        except _Stop:
            self.replies.put(Cancelled(job_id))
            self.stop = True
        except Exception as e:  # the job's own error: report it, keep serving
            self.replies.put(_failure(job_id, e))
        else:
            self.replies.put(Result(job_id, result))

    def _progress_of(self, job_id: int):
        last = [0.0]

        def progress(done: int, total: int) -> None:
            self.drain()
            if self.stop:
                raise _Stop()
            if job_id in self.cancelled:
                raise _Cancelled()
            now = time.monotonic()
            if now - last[0] > PROGRESS_EVERY_S or done == total:
                last[0] = now
                self.replies.put(Progress(job_id, int(done), int(total)))
        return progress

    def _step_background(self) -> None:
        bg = self.background
        if bg.job_id in self.cancelled:
            self._end_background()
            self.replies.put(Cancelled(bg.job_id))
            return
        try:
            for reply in bg.step():
                self.replies.put(reply)
        except Exception as e:
            self.replies.put(_failure(bg.job_id, e))
            self._end_background()
            return
        if bg.done:
            self._end_background()

    def _end_background(self) -> None:
        self.background.close()
        self.background = None
        self.background_kind = None


def parent_gone(parent_pid: int, sentinel=None) -> bool:
    """Whether the process that started this one has died (re-parented, or its sentinel
    pipe closed)."""
    if os.getppid() != parent_pid:
        return True
    if sentinel is not None:
        from multiprocessing.connection import wait

        try:
            return bool(wait([sentinel], timeout=0))
        except (OSError, ValueError):
            return True
    return False


def start_watchdog(parent_pid: int | None = None, poll_s: float = PARENT_POLL_S,
                   exit=os._exit) -> threading.Thread:
    """A daemon thread that ends this process (``exit(ORPHAN_EXIT_STATUS)``) as soon as its
    parent is gone."""
    parent_pid = os.getppid() if parent_pid is None else parent_pid
    parent = multiprocessing.parent_process()
    sentinel = getattr(parent, "sentinel", None) if parent is not None else None

    def watch() -> None:
        from multiprocessing.connection import wait

        while True:
            if sentinel is not None:
                try:
                    wait([sentinel], timeout=poll_s)
                except (OSError, ValueError):
                    time.sleep(poll_s)
            else:
                time.sleep(poll_s)
            if parent_gone(parent_pid, sentinel):
                exit(ORPHAN_EXIT_STATUS)
                return

    t = threading.Thread(target=watch, name="worker-parent-watchdog", daemon=True)
    t.start()
    return t


def worker_main(requests, replies, threads: int) -> None:
    """The worker process's entry point."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group: the parent
    # stops us in order instead
    start_watchdog()
    WorkerLoop(requests, replies, threads).run()
