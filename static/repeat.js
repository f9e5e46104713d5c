// Repeat x N: the current trial's setup run N times in the worker, each with a fresh noise seed
// (POST /api/repeat), and what the repeats reached drawn as a histogram with the success rate.
// A click on a bar (or its button under the bars) replays one of its trials (its seed) in the
// scene, step for step.

import {$, api, fieldError} from "./api.js";
import {PLOT_CONFIG, Plotly} from "./plot.js";
import {act, current} from "./store.js";

let pending = null;  // {id}: the repeat job asked for, until its result is drawn
let shown = null;    // the result drawn: {id, genome, fingerprint, result}
let fetching = false;
let adopted = false; // a page (re)loaded takes up the newest repeat the worker still lists

function setupText(su) {
  const from = su.bn_clamp ? `BN clamp (${su.bn_clamp.map((v) => v.toFixed(2)).join(", ")})` :
    (su.session ? `session ${su.session}` : `TN (${su.tn0.map((v) => v.toFixed(3)).join(", ")})`);
  const cuts = [su.cut_upper ? "upper cut" : "", su.cut_lower ? "lower cut" : ""].filter(Boolean);
  const noise = [su.sensor_noise ? "sensor" : "", su.motor_noise ? "motor" : ""].filter(Boolean);
  const events = su.schedule.length ? `, ${su.schedule.length} cut/clamp change(s)` : "";
  return `${from}${cuts.length ? ", " + cuts.join(", ") : ""}${events}; ` +
    `${noise.join(" + ")} noise`;
}

export async function startRepeat(n) {
  let job;
  try { job = await api("POST", "/api/repeat", {repeats: n}, "noise-error"); } catch (e) { return; }
  pending = {id: job.id};
  $("repeat-summary").textContent = `repeat \u00D7 ${n}: queued (job ${job.id})`;
}

function draw(entry) {
  const r = entry.result;
  const labels = Object.keys(r.counts);
  const goalOf = (label) => label.startsWith("goal ");
  const colour = (label) => goalOf(label) ? "#5e81ac" : label.startsWith("P") ? "#d08770" : "#bf616a";
  const pct = (100 * r.success_rate).toFixed(0);
  const what = r.repeats.length && r.setup.stop_at_checkpoint ? "reached P1 / P2" : "reached a goal";
  const of = entry.genome ? `${entry.genome}, ` : "";
  const text = `${r.n} repeats of ${of}${setupText(r.setup)}: ${r.success} of ${r.n} ${what} ` +
    `(${pct} %)`;
  $("repeat-summary").textContent = text;
  Plotly.react("repeat-plot", [{
    type: "bar", x: labels, y: labels.map((k) => r.counts[k]), text: labels.map((k) => String(r.counts[k])),
    textposition: "auto", marker: {color: labels.map(colour)},
    hovertemplate: "%{x}: %{y} of " + r.n + " (click: replay one)<extra></extra>",
  }], {
    margin: {l: 40, r: 10, t: 26, b: 40}, bargap: 0.25,
    title: {text: `success ${pct} %`, font: {size: 11}, x: 0.01, xanchor: "left"},
    xaxis: {type: "category", title: {text: "outcome"}},
    yaxis: {title: {text: "trials"}, rangemode: "tozero", dtick: r.n <= 10 ? 1 : undefined},
  }, PLOT_CONFIG);
  // the same from the keyboard: a button per outcome under the bars
  $("repeat-replays").replaceChildren(...labels.map((label) => {
    const b = document.createElement("button");
    b.className = "repeat-replay";
    b.dataset.outcome = label;
    b.textContent = `replay one: ${label}`;
    b.onclick = () => { if (shown) replay(shown, label); };
    return b;
  }));
  const plot = $("repeat-plot");
  if (!plot.dataset.bound) {
    plot.dataset.bound = "1";
    plot.on("plotly_click", (ev) => {
      const p = ev.points && ev.points[0];
      if (p && shown) replay(shown, String(p.x));
    });
  }
}

// Run one of the repeats again in the lab: the same setup with that repeat's seed (and its
// noise), for this trial only: the noise and level controls stay as they are. Only under the
// genome the repeat ran on: a seed of another genome's repeat replays nothing it counted, and
// neither does one of another genome under the same name (the fingerprint: the server checks
// it again as it starts the trial).
function replay(entry, label) {
  const r = entry.result;
  const s = current();
  const loaded = s && s.genome ? s.genome.name : null;
  if (entry.genome && entry.genome !== loaded) {
    fieldError("noise-error", `these repeats ran on ${entry.genome}: load it to replay one`);
    return;
  }
  if (entry.fingerprint && s.genome.fingerprint !== entry.fingerprint) {
    fieldError("noise-error", `these repeats ran on another genome named ${entry.genome} ` +
               "(replaced since): repeat again to replay one");
    return;
  }
  const row = r.repeats.find((x) => {
    const l = x.goal > 0 ? `goal ${x.goal}` : x.outcome_name === "checkpoint" ?
      (x.p_first === "L" ? "P1 (L)" : "P2 (R)") : x.outcome_name;
    return l === label;
  });
  if (!row) return;
  const su = r.setup;
  const body = {bn_clamp: su.bn_clamp, cut_upper: su.cut_upper, cut_lower: su.cut_lower,
                cut_bottlenecks: su.cut_bottlenecks || [], clamp_bottleneck: su.clamp_bottleneck || 0,
                sensor_noise: su.sensor_noise, motor_noise: su.motor_noise, seed: row.seed,
                stop_at_checkpoint: su.stop_at_checkpoint, schedule: su.schedule,
                origin: "repeat", play: true};
  if (entry.fingerprint) body.genome_fingerprint = entry.fingerprint;
  if (su.session !== null) body.session = su.session; else body.tn0 = su.tn0;
  act("POST", "/api/trial", body, "noise-error");
}

export async function renderRepeat(s) {
  if (!adopted) {
    adopted = true;
    const last = s.worker.jobs.filter((x) => x.kind === "repeat").pop();
    if (last && !pending && !["failed", "cancelled"].includes(last.status)) pending = {id: last.id};
  }
  if (!pending || fetching) return;
  const j = s.worker.jobs.find((x) => x.id === pending.id);
  if (j && j.status !== "done" && j.status !== "failed" && j.status !== "cancelled") return;
  fetching = true;
  try {
    const entry = await api("GET", `/api/jobs/${pending.id}`);
    if (entry.status === "done") {
      shown = {id: entry.id, genome: entry.genome, fingerprint: entry.genome_fingerprint,
               result: entry.result};
      pending = null;
      draw(entry);
    } else if (["failed", "cancelled"].includes(entry.status)) {
      $("repeat-summary").textContent = `repeat job ${entry.id} ${entry.status}` +
        (entry.error ? `: ${entry.error}` : "");
      pending = null;
    }
  } catch (e) { pending = null; }
  finally { fetching = false; }
}
