"""Evolution from the browser: the server's side of one evolutionary run in the worker.

``EvolutionManager`` starts a run (``engine.evolution.EvolutionRun``) as an ``evolve`` job of the
worker, in a folder of its own under the runs folder (``DATA/runs/RUN``), hears its generation
reports and keeps them as an event log that the page follows (server-sent events, see
``app.routes.evolution``). One evolution at a time: a second start is refused with the running
one's name (409), so the worker's cores never evolve two runs at once. The run folders are read
and written only by ``engine.evolution`` (``list_runs``, ``read_run``, ``create_run_folder``...).

- cancel: the worker stops after the generation it is evaluating; the run folder keeps its
  last checkpoint, and ``resume`` continues from there, bit-identical to a run never stopped;
- the worker dies: ``app.worker.Worker`` starts another and re-sends the job as a resume, and
  this log records it;
- the server restarts: the newest run found on disk is shown again (``stopped`` if it had not
  finished), so it can be resumed;
- a run's best of any generation (``best/gen-NNNN.json``) and its champion are genome names of
  the library (``run:RUN:GEN``, ``run:RUN:champion``): replayable while the run goes on, and
  saved into the library with ``save``. GEN (and the API's ``generation``) is the engine's
  0-based index; what the page shows counts from 1 (status ``generation N of M``: N
  generations finished, the newest best is ``run:RUN:N-1``), and so does a saved best's
  default name (``RUN-genN``);
- a full or read-only data folder: ``start`` makes the run folder and writes its
  ``config.json`` itself, so such a folder is refused at once with 507 and the reason, and no
  half-made run folder is left; a run whose later write fails (a checkpoint, a generation's
  best, the champion) stops with a status that says so and resumes from its last good
  checkpoint (every write is atomic).
"""

from __future__ import annotations

import errno
import json
import shutil
import threading
import time
from pathlib import Path

from app.errors import Conflict, LabError, NotFound
from app.library import GenomeLibrary, check_name, parse_run_genome_name, run_genome_name
from app.limits import MAX_GENERATIONS
from app.worker.kinds import EvolveJob
from engine.evolution import (
    CHAMPION,
    RunConfig,
    RunNameError,
    best_generations,
    check_run_name,
    conditions_label,
    create_run_folder,
    find_run,
    list_runs,
    read_run,
    run_genome_file,
)
from engine.genome_file import atomic_write_text

ACTIVE = ("queued", "running", "cancelling")
KEEP_EVENTS = 2000


def disk_error(e: OSError, what: str) -> LabError:
    """507 for a write the data folder refused (full, read-only, ...), with the reason."""
    reason = e.strerror or str(e)
    hint = {errno.ENOSPC: "the disk is full", errno.EDQUOT: "the disk quota is used up",
            errno.EROFS: "the folder is read-only"}.get(e.errno, "")
    return LabError(f"cannot {what}: {reason}" + (f" ({hint})" if hint else "") +
                    "; nothing was started", status=507)


