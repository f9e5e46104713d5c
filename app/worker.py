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
  model's measure of a genome's goals (MODEL.md section 5);
- ``evolve``: an ``engine.evolution.EvolutionRun`` in a run folder, one generation at a time.
  Between two generations the worker runs any other job that is waiting (a map clicked while
  evolution goes on is computed within about a generation), so the worker's cores never run
  two jobs at once, and it reports each generation (``GenerationReport``) as it ends. The run
  checkpoints after every generation; a cancelled run, or one whose worker died, resumes from
  there bit-identical. A lock file in the run folder keeps two processes from evolving the
  same run.

A job can be cancelled while it runs: the analyses report progress after each chunk of trials
and the worker checks for a cancel (or stop) there; an evolution between two generations. The
worker exits when asked, when its parent process is gone, and never on Ctrl-C (the server
shuts it down in order).

Supervision: a thread of the server watches the process. If it dies (killed, out of memory),
the server records why, starts a new process and re-sends what was not finished: queued jobs
as they were, a running evolution as a resume from its checkpoint; a running map or batch is
marked failed with the reason (re-running a job that may have killed the worker could kill the
next one too). An evolution whose worker dies ``MAX_RESUMES`` times fails instead.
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

JOB_KINDS = ("tn_map", "bn_map", "batch", "evolve")
MAX_REPEATS = 100
KEEP_JOBS = 20  # finished jobs whose results are kept
MAX_RESUMES = 3  # worker deaths one evolution job survives
FINISHED = ("done", "failed", "cancelled")
QUICK_DEATH_S = 10.0  # a worker dead this soon after its start died starting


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


class _Evolving:
    """The evolution a worker process is running: its job, its run and the run folder's lock."""

    def __init__(self, job_id: int, payload: dict, threads: int):
        from engine.evolution import EvolutionRun, RunConfig

        self.job_id = job_id
        self.dir = payload["run_dir"]
        self._lock_file = _lock_run_folder(self.dir)
        try:
            config = RunConfig.from_dict(payload["config"])
            self.run = EvolutionRun(config, self.dir, resume=bool(payload.get("resume")),
                                    threads=threads)
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        if self._lock_file is not None:
            self._lock_file.close()  # releases the lock
            self._lock_file = None


def _lock_run_folder(folder: str):
    """An exclusive lock on ``folder/.lock`` held while this process evolves the run (the OS
    drops it when the process dies, however it dies)."""
    from pathlib import Path

    Path(folder).mkdir(parents=True, exist_ok=True)
    f = open(Path(folder) / ".lock", "w")
    try:
        import fcntl
    except ImportError:  # not on Linux/macOS: no lock, one server per data folder then
        return f
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        f.close()
        raise ValueError(f"run {Path(folder).name} is being evolved by another process") from None
    return f


