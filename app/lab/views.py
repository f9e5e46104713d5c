"""JSON views of the lab's state: what ``/api/state``, ``/api/trial`` and ``/api/trace`` say.

Plain functions of the lab's objects, called with the lab's lock held; the levels, changes and
marks of a trial are read from the trial itself (``engine.live``).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from app.lab.maps import fingerprint
from app.limits import page_limits
from engine.constants import N_MOTOR_INPUT_NEURONS
from engine.graph import against_null, graph_measures
from engine.live import levels_unavailable
from engine.trial import TrialResult

if TYPE_CHECKING:  # import cycle otherwise (the lab uses these views)
    from app.lab.lab import Lab, Run


def _pose(p) -> dict:
    return {"x_mm": p[0], "y_mm": p[1], "heading_rad": p[2]}


def setup_view(run: "Run") -> dict:
    """The trial's setup with where it came from (``origin``)."""
    return {**run.setup.to_dict(), "origin": run.origin}


def lesion_view(lesion) -> dict:
    """A trial's cuts: ``cut_upper``, ``cut_lower`` and, where it has any, the other cuts of
    a bottleneck (``cut_bottlenecks``: ``[[index, "below" | "above"], ...]``)."""
    d = {"cut_upper": lesion.cut_upper, "cut_lower": lesion.cut_lower}
    if lesion.cut_bottlenecks:
        d["cut_bottlenecks"] = [list(c) for c in lesion.cut_bottlenecks]
    return d


def trial_status(run: "Run", shown_pose) -> dict:
    """The current trial: step, pose (computed and shown), setup, levels, changes, result."""
    v = run.trial.view()
    status = "done" if run.result else ("playing" if run.pacer.playing else "paused")
    return {"id": run.id, "status": status, "step": v.step, "position": run.pacer.position,
            "pose": _pose(v.pose), "shown_pose": _pose(shown_pose), "setup": setup_view(run),
            "lesion": lesion_view(v.lesion),
            "bn_clamp": None if v.bn_clamp is None else list(v.bn_clamp),
            "clamp_bottleneck": v.clamp_bottleneck,
            "exits": [list(e) for e in v.exits], "p_first": v.p_first,
            "live_events": [c.to_dict() for c in v.changes],
            "replay_schedule": [e.to_dict() for e in run.trial.replay_schedule()],
            "result": run.result}


def finished_trial(run: "Run", result: TrialResult) -> dict:
    """A finished trial's entry of the history: outcome, setup, events and changes."""
    d = result.to_dict(with_trace=False)
    changes = run.trial.view().changes
    d.update(trial_id=run.id, setup=setup_view(run), events=result.trace.events,
             live_events=[c.to_dict() for c in changes],
             live_marks=[c.mark() for c in changes])  # with what each did ("cut lower")
    return d


def neurons(top) -> list[dict]:
    """Index, label and role of every neuron of a topology."""
    return [{"index": i, "label": top.neuron_label(i), "role": top.roles[i]}
            for i in range(top.n_neurons)]


def trace(run: "Run", since: int) -> dict:
    """Steps ``since``.. of the current trial up to the shown step, with its marks."""
    t = run.trial
    upto = min(int(math.floor(run.pacer.position + 1e-9)), t.steps)
    lo = min(since, upto)
    rec = t.record(lo, upto)
    return {"trial_id": run.id, "since": lo, "upto": upto, "done": run.result is not None,
            "neurons": neurons(t.topology), "act": rec.act.tolist(),
            "gamma": rec.gamma.tolist(), "inputs": rec.inputs.tolist(),
            "commands": rec.commands.tolist(), "pose": rec.pose.tolist(),
            "events": t.marks(upto)}


def bottlenecks(top) -> list[dict]:
    """The bottlenecks of a topology, lowest first: index, label (``BN1-BN2``), the pair, the
    other neurons of the level below it and of the level above it."""
    return [{"index": b, "label": top.bottleneck_label(b), "neurons": list(x.neurons),
             "below": list(x.below), "above": list(x.above)}
            for b, x in enumerate(top.bottlenecks)]


