// The evolution panel: start, cancel and resume a run in the server's worker, follow its
// fitness curve live (server-sent events from /api/evolution/events), replay the best so far,
// save the champion into the library.
//
// Generations are counted from 1 everywhere the panel shows one: "generation N of M" in the
// status is N generations finished, the plot's point at N is the Nth generation, and the
// newest best is the best of generation N. The server's reports, genome names (run:RUN:GEN)
// and files (best/gen-NNNN.json) keep the engine's 0-based index: shown, it is index + 1.

import {$, api, withToken} from "./api.js";
import {pageLimits, readField, seedRange} from "./controls.js";
import {loadLibrary, runGenomeLabel, shownGeneration} from "./library.js";
import {PLOT_CONFIG, Plotly} from "./plot.js";
import {refresh} from "./store.js";

let evo = null;          // the evolution's state (GET /api/evolution, kept up by the events)
let evoShownRun = null;  // run drawn in the plot
let evoShownGens = -1;   // generations drawn

// The conditions a network kind was studied under (README: Beyond the paper), put into the
// conditions field when the kind is picked and the field sets no depth: visible and editable,
// with the hint beside it. The CLI's evolve --net KIND keeps its defaults.
const STUDIED_UNDER = {
  "three-level": {set: "depth=4", hint: "three levels were studied on the 16-goal maze (depth=4)"},
};
let addedSet = null;  // {before, after}: the conditions text before and after the page added one

function evoMessage(text, ok) {
  const el = $("evo-message");
  el.textContent = text;
  el.classList.toggle("ok", !!ok);
}

function evoTraces(history) {
  const x = history.map((h) => shownGeneration(h.generation));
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
    const x = shownGeneration(g.generation);
    Plotly.extendTraces("evo-plot", {
      x: [[x], [x], [x], [x]],
      y: [[g.best_fitness], [g.mean_fitness], [g.best_goals], [g.max_goals]]}, [0, 1, 2, 3]);
  } else {
    const total = evo && evo.generations ? evo.generations : 1;
    Plotly.react("evo-plot", evoTraces(h), {
      margin: {l: 48, r: 48, t: 24, b: 36}, uirevision: run,
      title: {text: run ? `run ${run}` : "no run yet", font: {size: 11}, x: 0.01, xanchor: "left"},
      legend: {orientation: "h", y: -0.3, font: {size: 10}},  // below the axis title
      xaxis: {title: {text: "generation"}, range: [0.5, Math.max(total + 0.5, 2)],
              tickformat: "d", dtick: total <= 20 ? 1 : undefined},
      yaxis: {title: {text: "F = F_OA + F_goal"}, rangemode: "tozero"},
      yaxis2: {title: {text: "goals"}, overlaying: "y", side: "right", showgrid: false,
               range: [0, Math.max(8, ...h.map((g) => g.max_goals)) + 0.5], dtick: 1},
    }, PLOT_CONFIG);
  }
  evoShownRun = run;
  evoShownGens = h.length;
}

// What the save button saves, said truthfully: a finished run's champion; while a run goes
// on, its newest best; a run that ended without its champion (cancelled, failed, or stopped by
// a server restart), the best of its last finished generation, resumable.
function saveLabel(e, gens) {
  if (!e || !e.run || e.status === "done") return "save champion";
  if (["cancelled", "failed", "stopped"].includes(e.status)) {
    return gens ? `save best of generation ${gens} (${e.status})` :
      `save best (${e.status} before generation 1 ended: none yet)`;
  }
  return "save best so far";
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
  const label = saveLabel(e, gens);
  if ($("evo-save").textContent !== label) $("evo-save").textContent = label;
  $("evo-save").title = e && e.run ? "" : "no evolution yet: start one";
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

// The network picked: add the conditions its kind was studied under where the field sets
// none of them, and take back what the page added for the kind before if the user left it.
function pickNetwork() {
  const field = $("evo-set");
  if (addedSet && field.value === addedSet.after) field.value = addedSet.before;
  addedSet = null;
  const studied = STUDIED_UNDER[$("evo-network").value];
  if (studied) {
    const name = studied.set.split("=")[0];
    const tokens = field.value.split(/[\s,]+/).filter(Boolean);
    if (!tokens.some((t) => t.startsWith(`${name}=`))) {
      const before = field.value;
      field.value = before.trim() ? `${before.trim()} ${studied.set}` : studied.set;
      addedSet = {before, after: field.value};
    }
  }
  setHint(studied ? studied.hint : "");
}

// The hint beside the conditions field (made here: the page's markup has no place for it).
function setHint(text) {
  let hint = $("evo-set-hint");
  if (!hint) {
    hint = document.createElement("span");
    hint.id = "evo-set-hint";
    hint.className = "muted";
    $("evo-set").closest("label").after(hint);
  }
  hint.textContent = text;
  hint.hidden = !text;
}

export function initEvolution() {
  $("evo-network").addEventListener("change", pickNetwork);
  $("evo-set").addEventListener("input", () => { addedSet = null; });  // edited: the user's now
  const studied = STUDIED_UNDER[$("evo-network").value];
  setHint(studied ? studied.hint : "");
  $("evo-start").onclick = () => {
    // checked here as the trial's seed is: a seed past 2^53 would be sent rounded, an empty
    // field as 0, and the run would evolve under a seed nobody typed
    evoMessage("");
    if (!pageLimits()) return;  // the page has not had its first state yet
    const seed = readField("evo-seed", seedRange(), "the seed", "evo-message", true);
    const generations = seed === null ? null :
      readField("evo-generations", pageLimits().generations, "generations", "evo-message", true);
    if (generations === null) return;
    const body = {network: $("evo-network").value, seed, generations,
                  set: $("evo-set").value.split(/[\s,]+/).filter(Boolean)};
    evoAction("POST", "/api/evolution", body, (d) => { evo = d; evoMessage(""); renderEvolution(); });
  };
  $("evo-cancel").onclick = () => evoAction("POST", "/api/evolution/cancel", {});
  $("evo-resume").onclick = () => evoAction("POST", "/api/evolution/resume", {run: evo ? evo.run : null},
                                            () => evoMessage("resumed from the last checkpoint", true));
  $("evo-replay").onclick = () => evoAction("POST", "/api/evolution/replay", {run: evo.run}, (d) => {
    if (d.genome) evoMessage(`replaying ${runGenomeLabel(d.genome.name)}, session 1`, true);
    refresh();
  });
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
