// What the page says about the lab: the genome line, the outcome banner, the trial log, the
// 3-D scene's frame, its readout (step and outcome) and status, and a notice when the worker
// process died.

import {$} from "./api.js";
import {bottleneckLabel} from "./controls.js";

export function outcomeText(r) {
  if (!r) return "";
  const seq = r.sequence ? ` ${r.sequence}` : "";
  if (r.goal > 0) return `goal ${r.goal}${seq}`;
  if (r.outcome_name === "checkpoint") return `reached ${r.p_first === "L" ? "P1 (L)" : "P2 (R)"}`;
  return r.outcome_name + (seq ? ` after turns${seq}` : "");
}

export function renderGenomeInfo(s) {
  const g = s.genome;
  $("genome-info").textContent = (g ? `${g.network} network, ${g.neurons.length} neurons, ` +
    `control step ${g.dt_ms} ms` : `no genome in ${s.genome_dir}`) + (s.note ? ` (${s.note})` : "");
}

// Over the 3-D scene: which trial, at which step, and how it ended.
export function renderSceneReadout(t) {
  let text = "";
  if (t) {
    text = t.result ? `trial ${t.id}: ${outcomeText(t.result)}, step ${t.result.steps}` :
      `trial ${t.id}: step ${t.step}, ${t.status}`;
  }
  const el = $("scene-readout");
  if (el.textContent !== text) el.textContent = text;
}

// For a screen reader, the trial's start and its end only (the banner and the scene's readout
// change at every step, and a live region there would speak several times a second).
function announce(t) {
  const text = !t ? "" : t.result ? `trial ${t.id}: ${outcomeText(t.result)}, step ${t.result.steps}`
    : `trial ${t.id}: ${t.status}`;
  const el = $("trial-status");
  if (el.textContent !== text) el.textContent = text;
}

export function renderOutcome(t) {
  announce(t);
  const el = $("outcome");
  if (!t) { el.textContent = "no trial"; el.dataset.status = "none"; return; }
  if (t.result) {
    const r = t.result;
    el.textContent = `trial ${t.id}: ${outcomeText(r)} (step ${r.steps})`;
    el.dataset.status = r.goal > 0 ? "goal" : r.outcome_name;
  } else {
    const turns = t.exits.map((e) => e[1]).join("");
    el.textContent = `trial ${t.id}: ${t.status}, step ${t.step}` + (turns ? `, turns ${turns}` : "");
    el.dataset.status = t.status === "playing" ? "playing" : "none";
  }
}

// A cut or clamp made while a trial ran, with what it did ("@144: cut lower").
function liveEventText(e) {
  if (e.kind === "clamp") {
    const which = e.bottleneck ? bottleneckLabel(e.bottleneck) : "BNs";
    return `@${e.step}: ${e.bn ? `clamp ${which} at (${e.bn.map((v) => v.toFixed(1)).join(", ")})` : "unclamp"}`;
  }
  return `@${e.step}: ${e.action}`;
}

function logItem(r) {
  const s = r.setup;
  const pair = s.clamp_bottleneck ? ` of ${bottleneckLabel(s.clamp_bottleneck)}` : "";
  const from = s.bn_clamp ? `BN clamp${pair} (${s.bn_clamp.map((v) => v.toFixed(2))})` :
    (s.session ? `session ${s.session}` : `TN (${s.tn0.map((v) => v.toFixed(2))})`);
  const cuts = [s.cut_upper ? "upper cut" : "", s.cut_lower ? "lower cut" : "",
                ...(s.cut_bottlenecks || []).map(([b, side]) =>
                  `${bottleneckLabel(b)} cut from ${side}`)].filter(Boolean);
  const live = (r.live_marks || []).map(liveEventText);
  const li = document.createElement("li");
  const outcome = document.createElement("b");
  outcome.textContent = outcomeText(r);
  li.append(`trial ${r.trial_id} from ${from}${cuts.length ? ", " + cuts.join(", ") : ""}` +
            `${live.length ? " [" + live.join("; ") + "]" : ""}: `, outcome,
            ` at step ${r.steps}`);
  return li;
}

export function renderLog(history) {
  const el = $("log");
  const key = JSON.stringify(history.map((r) => r.trial_id));
  if (el.dataset.trials === key) return;
  el.dataset.trials = key;
  el.replaceChildren(...history.slice().reverse().map(logItem));
}

export function renderScene(sc) {
  const frame = $("scene");
  const want = `${location.protocol}//${location.hostname}:${sc.port}/`;
  if (frame.dataset.src !== want) { frame.dataset.src = want; frame.src = want; }
  $("scene-status").textContent = sc.clients > 0 ?
    `3-D scene: ${sc.clients} viewer(s), ${sc.fps_last_second} frames/s` :
    "connecting to the 3-D scene...";
}

// A worker that died was replaced by the server; say so (for a while), and what became of
// its jobs.
const NOTICE_S = 600;
export function renderWorker(w) {
  const el = $("worker-notice");
  let text = "";
  if (w.last_death && Date.now() / 1000 - w.last_death.at < NOTICE_S) {
    const d = w.last_death;
    const at = new Date(d.at * 1000).toLocaleTimeString();
    const jobs = d.jobs.map((j) => `${j.kind.replace("_", " ")} job ${j.job} ${j.outcome}`);
    text = `The worker process died at ${at} (${d.reason}); the server started a new one` +
      (w.alive ? "" : " (starting...)") + (jobs.length ? `: ${jobs.join(", ")}.` : ".") +
      (w.restarts > 1 ? ` (${w.restarts} restarts since the lab started)` : "");
  } else if (!w.alive) {
    text = "The background worker is not running: maps, batches and evolution are unavailable.";
  }
  el.hidden = !text;
  if (el.textContent !== text) el.textContent = text;
}