class EvolutionManager:
    """The lab's one evolution at a time: start, cancel, resume, its event log, its genomes."""

    def __init__(self, worker, runs_dir: str | Path, library: GenomeLibrary, clock=time.time):
        self.worker = worker
        self.runs_dir = Path(runs_dir)
        self.runs_dir.mkdir(parents=True, exist_ok=True)
        self.library = library
        self.clock = clock
        self.lock = threading.RLock()
        self._events: list[dict] = []
        self._seq = 0
        self.current: dict | None = None
        self._adopt_newest_run()

    # --- the run shown ------------------------------------------------------------------------
    def _runs(self) -> list:
        """The run folders of the runs folder whose names are run names (another folder
        cannot be addressed by the API, so it is not shown either)."""
        out = []
        for r in list_runs(self.runs_dir):
            try:
                check_run_name(r.name)
            except RunNameError:
                continue
            out.append(r)
        return out

    def _adopt_newest_run(self) -> None:
        """Show the newest run; one whose config or checkpoint is bad as failed, with why (and
        no history: nothing of it is replayed, saved or resumed)."""
        runs = self._runs()
        if not runs:
            return
        r = runs[0]
        status = "failed" if r.error is not None else "done" if r.finished else "stopped"
        self.current = {"run": r.name, "job": None, "config": r.config, "status": status,
                        "history": list(r.history), "generations": r.generations,
                        "error": r.error, "result": r.result, "notes": [], "started": None}

    def _active(self) -> bool:
        return self.current is not None and self.current["status"] in ACTIVE

    def status(self, with_history: bool = True) -> dict:
        """The current (or last) run: status, config, progress, best and champion names."""
        with self.lock:
            if self.current is None:
                return {"status": "none", "run": None, "seq": self._seq}
            c = self.current
            d = {k: v for k, v in c.items() if with_history or k != "history"}
            d = json.loads(json.dumps(d))  # a copy the caller may keep
            h = c["history"]
            d.update(seq=self._seq, generation=len(h),
                     best=None if not h else {"generation": h[-1]["generation"],
                                              "genome": run_genome_name(c["run"],
                                                                        h[-1]["generation"])},
                     champion=(run_genome_name(c["run"], CHAMPION)
                               if c["status"] == "done" else None),
                     conditions=conditions_label(c["config"]))
            return d

    def _emit(self, kind: str, **data) -> None:
        """Append an event for the page (call with the lock held)."""
        self._seq += 1
        cur = self.current or {}
        self._events.append({"seq": self._seq, "kind": kind, "at": self.clock(),
                             "run": cur.get("run"), "status": cur.get("status"), **data})
        del self._events[:-KEEP_EVENTS]

    def events_since(self, seq: int) -> list[dict]:
        """The events after ``seq`` (the event stream's next ones)."""
        with self.lock:
            if not self._events or self._events[-1]["seq"] <= seq:
                return []
            return [e for e in self._events if e["seq"] > seq]

    @property
    def seq(self) -> int:
        """The number of the newest event."""
        return self._seq

    # --- start, cancel, resume ----------------------------------------------------------------
    def _refuse_if_active(self, what: str) -> None:
        if self._active():
            c = self.current
            raise Conflict(f"cannot {what}: run {c['run']} is {c['status']} (generation "
                           f"{len(c['history'])} of {c['generations']}); only one evolution "
                           "runs at a time: cancel it or wait for it to finish")

    def start(self, config: RunConfig) -> dict:
        """Start ``config`` in a new run folder (409 while another evolution runs)."""
        if config.generations > MAX_GENERATIONS:
            raise LabError(f"generations must be at most {MAX_GENERATIONS}, "
                           f"got {config.generations}")
        with self.lock:
            self._refuse_if_active("start an evolution")
            folder = self._new_run_folder(config)
            # the worker starts the run from the config.json written here (a run folder with
            # a config and no checkpoint starts at generation 0, as a new run does)
            return self._submit(folder.name, config.to_dict(), resume=False, from_config=True)

    def _new_run_folder(self, config: RunConfig) -> Path:
        """A new run folder holding the run's ``config.json``, or 507 with nothing left."""
        try:
            folder = create_run_folder(self.runs_dir, config.network, config.seed, self.clock())
        except OSError as e:
            raise disk_error(e, f"create a run folder in {self.runs_dir}") from None
        try:
            atomic_write_text(folder / "config.json",
                              json.dumps(config.to_dict(), indent=1) + "\n")
        except OSError as e:
            shutil.rmtree(folder, ignore_errors=True)
            raise disk_error(e, f"write the new run's files in {self.runs_dir}") from None
        return folder

    def _submit(self, run_id: str, config: dict, resume: bool, from_config: bool = False,
                history: list | None = None) -> dict:
        """Queue the run; ``history``: a resumed run's checkpointed reports (read with it)."""
        folder = self.runs_dir / run_id
        history = list(history or [])
        previous = self.current
        self.current = {"run": run_id, "job": None, "config": config, "status": "queued",
                        "history": history, "generations": config["generations"],
                        "error": None, "result": None, "notes": [], "started": self.clock()}
        try:
            job = self.worker.submit(EvolveJob(str(folder), config, resume or from_config),
                                     {"run": run_id, "network": config["network"],
                                      "seed": config["seed"],
                                      "generations": config["generations"]},
                                     listener=self._on_job)
        except RuntimeError as e:
            self.current["status"], self.current["error"] = "failed", str(e)
            raise LabError(f"the background worker is not running ({e})") from None
        except LabError:  # refused (a full queue): the run shown stays the one it was
            self.current = previous
            if from_config:
                shutil.rmtree(folder, ignore_errors=True)
            raise
        self.current["job"] = job["id"]
        self._emit("snapshot", state=self.status())
        return self.status()

    def resume(self, run_id: str | None = None) -> dict:
        """Resume a run (default: the current one) from its last checkpoint."""
        with self.lock:
            self._refuse_if_active("resume")
            if run_id is None:
                if self.current is None:
                    raise NotFound("there is no run to resume: start one")
                run_id = self.current["run"]
            info = read_run(find_run(self.runs_dir, run_id))
            if info is None:
                raise LabError(f"run {run_id} has no readable config.json; it cannot resume")
            if info.error is not None:
                raise LabError(f"{info.error}; it cannot resume (its files were not changed)")
            if info.finished:
                raise Conflict(f"run {run_id} has finished (all {info.generations} "
                               "generations and its champion): nothing to resume")
            return self._submit(run_id, info.config, resume=True, history=info.history)

    def cancel(self) -> dict:
        """Cancel the running evolution after the generation it is evaluating."""
        with self.lock:
            if not self._active():
                raise Conflict("no evolution is running")
            if self.current["status"] != "cancelling":
                self.worker.cancel(self.current["job"])
                self.current["status"] = "cancelling"
                self._emit("status")
            return self.status()

    # --- the worker's replies (its reader thread) ---------------------------------------------
    def _on_job(self, job: dict, event: str, data) -> None:
        with self.lock:
            c = self.current
            if c is None or c["job"] != job["id"]:
                return
            if event == "started":
                if c["status"] != "cancelling":
                    c["status"] = "running"
                self._emit("status")
            elif event == "evolution":  # (re)started: the checkpoint's history is the truth
                c["history"] = list(data["history"])
                self._emit("snapshot", state=self.status())
            elif event == "generation":
                h = c["history"]
                if not h or h[-1]["generation"] < data["generation"]:
                    h.append(data)
                self._emit("generation", report=data, generation=len(h))
            elif event == "result":
                c["status"], c["result"] = "done", data["result"]
                c["history"] = list(data["history"])
                self._emit("snapshot", state=self.status())
            elif event == "error":
                c["status"], c["error"] = "failed", data
                self._emit("status", error=data)
            elif event == "cancelled":
                c["status"] = "cancelled"
                self._emit("status")
            elif event == "restarted":
                outcome = data["outcome"]
                note = (f"the worker process died ({data['reason']}); a new one started and "
                        + ("the run resumes from its last checkpoint" if outcome == "resumed"
                           else f"the run is {outcome}"))
                c["notes"].append({"at": self.clock(), "text": note})
                if outcome == "resumed":
                    c["status"] = "queued"
                else:
                    c["status"] = job["status"]
                    c["error"] = job.get("error")
                self._emit("status", note=note)

    # --- runs on disk ---------------------------------------------------------------------------
    def runs(self) -> list[dict]:
        """The runs folder, newest first (the current run with its live status)."""
        out = []
        for r in self._runs():
            item = {"run": r.name, "config": r.config, "generations": r.generations,
                    "generations_done": r.generations_done, "finished": r.finished,
                    "modified": r.modified}
            if r.finished and r.result is not None:
                item["result"] = r.result
            if r.error is not None:
                item["error"] = r.error
            out.append(item)
        with self.lock:
            if self.current is not None:
                for r in out:
                    if r["run"] == self.current["run"]:
                        r["status"] = self.current["status"]
        return out

    def genome_name(self, run_id: str | None = None, generation: int | None = None,
                    champion: bool = False) -> str:
        """The library name of a run's genome: its champion, the best of ``generation``, or
        (neither given) the champion of a finished run, else the newest generation's best."""
        with self.lock:
            if run_id is None:
                if self.current is None:
                    raise NotFound("no evolution run yet: start one")
                run_id = self.current["run"]
        folder = find_run(self.runs_dir, run_id)
        has_champion = run_genome_file(folder, CHAMPION).exists()
        if champion or (generation is None and has_champion):
            if not has_champion:
                raise Conflict(f"run {run_id} has no champion yet (it is written when the last "
                               "generation ends); save the best of a generation instead")
            return run_genome_name(run_id, CHAMPION)
        if generation is None:
            done = best_generations(folder)
            if not done:
                raise Conflict(f"run {run_id} has not finished a generation yet")
            generation = done[-1]
        if isinstance(generation, bool) or not isinstance(generation, int) or generation < 0:
            raise LabError(f"generation must be a whole number >= 0, got {generation!r}")
        if not run_genome_file(folder, generation).is_file():
            raise NotFound(f"run {run_id} has no generation {generation} (yet)")
        return run_genome_name(run_id, generation)

    def save(self, name: str | None, run_id: str | None = None,
             generation: int | None = None) -> dict:
        """Copy a run's champion (or the best of a generation) into the library."""
        source = self.genome_name(run_id, generation)
        run, which = parse_run_genome_name(source)
        if name is None:  # generations counted from 1, as the page counts them: the best of
            # the engine's generation index 2 (best/gen-0002.json) is RUN-gen3
            name = f"{run}-{'champion' if which == CHAMPION else f'gen{int(which) + 1}'}"
        check_name(name)
        entry = self.library.save(name, self.library.file_path(source))
        with self.lock:
            self._emit("saved", name=name, source=source)
        return entry
