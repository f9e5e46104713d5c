"""The server's side of the worker: start and supervise the worker process, submit jobs, keep
their status.

The process is started with ``multiprocessing.get_context("spawn")``: forking a process whose
numba threads have started can deadlock the child. Requests go to it over one queue and
replies come back over another (``app.worker.protocol``); a thread of the server reads the
replies and keeps the job table.

Supervision: a thread of the server watches the process. If it dies (killed, out of memory),
the server records why, starts a new process and re-sends what was not finished: queued jobs
as they were, a running job of a kind that says how (``JobKind.after_death``: an evolution
resumes from its checkpoint); any other running job is marked failed with the reason. An
evolution whose worker dies ``MAX_RESUMES`` times fails instead.

The queue is bounded and visible: at most ``MAX_QUEUED_JOBS`` jobs wait (another is refused
with ``QueueFull``, 429, and the reason); a job submitted with a ``key`` equal to that of a job
queued or running is answered with that job instead of queueing a second one (an identical map
asked for twice); ``queue()`` lists the queued and running jobs, and ``cancel`` cancels each.
"""

from __future__ import annotations

import itertools
import multiprocessing
import os
import queue
import signal
import threading
import time
import traceback

from app.errors import QueueFull, UnknownJob
from app.limits import MAX_QUEUED_JOBS
from app.worker.child import worker_main
from app.worker.kinds import JOB_KINDS, kind_of
from app.worker.protocol import (
    Cancel,
    Cancelled,
    Failed,
    JobReply,
    Progress,
    Ready,
    Result,
    Started,
    Stop,
    Stopped,
    Submit,
)

KEEP_JOBS = 20  # finished jobs whose results are kept
MAX_RESUMES = 3  # worker deaths one resumable job survives
FINISHED = ("done", "failed", "cancelled")
WAITING = ("queued", "running")  # a job another identical one is answered with
QUICK_DEATH_S = 10.0  # a worker dead this soon after its start died starting


def default_threads() -> int:
    """Leave one core to the server (and the replay loop) where there are several."""
    return max(1, (os.cpu_count() or 1) - 1)


def describe_exit(exitcode: int | None) -> str:
    """Why a process ended, in words ("it was killed by SIGKILL (killed, or out of memory)")."""
    if exitcode is None:
        return "it stopped answering"
    if exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = f"signal {-exitcode}"
        why = " (killed, or out of memory)" if -exitcode == signal.SIGKILL else ""
        return f"it was killed by {name}{why}"
    return f"it exited with status {exitcode}"


class _Incarnation:
    """One worker process with its two queues and the thread that reads its replies."""

    def __init__(self, ctx, threads: int, number: int, on_reply):
        self.number = number
        self.requests = ctx.Queue()
        self.replies = ctx.Queue()
        self.process = ctx.Process(target=worker_main, name="ctrnn-lab-worker",
                                   args=(self.requests, self.replies, threads), daemon=True)
        self.process.start()
        self.started = time.monotonic()
        self.reader = threading.Thread(target=self._read, args=(on_reply,),
                                       name=f"lab-worker-replies-{number}", daemon=True)
        self.closing = False
        self.reader.start()

    def _read(self, on_reply) -> None:
        while True:
            try:
                msg = self.replies.get(timeout=0.5)
            except queue.Empty:
                if self.closing or not self.process.is_alive():
                    return
                continue
            except (EOFError, OSError, ValueError):
                return
            if isinstance(msg, Stopped):
                return
            on_reply(self, msg)

    def close_queues(self) -> None:
        for q in (self.requests, self.replies):
            try:
                q.close()
                q.cancel_join_thread()
            except (OSError, ValueError):
                pass


