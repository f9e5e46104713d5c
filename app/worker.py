"""The background worker: one process that runs the lab's heavy jobs (maps, long batches).

The server stays responsive while a 101 x 101 TN map runs because the map runs in another
process. The process is started with ``multiprocessing.get_context("spawn")``: forking a
process whose numba threads have started can deadlock the child. Jobs go to the worker over one
queue and replies (progress, result, error) come back over another; a thread in the server
reads the replies and keeps the job table.

Job kinds (``JOB_KINDS``):

- ``tn_map``: ``engine.analysis.tn_map`` (paper Fig. 6) of the genome sent with the job, and
  its figure (``app.figures.tn_map_figure``, the evolved TN pairs marked);
- ``bn_map``: ``engine.analysis.bn_clamp_map`` (Fig. 4) and ``app.figures.bn_map_figure``;
- ``batch``: the genome re-evaluated ``repeats`` times with fresh noise, 12 sessions x 2 trials
  each (``engine.evaluate.evaluate_population`` with the re-evaluation seed stream), the
  spec's measure of a genome's goals (SPEC section 5).

A job can be cancelled while it runs: the analyses report progress after each chunk of trials
and the worker checks for a cancel (or stop) there. The worker exits when asked, when its
parent process is gone, and never on Ctrl-C (the server shuts it down in order).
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

JOB_KINDS = ("tn_map", "bn_map", "batch")
MAX_REPEATS = 100
KEEP_JOBS = 20  # finished jobs whose results are kept


def default_threads() -> int:
    """Leave one core to the server (and the replay loop) where there are several."""
    return max(1, (os.cpu_count() or 1) - 1)


# --- the worker process ----------------------------------------------------------------------

class _Cancelled(Exception):
    pass


class _Stop(Exception):
    pass


def _figure(fig) -> dict:
    """A plotly figure as plain JSON data (built here, so the server only forwards it)."""
    import json

    return json.loads(fig.to_json())


def run_job(kind: str, payload: dict, threads: int, progress) -> dict:
    """Run one job; ``progress(done, total)`` may raise to abort it."""
    from engine.genome_file import genome_from_dict

    genome = genome_from_dict(payload["genome"], where=payload.get("genome_name", "genome"))
    params, cond = genome.params, genome.conditions
    if kind == "tn_map":
        from app.figures import tn_map_figure
        from engine.analysis import tn_map

        m = tn_map(params, payload["grid"], payload["window"], cond,
                   sensor_noise=payload["sensor_noise"], motor_noise=payload["motor_noise"],
                   seed=payload["seed"], threads=threads, progress=progress)
        return {"map": m.to_dict(), "figure": _figure(tn_map_figure(m, points=params.tn0))}
    if kind == "bn_map":
        from app.figures import bn_map_figure
        from engine.analysis import bn_clamp_map

        m = bn_clamp_map(params, payload["grid"], payload["window"], cond,
                         session=payload["session"], sensor_noise=payload["sensor_noise"],
                         motor_noise=payload["motor_noise"], seed=payload["seed"],
                         threads=threads, progress=progress)
        return {"map": m.to_dict(), "figure": _figure(bn_map_figure(m))}
    if kind == "batch":
        import numpy as np

        from engine.evaluate import evaluate_population
        from engine.seeds import TAG_REEVALUATION

        repeats = payload["repeats"]
        rows = []
        progress(0, repeats)
        for r in range(repeats):
            ev = evaluate_population(genome.network, genome.bits[None, :], cond,
                                     run_seed=payload["seed"], generation=r,
                                     sensor_noise=payload["sensor_noise"],
                                     motor_noise=payload["motor_noise"], threads=threads,
                                     seed_tag=TAG_REEVALUATION)
            rows.append({"repeat": r, "goals_reached": int(ev.goals_reached[0]),
                         "fitness": float(ev.fitness[0]), "f_oa": float(ev.f_oa[0]),
                         "f_goal": float(ev.f_goal[0]),
                         "trial_goals": ev.trial_goals[0].tolist()})
            progress(r + 1, repeats)
        goals = np.array([row["goals_reached"] for row in rows], dtype=float)
        return {"repeats": rows, "mean_goals_reached": float(goals.mean()),
                "min_goals_reached": int(goals.min()), "max_goals_reached": int(goals.max()),
                "sensor_noise": payload["sensor_noise"], "motor_noise": payload["motor_noise"],
                "seed": payload["seed"]}
    raise ValueError(f"unknown job kind {kind!r}")


def worker_main(requests, replies, threads: int) -> None:
    """The worker process: run jobs from ``requests`` in order until told to stop."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group: the parent
    # stops us in order instead
    parent = multiprocessing.parent_process()
    pending: list = []
    cancelled: set[int] = set()
    stop = False

    def handle(msg) -> None:
        nonlocal stop
        if msg[0] == "stop":
            stop = True
        elif msg[0] == "cancel":
            cancelled.add(msg[1])
        else:
            pending.append(msg)

    replies.put(("ready", os.getpid()))
    while not stop:
        if not pending:
            try:
                handle(requests.get(timeout=0.5))
            except queue.Empty:
                if parent is not None and not parent.is_alive():
                    return
            continue
        _, job_id, kind, payload = pending.pop(0)
        if job_id in cancelled:
            replies.put(("cancelled", job_id))
            continue
        last = [0.0]

        def progress(done: int, total: int, job_id=job_id) -> None:
            while True:
                try:
                    handle(requests.get_nowait())
                except queue.Empty:
                    break
            if stop:
                raise _Stop()
            if job_id in cancelled:
                raise _Cancelled()
            now = time.monotonic()
            if now - last[0] > 0.1 or done == total:
                last[0] = now
                replies.put(("progress", job_id, int(done), int(total)))

        replies.put(("started", job_id))
        try:
            result = run_job(kind, payload, threads, progress)
        except _Cancelled:
            replies.put(("cancelled", job_id))
        except _Stop:
            replies.put(("cancelled", job_id))
            break
        except Exception as e:  # the job's own error: report it, keep serving
            msg = str(e) if isinstance(e, ValueError) else f"{type(e).__name__}: {e}"
            replies.put(("error", job_id, msg, traceback.format_exc()))
        else:
            replies.put(("result", job_id, result))
    replies.put(("stopped", os.getpid()))


