// The evolution panel: start, cancel and resume a run in the server's worker, follow its
// fitness curve live (server-sent events from /api/evolution/events), replay the best so far,
// save the champion into the library.

import {$, api, withToken} from "./api.js";
import {loadLibrary} from "./library.js";
import {PLOT_CONFIG, Plotly} from "./plot.js";
import {refresh} from "./store.js";

let evo = null;          // the evolution's state (GET /api/evolution, kept up by the events)
let evoShownRun = null;  // run drawn in the plot
let evoShownGens = -1;   // generations drawn

function evoMessage(text, ok) {
  const el = $("evo-message");
  el.textContent = text;
  el.classList.toggle("ok", !!ok);
}

function evoTraces(history) {
  const x = history.map((h) => h.generation);
  const line = (name, key, color, extra) => Object.assign({x, y: history.map((h) => h[key]),
    name, mode: "lines+markers", line: {color, width: 1.6}, marker: {size: 5}}, extra || {});
  return [
    line("best F", "best_fitness", "#5e81ac"),
    line("mean F", "mean_fitness", "#88c0d0"),
    line("goals (best)", "best_goals", "#a3be8c", {yaxis: "y2", line: {color: "#a3be8c", width: 1, dash: "dot"}}),
    line("goals (population max)", "max_goals", "#d08770", {yaxis: "y2", mode: "markers"}),
  ];
}

function drawEvolution() {
  const h = evo && evo.history ? evo.history : [];
  const run = evo ? evo.run : null;
  if (run === evoShownRun && h.length === evoShownGens) return;
  if (run === evoShownRun && h.length === evoShownGens + 1 && evoShownGens >= 0) {
    const g = h[h.length - 1];
    Plotly.extendTraces("evo-plot", {
      x: [[g.generation], [g.generation], [g.generation], [g.generation]],
      y: [[g.best_fitness], [g.mean_fitness], [g.best_goals], [g.max_goals]]}, [0, 1, 2, 3]);
  } else {
    const total = evo && evo.generations ? evo.generations : 1;
    Plotly.react("evo-plot", evoTraces(h), {
      margin: {l: 48, r: 48, t: 24, b: 36}, uirevision: run,
      title: {text: run ? `run ${run}` : "no run yet", font: {size: 11}, x: 0.01, xanchor: "left"},
      legend: {orientation: "h", y: -0.22, font: {size: 10}},
      xaxis: {title: {text: "generation"}, range: [-0.5, Math.max(total - 0.5, 1)],
              tickformat: "d", dtick: total <= 20 ? 1 : undefined},
      yaxis: {title: {text: "F = F_OA + F_goal"}, rangemode: "tozero"},
      yaxis2: {title: {text: "goals"}, overlaying: "y", side: "right", showgrid: false,
               range: [0, Math.max(8, ...h.map((g) => g.max_goals)) + 0.5], dtick: 1},
    }, PLOT_CONFIG);
  }
  evoShownRun = run;
  evoShownGens = h.length;
}

function renderEvolution() {
  const e = evo;
  const active = e && ["queued", "running", "cancelling"].includes(e.status);
  $("evo-start").disabled = !!active;
  $("evo-cancel").disabled = !active || e.status === "cancelling";
  const resumable = e && ["cancelled", "failed", "stopped"].includes(e.status);
  $("evo-resume").disabled = !resumable;
  const gens = e && e.history ? e.history.length : 0;
  $("evo-replay").disabled = !gens;
  $("evo-save").disabled = !gens;
  $("evo-save").textContent = e && e.status === "done" ? "save champion" : "save best so far";
  let text = "no evolution yet";
  if (e && e.run) {
    const last = gens ? e.history[gens - 1] : null;
    const under = e.conditions && e.conditions !== "default" ? ` (${e.conditions})` : "";
    text = `${e.config.network} seed ${e.config.seed}${under}: ${e.status}, generation ${gens} of ${e.generations}`;
    if (last) text += `; best F ${last.best_fitness.toFixed(2)}, goals ${last.best_goals}, motor noise ${last.motor_noise ? "on" : "off"}`;
    if (e.status === "done" && e.result) {
      const m = e.result.goals_reevaluated_mean;
      text += `; champion re-evaluated: ${m} goal${m === 1 ? "" : "s"} (mean of 10)`;
    }
    if (e.status === "failed" && e.error) text += `: ${e.error}`;
  }
  $("evo-status").textContent = text;
  drawEvolution();
}

function onEvolutionEvent(d) {
  if (d.kind === "snapshot") {
    evo = d.state;
  } else if (!evo || evo.run !== d.run) {
    return refreshEvolution();  // another run than the one we hold: read it whole
  } else if (d.kind === "generation") {
    const h = evo.history;
    if (!h.length || h[h.length - 1].generation < d.report.generation) h.push(d.report);
    evo.status = d.status;
  } else if (d.kind === "status") {
    evo.status = d.status;
    if (d.error) evo.error = d.error;
    if (d.note) evoMessage(d.note);
  } else if (d.kind === "saved") {
    loadLibrary();
  }
  renderEvolution();
}

async function refreshEvolution() {
  try { evo = await api("GET", "/api/evolution"); } catch (e) { return; }
  renderEvolution();
}

async function evoAction(method, path, body, done) {
  try {
    const d = await api(method, path, body);
    if (done) done(d);
  } catch (e) { evoMessage(e.message); }
}

export function initEvolution() {
  $("evo-start").onclick = () => {
    const body = {network: $("evo-network").value, seed: Number($("evo-seed").value),
                  generations: Number($("evo-generations").value),
                  set: $("evo-set").value.split(/[\s,]+/).filter(Boolean)};
    evoAction("POST", "/api/evolution", body, (d) => { evo = d; evoMessage(""); renderEvolution(); });
  };
  $("evo-cancel").onclick = () => evoAction("POST", "/api/evolution/cancel", {});
  $("evo-resume").onclick = () => evoAction("POST", "/api/evolution/resume", {run: evo ? evo.run : null},
                                            () => evoMessage("resumed from the last checkpoint", true));
  $("evo-replay").onclick = () => evoAction("POST", "/api/evolution/replay", {run: evo.run}, () => refresh());
  $("evo-save").onclick = () => {
    const name = $("evo-name").value.trim();
    evoAction("POST", "/api/evolution/save", {run: evo.run, name: name || null}, (d) => {
      evoMessage(`saved to the library as ${d.name}`, true);
      $("evo-name").value = "";
      loadLibrary();
    });
  };
  // EventSource reconnects by itself (a server restart): every connection starts with a
  // snapshot, so nothing is missed or drawn twice.
  const source = new EventSource(withToken("/api/evolution/events"));
  for (const kind of ["snapshot", "generation", "status", "saved"]) {
    source.addEventListener(kind, (ev) => onEvolutionEvent(JSON.parse(ev.data)));
  }
  renderEvolution();
}