class Worker:
    """Starts and supervises the worker process, submits jobs and keeps their status.

    Thread-safe. ``listener(job, event, data)`` of a job hears every reply about it (by the
    reply's ``event``) and ``"restarted"`` when its worker died and it was sent to the next
    one.
    """

    def __init__(self, threads: int | None = None, *, supervise: bool = True):
        self.threads = threads or default_threads()
        self.supervise = supervise
        self._ctx = multiprocessing.get_context("spawn")
        self._lock = threading.RLock()
        self._ids = itertools.count(1)
        self.jobs: dict[int, dict] = {}
        self._payloads: dict[int, object] = {}  # job id -> the job dataclass sent
        self._callbacks: dict[int, object] = {}
        self._listeners: dict[int, object] = {}
        self._keys: dict[int, object] = {}  # job id -> the key it was submitted with
        self.max_queued = MAX_QUEUED_JOBS
        self.ready = threading.Event()  # the first process is up
        self.restarts = 0
        self.deaths: list[dict] = []
        self._current: _Incarnation | None = None
        self._numbers = itertools.count(1)
        self._closing = False
        self._supervisor: threading.Thread | None = None
        self._stopped = threading.Event()

    # --- processes -------------------------------------------------------------------------
    def start(self) -> None:
        """Start the worker process (and its supervisor)."""
        self._current = _Incarnation(self._ctx, self.threads, next(self._numbers), self._reply)
        if self.supervise:
            self._supervisor = threading.Thread(target=self._watch, name="lab-worker-supervisor",
                                                daemon=True)
            self._supervisor.start()

    @property
    def process(self):
        """The current worker process (None before ``start``)."""
        return self._current.process if self._current is not None else None

    @property
    def alive(self) -> bool:
        """Whether the current worker process runs."""
        p = self.process
        return p is not None and p.is_alive()

    @property
    def available(self) -> bool:
        """Jobs can be submitted: the process runs, or a supervisor is replacing it (jobs
        submitted meanwhile go to the new one)."""
        return not self._closing and (self.alive or (self.supervise and self._current is not None))

    @property
    def pid(self) -> int | None:
        """The current worker process's id."""
        p = self.process
        return p.pid if p is not None else None

    def _watch(self) -> None:
        from multiprocessing.connection import wait

        quick_deaths = 0
        while not self._stopped.is_set():
            inc = self._current
            wait([inc.process.sentinel], timeout=0.5)
            if self._closing or inc.process.is_alive():
                continue
            # a worker that dies as soon as it starts (a broken install) is restarted ever more
            # slowly, not in a tight loop
            quick_deaths = quick_deaths + 1 if time.monotonic() - inc.started < QUICK_DEATH_S \
                else 0
            if quick_deaths > 1 and self._stopped.wait(min(30.0, 2.0 ** (quick_deaths - 1))):
                return
            self._replace(inc)

    def _after_death(self, job_id: int, job: dict, new: _Incarnation, reason: str) -> str:
        """What becomes of an unfinished job whose worker died (call with the lock held)."""
        payload = self._payloads[job_id]
        kind = kind_of(payload)
        was = job["status"]
        if was == "cancelling":
            job.update(status="cancelled", finished=time.time())
            return "cancelled"
        if kind.after_death is not None and job.get("resumes", 0) >= MAX_RESUMES:
            job.update(status="failed", finished=time.time(),
                       error=f"the worker died {MAX_RESUMES + 1} times during this "
                             f"{kind.title} (last: {reason}); resume it when the cause is fixed")
            return "failed"
        if kind.after_death is not None or was == "queued":
            if kind.after_death is not None:
                payload = kind.after_death(payload)
                self._payloads[job_id] = payload
                job["resumes"] = job.get("resumes", 0) + int(was == "running")
            job.update(status="queued")
            new.requests.put(Submit(job_id, payload))
            return "resumed" if kind.after_death is not None else "re-sent"
        job.update(status="failed", finished=time.time(),
                   error=f"the worker process died while it ran this job ({reason}); a new "
                         "worker was started: submit it again")
        return "failed"

    def _replace(self, dead: _Incarnation) -> None:
        """The process of ``dead`` is gone: start another and re-send what was unfinished."""
        dead.process.join(1.0)
        dead.reader.join(2.0)  # replies it sent before it died still count
        dead.closing = True
        reason = describe_exit(dead.process.exitcode)
        notices = []
        with self._lock:
            if self._closing:
                return
            self.restarts += 1
            self._current = new = _Incarnation(self._ctx, self.threads, next(self._numbers),
                                               self._reply)
            affected = []
            for job_id, job in sorted(self.jobs.items()):
                if job["status"] in FINISHED:
                    continue
                outcome = self._after_death(job_id, job, new, reason)
                affected.append({"job": job_id, "kind": job["kind"], "outcome": outcome})
                if job["status"] in FINISHED:
                    self._callbacks.pop(job_id, None)
                listener = (self._listeners.pop(job_id, None) if job["status"] in FINISHED
                            else self._listeners.get(job_id))
                if listener is not None:
                    notices.append((listener, dict(job), outcome))
            death = {"at": time.time(), "pid": dead.process.pid,
                     "exitcode": dead.process.exitcode, "reason": reason, "jobs": affected,
                     "new_pid": new.process.pid}
            self.deaths.append(death)
            del self.deaths[:-10]
        dead.close_queues()
        print(f"ctrnn-lab: the worker process {death['pid']} died ({reason}); started "
              f"{death['new_pid']}", flush=True)
        for listener, job, outcome in notices:
            self._notify(listener, job, "restarted", {"outcome": outcome, "reason": reason})

    def status(self) -> dict:
        """alive, pid, restarts and the last death (when, why, what became of its jobs)."""
        with self._lock:
            return {"alive": self.alive, "pid": self.pid, "restarts": self.restarts,
                    "last_death": dict(self.deaths[-1]) if self.deaths else None}

    # --- jobs ------------------------------------------------------------------------------
    def submit(self, job, describe: dict, on_result=None, listener=None, key=None) -> dict:
        """Queue ``job`` (a job dataclass of ``app.worker.kinds``); its table entry, with
        ``describe`` merged in. ``on_result(job)`` runs when it is done. With a ``key``: a job
        of the same key already queued or running is the answer (its entry, with
        ``"existing": true``), nothing is queued. ``QueueFull`` (429) when ``max_queued`` jobs
        wait already."""
        kind = kind_of(job)
        with self._lock:
            if self._current is None or self._closing:
                raise RuntimeError("the worker process is not running")
            if key is not None:
                for other_id, other_key in self._keys.items():
                    other = self.jobs.get(other_id)
                    if other_key == key and other is not None and other["status"] in WAITING:
                        return {**{k: v for k, v in other.items() if k != "result"},
                                "existing": True}
            queued = sum(1 for j in self.jobs.values() if j["status"] == "queued")
            if queued >= self.max_queued:
                raise QueueFull(f"the worker's queue holds {queued} jobs, the most it takes "
                                f"({self.max_queued}); wait for some to finish or cancel "
                                "some (GET /api/queue lists them)")
            job_id = next(self._ids)
            entry = {"id": job_id, "kind": kind.name, "status": "queued", "done": 0,
                     "total": None, "submitted": time.time(), "started": None,
                     "finished": None, "error": None, **describe}
            self.jobs[job_id] = entry
            self._payloads[job_id] = job
            if on_result is not None:
                self._callbacks[job_id] = on_result
            if listener is not None:
                self._listeners[job_id] = listener
            if key is not None:
                self._keys[job_id] = key
            self._current.requests.put(Submit(job_id, job))
            return dict(entry)

    def _entry(self, job_id: int) -> dict:
        try:
            return self.jobs[job_id]
        except KeyError:
            raise UnknownJob(f"no job {job_id} (finished jobs are kept a while)") from None

    def cancel(self, job_id: int) -> dict:
        """Cancel a queued or running job (``UnknownJob``: no such job)."""
        with self._lock:
            job = self._entry(job_id)
            if job["status"] in ("queued", "running"):
                self._current.requests.put(Cancel(job_id))
                job["status"] = "cancelling"
            return dict(job)

    def job(self, job_id: int, with_result: bool = True) -> dict:
        """One job's entry (``UnknownJob``: no such job, or forgotten)."""
        with self._lock:
            job = dict(self._entry(job_id))
        if not with_result:
            job.pop("result", None)
        return job

    def listing(self) -> list[dict]:
        """Every job kept, without results."""
        with self._lock:
            return [{k: v for k, v in j.items() if k != "result"} for j in self.jobs.values()]

    def queue(self) -> dict:
        """The jobs queued (in the order they run) and running (with ``cancelling`` ones),
        and how many may wait."""
        with self._lock:
            jobs = [{k: v for k, v in j.items() if k != "result"} for j in self.jobs.values()]
        return {"max_queued": self.max_queued,
                "queued": [j for j in jobs if j["status"] == "queued"],
                "running": [j for j in jobs if j["status"] in ("running", "cancelling")]}

    def recent(self, finished: int = 5) -> list[dict]:
        """Every queued and running job and the last ``finished`` finished ones, in order."""
        with self._lock:
            jobs = [{k: v for k, v in j.items() if k != "result"} for j in self.jobs.values()]
        done = [j["id"] for j in jobs if j["status"] in FINISHED][-finished:] if finished else []
        return [j for j in jobs if j["status"] not in FINISHED or j["id"] in done]

    def _reply(self, inc: _Incarnation, msg) -> None:
        if isinstance(msg, Ready):
            self.ready.set()
            return
        if not isinstance(msg, JobReply):
            return
        callback = listener = None
        with self._lock:
            job = self.jobs.get(msg.job_id)
            if job is None or (inc is not self._current and inc.closing):  # a replaced one
                return
            if isinstance(msg, Started):
                job.update(status="running", started=job["started"] or time.time())
            elif isinstance(msg, Progress):
                job.update(done=msg.done, total=msg.total)
            elif isinstance(msg, Result):
                job.update(status="done", finished=time.time(), result=msg.result)
                callback = self._callbacks.pop(msg.job_id, None)
            elif isinstance(msg, Failed):
                job.update(status="failed", finished=time.time(), error=msg.message)
                self._callbacks.pop(msg.job_id, None)
            elif isinstance(msg, Cancelled):
                job.update(status="cancelled", finished=time.time())
                self._callbacks.pop(msg.job_id, None)
            listener = self._listeners.get(msg.job_id)
            if job["status"] in FINISHED:
                self._listeners.pop(msg.job_id, None)
                self._payloads.pop(msg.job_id, None)
                self._keys.pop(msg.job_id, None)
            snapshot = dict(job)
            self._forget_old()
        if callback is not None:
            try:
                callback(snapshot)
            except Exception:
                traceback.print_exc()
        if listener is not None:
            self._notify(listener, snapshot, msg.event, msg.data())

    @staticmethod
    def _notify(listener, job, event, data) -> None:
        try:
            listener(job, event, data)
        except Exception:
            traceback.print_exc()

    def _forget_old(self) -> None:
        finished = [j for j in self.jobs.values() if j["status"] in FINISHED]
        for j in finished[:-KEEP_JOBS]:
            del self.jobs[j["id"]]
            self._payloads.pop(j["id"], None)
            self._keys.pop(j["id"], None)

    def stop(self, timeout: float = 3.0) -> None:
        """Ask the worker to stop (a running job is abandoned at its next chunk, an evolution
        after its generation: its checkpoint stays); terminate it if it has not exited
        ``timeout`` seconds after it was asked (an evolution then resumes from its last
        checkpoint: every write of a run is atomic), kill it if that fails too."""
        deadline = time.monotonic() + timeout
        with self._lock:
            self._closing = True
        self._stopped.set()
        inc = self._current
        if inc is not None and inc.process.is_alive():
            try:
                inc.requests.put(Stop())
            except (OSError, ValueError):
                pass
        if self._supervisor is not None:
            self._supervisor.join(2.0)
        inc = self._current  # the supervisor may have replaced it meanwhile
        if inc is None:
            return
        p = inc.process
        p.join(max(0.0, deadline - time.monotonic()))
        if p.is_alive():
            p.terminate()
            p.join(1.0)
        if p.is_alive():
            p.kill()
            p.join(1.0)
        inc.closing = True
        inc.reader.join(1.0)
        inc.close_queues()


__all__ = ["JOB_KINDS", "UnknownJob", "Worker", "default_threads", "describe_exit"]