def worker_main(requests, replies, threads: int) -> None:
    """The worker process: run jobs from ``requests`` in order until told to stop; an evolution
    advances one generation whenever no other job waits."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group: the parent
    # stops us in order instead
    parent = multiprocessing.parent_process()
    pending: list = []
    cancelled: set[int] = set()
    stop = False
    evolving: _Evolving | None = None

    def handle(msg) -> None:
        nonlocal stop
        if msg[0] == "stop":
            stop = True
        elif msg[0] == "cancel":
            cancelled.add(msg[1])
        else:
            pending.append(msg)

    def drain() -> None:
        while True:
            try:
                handle(requests.get_nowait())
            except queue.Empty:
                return

    def report_error(job_id: int, e: Exception) -> None:
        msg = str(e) if isinstance(e, ValueError) else f"{type(e).__name__}: {e}"
        replies.put(("error", job_id, msg, traceback.format_exc()))

    replies.put(("ready", os.getpid()))
    while not stop:
        if not pending and evolving is None:
            try:
                handle(requests.get(timeout=0.5))
            except queue.Empty:
                if parent is not None and not parent.is_alive():
                    break
            continue
        drain()
        if stop:
            break
        if pending:
            _, job_id, kind, payload = pending.pop(0)
            if job_id in cancelled:
                replies.put(("cancelled", job_id))
                continue
            if kind == "evolve":
                if evolving is not None:
                    replies.put(("error", job_id, "another evolution is running in the worker "
                                 f"(job {evolving.job_id}); one at a time", ""))
                    continue
                replies.put(("started", job_id))
                try:
                    evolving = _Evolving(job_id, payload, threads)
                except Exception as e:
                    report_error(job_id, e)
                    continue
                er = evolving.run
                replies.put(("evolution", job_id, {"generation": er.generation,
                                                   "generations": er.config.generations,
                                                   "history": list(er.history)}))
                continue
            last = [0.0]

            def progress(done: int, total: int, job_id=job_id) -> None:
                drain()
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
                report_error(job_id, e)
            else:
                replies.put(("result", job_id, result))
            continue
        # no other job waits: one generation of the evolution
        ev, er = evolving, evolving.run
        if ev.job_id in cancelled:
            ev.close()
            evolving = None
            replies.put(("cancelled", ev.job_id))
            continue
        try:
            if not er.finished:
                rep = er.step()
                replies.put(("generation", ev.job_id, rep.to_dict()))
                replies.put(("progress", ev.job_id, er.generation, er.config.generations))
            if er.finished:
                result = er.finish()
                replies.put(("result", ev.job_id, {"result": result,
                                                   "history": list(er.history)}))
                ev.close()
                evolving = None
        except Exception as e:
            report_error(ev.job_id, e)
            ev.close()
            evolving = None
    if evolving is not None:
        evolving.close()  # the checkpoint on disk is where a resume starts
    replies.put(("stopped", os.getpid()))


# --- the server's side -----------------------------------------------------------------------

def describe_exit(exitcode: int | None) -> str:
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
            if msg[0] == "stopped":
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
    Thread-safe. ``listener(job, event, data)`` of a job hears every reply about it and
    ``"restarted"`` when its worker died and it was sent to the next one."""

    def __init__(self, threads: int | None = None, *, supervise: bool = True):
        self.threads = threads or default_threads()
        self.supervise = supervise
        self._ctx = multiprocessing.get_context("spawn")
        self._lock = threading.RLock()
        self._ids = itertools.count(1)
        self.jobs: dict[int, dict] = {}
        self._payloads: dict[int, tuple[str, dict]] = {}
        self._callbacks: dict[int, object] = {}
        self._listeners: dict[int, object] = {}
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
        self._current = _Incarnation(self._ctx, self.threads, next(self._numbers), self._reply)
        if self.supervise:
            self._supervisor = threading.Thread(target=self._watch, name="lab-worker-supervisor",
                                                daemon=True)
            self._supervisor.start()

    @property
    def process(self):
        return self._current.process if self._current is not None else None

    @property
    def alive(self) -> bool:
        p = self.process
        return p is not None and p.is_alive()

    @property
    def available(self) -> bool:
        """Jobs can be submitted: the process runs, or a supervisor is replacing it (jobs
        submitted meanwhile go to the new one)."""
        return not self._closing and (self.alive or (self.supervise and self._current is not None))

    @property
    def pid(self) -> int | None:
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
                kind, payload = self._payloads[job_id]
                was = job["status"]
                if was == "cancelling":
                    job.update(status="cancelled", finished=time.time())
                    outcome = "cancelled"
                elif kind == "evolve" and job.get("resumes", 0) >= MAX_RESUMES:
                    job.update(status="failed", finished=time.time(),
                               error=f"the worker died {MAX_RESUMES + 1} times during this "
                                     f"evolution (last: {reason}); resume it when the cause "
                                     "is fixed")
                    outcome = "failed"
                elif kind == "evolve" or was == "queued":
                    if kind == "evolve":
                        payload = {**payload, "resume": True}
                        self._payloads[job_id] = (kind, payload)
                        job["resumes"] = job.get("resumes", 0) + int(was == "running")
                    job.update(status="queued")
                    new.requests.put(("job", job_id, kind, payload))
                    outcome = "resumed" if kind == "evolve" else "re-sent"
                else:
                    job.update(status="failed", finished=time.time(),
                               error=f"the worker process died while it ran this job "
                                     f"({reason}); a new worker was started: submit it again")
                    outcome = "failed"
                affected.append({"job": job_id, "kind": kind, "outcome": outcome})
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
        with self._lock:
            return {"alive": self.alive, "pid": self.pid, "restarts": self.restarts,
                    "last_death": dict(self.deaths[-1]) if self.deaths else None}

    # --- jobs ------------------------------------------------------------------------------
    def submit(self, kind: str, payload: dict, describe: dict, on_result=None,
               listener=None) -> dict:
        if kind not in JOB_KINDS:
            raise ValueError(f"unknown job kind {kind!r}")
        with self._lock:
            if self._current is None or self._closing:
                raise RuntimeError("the worker process is not running")
            job_id = next(self._ids)
            job = {"id": job_id, "kind": kind, "status": "queued", "done": 0, "total": None,
                   "submitted": time.time(), "started": None, "finished": None,
                   "error": None, **describe}
            self.jobs[job_id] = job
            self._payloads[job_id] = (kind, payload)
            if on_result is not None:
                self._callbacks[job_id] = on_result
            if listener is not None:
                self._listeners[job_id] = listener
            self._current.requests.put(("job", job_id, kind, payload))
            return dict(job)

    def cancel(self, job_id: int) -> dict:
        with self._lock:
            job = self.jobs[job_id]
            if job["status"] in ("queued", "running"):
                self._current.requests.put(("cancel", job_id))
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

    def _reply(self, inc: _Incarnation, msg) -> None:
        kind = msg[0]
        if kind == "ready":
            self.ready.set()
            return
        callback = listener = None
        with self._lock:
            job = self.jobs.get(msg[1])
            if job is None or (inc is not self._current and inc.closing):  # a replaced one
                return
            data = None
            if kind == "started":
                job.update(status="running", started=job["started"] or time.time())
            elif kind == "progress":
                job.update(done=msg[2], total=msg[3])
            elif kind in ("generation", "evolution"):
                data = msg[2]
            elif kind == "result":
                job.update(status="done", finished=time.time(), result=msg[2])
                callback = self._callbacks.pop(msg[1], None)
                data = msg[2]
            elif kind == "error":
                job.update(status="failed", finished=time.time(), error=msg[2])
                self._callbacks.pop(msg[1], None)
                data = msg[2]
            elif kind == "cancelled":
                job.update(status="cancelled", finished=time.time())
                self._callbacks.pop(msg[1], None)
            listener = self._listeners.get(msg[1])
            if job["status"] in FINISHED:
                self._listeners.pop(msg[1], None)
                self._payloads.pop(msg[1], None)
            snapshot = dict(job)
            self._forget_old()
        if callback is not None:
            try:
                callback(snapshot)
            except Exception:
                traceback.print_exc()
        if listener is not None:
            self._notify(listener, snapshot, kind, data)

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

    def stop(self, timeout: float = 3.0) -> None:
        """Ask the worker to stop (a running job is abandoned at its next chunk, an evolution
        after its generation: its checkpoint stays); kill it if it does not exit in
        ``timeout`` seconds."""
        with self._lock:
            self._closing = True
        self._stopped.set()
        if self._supervisor is not None:
            self._supervisor.join(2.0)
        inc = self._current
        if inc is None:
            return
        p = inc.process
        if p.is_alive():
            try:
                inc.requests.put(("stop",))
            except (OSError, ValueError):
                pass
            p.join(timeout)
        if p.is_alive():
            p.terminate()
            p.join(1.0)
        if p.is_alive():
            p.kill()
            p.join(1.0)
        inc.closing = True
        inc.reader.join(1.0)
        inc.close_queues()