def genome_view(name: str, g, p) -> dict:
    """A loaded genome (``g``, its decoded parameters ``p``): network, conditions, sessions,
    neurons and bottlenecks (what the level controls offer)."""
    top = p.topology
    return {"name": name, "network": g.network, "fingerprint": fingerprint(g),
            "has_levels": top.has_levels, "masked": top.masked, "bottlenecks": bottlenecks(top),
            "conditions": g.conditions.to_dict(), "dt_ms": g.conditions.dt_ms,
            "origin": g.origin, "result": g.result,
            "sessions": [{"session": i + 1, "tn0": [float(v) for v in p.tn0[i]]}
                         for i in range(p.tn0.shape[0])],
            "neurons": [{**n, "tau": float(p.tau[n["index"]])} for n in neurons(top)]}


def _run_seed(origin: dict) -> int:
    """The run seed a genome file's origin names (a whole number >= 0), else 0: the origin is
    free text from the file, never trusted to be one."""
    seed = origin.get("seed") if isinstance(origin, dict) else None
    return seed if isinstance(seed, int) and not isinstance(seed, bool) and seed >= 0 else 0


def graph_view(name: str, g, p, load: int = 0) -> dict:
    """A loaded genome's graph (MODEL.md section 10): every neuron with its role (a masked
    genome's from the levels that emerged in its connections), the enabled connections as
    ``[i, j, w_ij]`` (from j into i; a masked genome's enable bits, another kind's topology),
    ``engine.graph.graph_measures`` (connections, modularity Q, separators, emerged
    bottleneck), the bottlenecks and why the level controls are off (None: they work).
    ``load`` tells one load of a name from the next."""
    top = p.topology
    conn = p.connections
    measures = graph_measures(p)
    edges = [[int(i), int(j), float(p.w[i, j])] for i, j in zip(*conn.nonzero())]
    return {"name": name, "network": g.network, "load": load, "masked": top.masked,
            "neurons": [{**n, "tau": float(p.tau[n["index"]]),
                         "theta": float(p.theta[n["index"]]),
                         "sensors": n["index"] < N_MOTOR_INPUT_NEURONS}
                        for n in neurons(top)],
            "connections": edges, "measures": measures,
            # a masked genome's Q and separator against random graphs of its size, seeded by
            # its run's seed as in its study (engine.study_measures), else by 0
            "null": against_null(g.network, measures, _run_seed(g.origin))
            if top.masked else None,
            "bottlenecks": bottlenecks(top), "has_levels": top.has_levels,
            "levels_unavailable": levels_unavailable(top)}


def snapshot(lab: "Lab") -> dict:
    """The lab's whole state (the server adds its worker, scene and evolution)."""
    c, lv = lab.controls, lab.levels()
    seed = lab.run.setup.seed if lab.run is not None else c.next_seed
    return {
        "version": lab.version,
        "genome": None if lab.genome is None else {
            **genome_view(lab.genome_name, lab.genome, lab.params), "load": lab.genome_load},
        "genome_dir": str(lab.library.folder), "note": lab.note,
        "default_genome": lab.default_genome,
        "lesion_unavailable": lab.lesion_unavailable(),
        # seed: the current trial's; next_seed: the one set for the next trial (None: fresh)
        "controls": {"speed": "max" if c.speed is None else c.speed,
                     "sensor_noise": c.sensor_noise, "motor_noise": c.motor_noise,
                     "seed": seed, "next_seed": c.next_seed,
                     "session": c.session, "tn0": list(c.tn0),
                     "bn_clamp": None if lv.bn_clamp is None else list(lv.bn_clamp),
                     "clamp_bottleneck": lv.clamp_bottleneck,
                     "cut_upper": lv.cut_upper, "cut_lower": lv.cut_lower,
                     "cut_bottlenecks": [list(c) for c in lv.cut_bottlenecks]},
        "kernels": dict(lab.kernels),
        "limits": page_limits(),
        "trial": lab.trial_status() if lab.run is not None else None,
        "history": list(lab.history[-10:]),
        "maps": lab.maps.summary(lab.genome_name),
    }