# --- the server's side -----------------------------------------------------------------------

class Worker:
    """Starts the worker process, submits jobs and keeps their status. Thread-safe."""

    def __init__(self, threads: int | None = None):
        self.threads = threads or default_threads()
        self._ctx = multiprocessing.get_context("spawn")
        self._lock = threading.Lock()
        self._ids = itertools.count(1)
        self.jobs: dict[int, dict] = {}
        self._callbacks: dict[int, object] = {}
        self.process = None
        self.ready = threading.Event()
        self._reader: threading.Thread | None = None
        self._closing = False

    def start(self) -> None:
        self._requests = self._ctx.Queue()
        self._replies = self._ctx.Queue()
        self.process = self._ctx.Process(target=worker_main, name="ctrnn-lab-worker",
                                         args=(self._requests, self._replies, self.threads),
                                         daemon=True)
        self.process.start()
        self._reader = threading.Thread(target=self._read, name="lab-worker-replies",
                                        daemon=True)
        self._reader.start()

    @property
    def alive(self) -> bool:
        return self.process is not None and self.process.is_alive()

    def submit(self, kind: str, payload: dict, describe: dict, on_result=None) -> dict:
        if kind not in JOB_KINDS:
            raise ValueError(f"unknown job kind {kind!r}")
        if not self.alive:
            raise RuntimeError("the worker process is not running")
        with self._lock:
            job_id = next(self._ids)
            job = {"id": job_id, "kind": kind, "status": "queued", "done": 0, "total": None,
                   "submitted": time.time(), "started": None, "finished": None,
                   "error": None, **describe}
            self.jobs[job_id] = job
            if on_result is not None:
                self._callbacks[job_id] = on_result
            self._requests.put(("job", job_id, kind, payload))
            return dict(job)

    def cancel(self, job_id: int) -> dict:
        with self._lock:
            job = self.jobs[job_id]
            if job["status"] in ("queued", "running"):
                self._requests.put(("cancel", job_id))
                job["status"] = "cancelling"
            return dict(job)

    def job(self, job_id: int, with_result: bool = True) -> dict:
        with self._lock:
            job = dict(self.jobs[job_id])
        if not with_result:
            job.pop("result", None)
        return job

    def listing(self) -> list[dict]:
        with self._lock:
            return [{k: v for k, v in j.items() if k != "result"} for j in self.jobs.values()]

    def _read(self) -> None:
        while True:
            try:
                msg = self._replies.get(timeout=0.5)
            except queue.Empty:
                if self._closing or not self.alive:
                    return
                continue
            except (EOFError, OSError):
                return
            kind = msg[0]
            if kind == "ready":
                self.ready.set()
                continue
            if kind == "stopped":
                return
            callback = None
            with self._lock:
                job = self.jobs.get(msg[1])
                if job is None:
                    continue
                if kind == "started":
                    job.update(status="running", started=time.time())
                elif kind == "progress":
                    job.update(done=msg[2], total=msg[3])
                elif kind == "result":
                    job.update(status="done", finished=time.time(), result=msg[2])
                    callback = self._callbacks.pop(msg[1], None)
                elif kind == "error":
                    job.update(status="failed", finished=time.time(), error=msg[2])
                    self._callbacks.pop(msg[1], None)
                elif kind == "cancelled":
                    job.update(status="cancelled", finished=time.time())
                    self._callbacks.pop(msg[1], None)
                self._forget_old()
            if callback is not None:
                try:
                    callback(job)
                except Exception:
                    traceback.print_exc()

    def _forget_old(self) -> None:
        finished = [j for j in self.jobs.values() if j["status"] in ("done", "failed",
                                                                      "cancelled")]
        for j in finished[:-KEEP_JOBS]:
            del self.jobs[j["id"]]

    def stop(self, timeout: float = 3.0) -> None:
        """Ask the worker to stop (a running job is abandoned at its next chunk); kill it if
        it does not exit in ``timeout`` seconds."""
        self._closing = True
        p = self.process
        if p is None:
            return
        if p.is_alive():
            try:
                self._requests.put(("stop",))
            except (OSError, ValueError):
                pass
            p.join(timeout)
        if p.is_alive():
            p.terminate()
            p.join(1.0)
        if p.is_alive():
            p.kill()
            p.join(1.0)
        if self._reader is not None:
            self._reader.join(1.0)
        for q in (self._requests, self._replies):
            q.close()
            q.cancel_join_thread()
