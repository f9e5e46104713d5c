// The lab page: one client of the lab's HTTP API. It reads the server's state and asks for
// changes; the trial itself runs in the server and the 3-D scene comes from viser (iframe).
"use strict";

const PLOT_CONFIG = {displaylogo: false, responsive: true,
                     modeBarButtonsToRemove: ["select2d", "lasso2d", "toImage"]};
// On the maps every click replays a cell: two cells clicked within plotly's double-click
// delay (500 ms) would otherwise count as a double click, whose relayout swallows the next
// click. Zoom is reset with the mode bar's home button.
const MAP_CONFIG = Object.assign({}, PLOT_CONFIG, {doubleClick: false, doubleClickDelay: 0});

const $ = (id) => document.getElementById(id);
let state = null;        // the last /api/state
let traceTrial = null;   // trial id the activity panel shows
let traceUpto = 0;       // steps drawn
let traceBusy = false;
let shownMaps = {tn: null, bn: null};  // job id of the map drawn in each panel
let loadingMaps = {tn: null, bn: null};  // job id of the map being fetched for each panel
let editing = null;      // the control the user is dragging (not overwritten by polling)

async function api(method, path, body) {
  const opts = {method, headers: {}};
  if (body !== undefined) {
    opts.headers["Content-Type"] = "application/json";
    opts.body = JSON.stringify(body);
  }
  const r = await fetch(path, opts);
  const data = await r.json().catch(() => ({}));
  if (!r.ok) {
    const msg = data.error || `${method} ${path}: HTTP ${r.status}`;
    showMessage(msg);
    throw new Error(msg);
  }
  if (method !== "GET") showMessage("");  // an action worked: the last error is over
  return data;
}

function showMessage(text) { $("message").textContent = text; }

// A state read that started before an action ended may show the lab from before it: such a
// read is dropped, so a control the user just set is never flipped back by a stale poll.
let actionSeq = 0;
let inFlight = 0;

async function act(method, path, body) {
  inFlight++;
  actionSeq++;
  try {
    await api(method, path, body);
  } catch (e) { /* shown by api() */ }
  finally { inFlight--; actionSeq++; }
  await refresh();
}

// --- state ------------------------------------------------------------------------------------

async function refresh() {
  const seq = actionSeq;
  let s;
  try {
    s = await api("GET", "/api/state");
  } catch (e) { return; }
  if (seq !== actionSeq || inFlight > 0) return;
  state = s;
  render(state);
}

function setIfIdle(el, value) {
  if (editing !== el && document.activeElement !== el) el.value = value;
}

function render(s) {
  const g = s.genome;
  const c = s.controls;
  $("genome-info").textContent = (g ? `${g.network} network, ${g.neurons.length} neurons` :
    `no genome in ${s.genome_dir}`) + (s.note ? ` (${s.note})` : "");
  if (library) { renderGenomeSelect(library.genomes, g ? g.name : null); renderLibrary(); }
  setIfIdle($("speed"), String(c.speed));
  $("sensor-noise").checked = c.sensor_noise;
  $("motor-noise").checked = c.motor_noise;
  if (g) {
    const sel = $("session");
    if (sel.options.length !== g.sessions.length + 1 || sel.dataset.genome !== g.name) {
      sel.innerHTML = '<option value="">(sliders)</option>' + g.sessions.map((x) =>
        `<option value="${x.session}">${x.session}: ${x.tn0.map((v) => v.toFixed(2)).join(", ")}</option>`).join("");
      sel.dataset.genome = g.name;
    }
    setIfIdle(sel, c.session === null ? "" : String(c.session));
  }
  for (const [k, v] of [["tn1", c.tn0[0]], ["tn2", c.tn0[1]]]) {
    setIfIdle($(k), v);
    $(k + "-out").textContent = Number($(k).value).toFixed(2);
  }
  // levels: disabled (with the engine's reason) for a network without them
  const reason = s.lesion_unavailable;
  $("levels").disabled = reason !== null;
  $("levels-reason").hidden = reason === null;
  $("levels-reason").textContent = reason ? `Lesions and clamps are off: ${reason}.` : "";
  const t = s.trial;
  $("clamp").checked = t ? t.bn_clamp !== null : c.bn_clamp !== null;
  const clampNow = t && t.bn_clamp ? t.bn_clamp : c.bn_clamp;
  if (clampNow) { setIfIdle($("bn1"), clampNow[0]); setIfIdle($("bn2"), clampNow[1]); }
  for (const k of ["bn1", "bn2"]) $(k + "-out").textContent = Number($(k).value).toFixed(2);
  $("cut-upper").checked = t ? t.lesion.cut_upper : c.cut_upper;
  $("cut-lower").checked = t ? t.lesion.cut_lower : c.cut_lower;
  renderOutcome(t);
  renderLog(s.history);
  renderScene(s.scene);
  for (const kind of ["tn", "bn"]) {
    const m = s.maps[kind];
    if (m && m.job !== shownMaps[kind] && m.job !== loadingMaps[kind]) loadMap(kind, m.job);
    if (!m && shownMaps[kind] !== null) { shownMaps[kind] = null; Plotly.purge($(kind + "-map")); }
  }
  renderJobs(s.worker.jobs);
  renderWorker(s.worker);
  renderShare(s);
}

// A worker that died was replaced by the server; say so (for a while), and what became of
// its jobs.
const NOTICE_S = 600;
function renderWorker(w) {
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

function outcomeText(r) {
  if (!r) return "";
  const seq = r.sequence ? ` ${r.sequence}` : "";
  if (r.goal > 0) return `goal ${r.goal}${seq}`;
  if (r.outcome_name === "checkpoint") return `reached ${r.p_first === "L" ? "P1 (L)" : "P2 (R)"}`;
  return r.outcome_name + (seq ? ` after turns${seq}` : "");
}

function renderOutcome(t) {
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

function renderLog(history) {
  const items = history.slice().reverse().map((r) => {
    const s = r.setup;
    const from = s.bn_clamp ? `BN clamp (${s.bn_clamp.map((v) => v.toFixed(2))})` :
      (s.session ? `session ${s.session}` : `TN (${s.tn0.map((v) => v.toFixed(2))})`);
    const cuts = [s.cut_upper ? "upper cut" : "", s.cut_lower ? "lower cut" : ""].filter(Boolean);
    const live = (r.live_events || []).map((e) => e.kind === "lesion" ?
      `@${e.step}: ${e.cut_upper ? "upper " : ""}${e.cut_lower ? "lower " : ""}${!e.cut_upper && !e.cut_lower ? "restored" : "cut"}` :
      `@${e.step}: clamp ${e.bn ? e.bn.map((v) => v.toFixed(1)) : "off"}`);
    return `<li>trial ${r.trial_id} from ${from}${cuts.length ? ", " + cuts.join(", ") : ""}` +
      `${live.length ? " [" + live.join("; ") + "]" : ""}: <b>${outcomeText(r)}</b> at step ${r.steps}</li>`;
  });
  const html = items.join("");
  if ($("log").innerHTML !== html) $("log").innerHTML = html;
}

function renderScene(sc) {
  const frame = $("scene");
  const want = `${location.protocol}//${location.hostname}:${sc.port}/`;
  if (frame.dataset.src !== want) { frame.dataset.src = want; frame.src = want; }
  $("scene-status").textContent = sc.clients > 0 ?
    `3-D scene: ${sc.clients} viewer(s), ${sc.fps_last_second} frames/s` :
    "connecting to the 3-D scene...";
}

function renderJobs(jobs) {
  for (const kind of ["tn", "bn"]) {
    const mine = jobs.filter((j) => j.kind === `${kind}_map`);
    const j = mine[mine.length - 1];
    let text = "";
    if (j && (j.status === "queued" || j.status === "running" || j.status === "cancelling")) {
      text = `${j.status} ${j.total ? Math.round(100 * j.done / j.total) + "%" : ""}`;
    } else if (j && j.status === "failed") text = `failed: ${j.error}`;
    $(`${kind}-job`).textContent = text;
  }
}

// --- maps -------------------------------------------------------------------------------------
// The map figures are built on the server (app/figures.py, the paper's look); the page only
// fits them to its panels and turns a click on a cell into a trial.

async function loadMap(kind, job) {
  // one fetch and one draw per map: the state poll (every 250 ms) must not start a second
  // fetch while the first is on its way, or a late Plotly.react redraws the panel under a
  // click that is already in progress and plotly drops it
  loadingMaps[kind] = job;
  let entry;
  try { entry = await api("GET", `/api/maps/${kind}/figure`); } catch (e) { return; }
  finally { loadingMaps[kind] = null; }
  if (entry.job === shownMaps[kind]) return;
  shownMaps[kind] = entry.job;
  const fig = entry.figure;
  // hover and clicks always mean the cell under the cursor, never a marker drawn over it
  for (const t of fig.data) if (t.type !== "heatmap") t.hoverinfo = "skip";
  const title = fig.layout.title && fig.layout.title.text ? fig.layout.title.text : "";
  const layout = Object.assign({}, fig.layout, {
    height: undefined, width: undefined, autosize: true,
    margin: {l: 52, r: 6, t: 26, b: 40},
    title: {text: title, font: {size: 11}, x: 0.01, xanchor: "left"},
    legend: {font: {size: 9}, x: 1.01, y: 1, tracegroupgap: 2}, uirevision: kind,
  });
  Plotly.react(`${kind}-map`, fig.data, layout, MAP_CONFIG);
  if (kind === "tn") {
    bindClick("tn-map", (x, y) => act("POST", "/api/trial", {tn0: [x, y], origin: "tn-map", play: true}));
  } else {
    bindClick("bn-map", (x, y) => act("POST", "/api/trial", {
      bn_clamp: [x, y], cut_upper: true, stop_at_checkpoint: true, origin: "bn-map", play: true}));
  }
}

function bindClick(id, handler) {
  const el = $(id);
  if (el.dataset.bound) { el._labClick = handler; return; }
  el.dataset.bound = "1";
  el._labClick = handler;
  el.on("plotly_click", (ev) => {
    const p = ev.points && ev.points.find((q) => q.data.type === "heatmap");
    if (p) el._labClick(Number(p.x), Number(p.y));
  });
}

async function computeMap(kind) {
  const grid = parseInt($(`${kind}-grid`).value, 10);
  const body = {grid, sensor_noise: false, motor_noise: false};
  try {
    await api("POST", `/api/maps/${kind}`, body);
  } catch (e) { return; }
  refresh();
}

// --- activity (Fig. 3) ------------------------------------------------------------------------

function activityRows(neurons) {
  const pick = (roles) => neurons.filter((n) => roles.includes(n.role));
  return [pick(["task", "bottleneck"]), pick(["motor"])];
}

function newActivityPlot(neurons, colours) {
  const [top, mid] = activityRows(neurons);
  const traces = [];
  top.forEach((n) => traces.push({x: [], y: [], name: n.label, mode: "lines",
    line: {color: colours.neurons[n.label], width: 1.6}, xaxis: "x", yaxis: "y"}));
  mid.forEach((n) => traces.push({x: [], y: [], name: n.label, mode: "lines",
    line: {color: colours.neurons[n.label], width: 1}, xaxis: "x", yaxis: "y2"}));
  for (let k = 0; k < 8; k++) {
    traces.push({x: [], y: [], name: `IR ${k}`, mode: "lines", legendgroup: "sensors",
                 line: {color: colours.sensors[k % colours.sensors.length], width: 1},
                 xaxis: "x", yaxis: "y3"});
  }
  // Fig. 3's rows: task and bottleneck neurons, motor neurons, IR inputs
  const layout = {
    margin: {l: 50, r: 10, t: 24, b: 34}, showlegend: true, legend: {x: 1.0, font: {size: 10}},
    grid: {rows: 3, columns: 1, pattern: "coupled", roworder: "top to bottom"},
    xaxis: {title: {text: "time step"}, rangemode: "tozero"},
    yaxis: {title: {text: "A (TN, BN)"}, range: [-0.02, 1.05]},
    yaxis2: {title: {text: "A (motor)"}, range: [-0.02, 1.05]},
    yaxis3: {title: {text: "I (IR)"}, range: [-0.02, 1.05]},
    shapes: [], annotations: [],
  };
  Plotly.newPlot("activity", traces, layout, PLOT_CONFIG);
  return {top, mid};
}

let activityCols = null;
let traceVersion = -1;

async function pollTrace() {
  if (traceBusy || !state || !state.trial) return;
  const t = state.trial;
  if (traceTrial === null || t.id > traceTrial) {
    traceTrial = t.id;
    traceUpto = 0;
    activityCols = null;
    traceVersion = -1;
  }
  // while playing, read as it happens; otherwise only after a change (a step, a cut)
  if (activityCols && t.status !== "playing" && state.version === traceVersion) return;
  traceVersion = state.version;
  traceBusy = true;
  try {
    // no trial_id: the answer is about the current trial, whichever it is by now
    const r = await fetch(`/api/trace?since=${traceUpto}`);
    if (!r.ok) return;
    const d = await r.json();
    if (d.trial_id !== traceTrial) { traceTrial = null; return; }  // a new trial: restart
    if (!activityCols) activityCols = newActivityPlot(d.neurons, d.colours);
    const n = d.act.length;
    if (n > 0) {
      const xs = Array.from({length: n}, (_, i) => d.since + i + 1);  // step k ends at k + 1
      const cols = [...activityCols.top, ...activityCols.mid].map((nr) => d.act.map((row) => row[nr.index]));
      for (let k = 0; k < 8; k++) cols.push(d.inputs.map((row) => row[k]));
      Plotly.extendTraces("activity", {x: cols.map(() => xs), y: cols}, cols.map((_, i) => i));
      traceUpto = d.upto;
    }
    drawEvents(d.events);
  } finally { traceBusy = false; }
}

function drawEvents(events) {
  const shapes = [], annotations = [];
  for (const e of events) {
    let label = null, color = "#4c566a";
    if (e.kind === "turn") label = e.side;
    else if (e.kind === "P1" || e.kind === "P2") { label = e.kind; color = "#d08770"; }
    else if (e.kind === "lesion") { label = e.cut_lower || e.cut_upper ? "cut" : "uncut"; color = "#bf616a"; }
    else if (e.kind === "clamp") { label = e.bn ? "clamp" : "unclamp"; color = "#b48ead"; }
    else if (e.kind === "goal") { label = `goal ${e.goal}`; color = "#2e3440"; }
    else if (e.kind === "collision" || e.kind === "timeout") { label = e.kind; color = "#bf616a"; }
    if (label === null) continue;
    const x = e.step + 1;  // the row of step k is drawn at k + 1
    shapes.push({type: "line", xref: "x", yref: "paper", x0: x, x1: x, y0: 0, y1: 1,
                 line: {color, width: 1, dash: "dot"}});
    annotations.push({x, y: 1, xref: "x", yref: "paper", text: label, showarrow: true,
                      arrowhead: 2, ay: -14, font: {size: 10, color}});
  }
  const el = $("activity");
  const key = JSON.stringify(events);
  if (el.dataset.events === key) return;
  el.dataset.events = key;
  Plotly.relayout("activity", {shapes, annotations});
}

// --- controls ---------------------------------------------------------------------------------

function bnValue() { return [Number($("bn1").value), Number($("bn2").value)]; }

function wire() {
  $("play").onclick = () => act("POST", "/api/play");
  $("pause").onclick = () => act("POST", "/api/pause");
  $("step").onclick = () => act("POST", "/api/step", {steps: 1});
  $("reset").onclick = () => act("POST", "/api/reset");
  $("speed").onchange = (e) => {
    const v = e.target.value;
    act("POST", "/api/controls", {speed: v === "max" ? "max" : Number(v)});
  };
  $("sensor-noise").onchange = (e) => act("POST", "/api/controls", {sensor_noise: e.target.checked});
  $("motor-noise").onchange = (e) => act("POST", "/api/controls", {motor_noise: e.target.checked});
  $("session").onchange = (e) => {
    if (e.target.value) act("POST", "/api/trial", {session: Number(e.target.value), origin: "session", play: true});
  };
  for (const k of ["tn1", "tn2"]) {
    $(k).oninput = () => { editing = $(k); $(k + "-out").textContent = Number($(k).value).toFixed(2); };
    $(k).onchange = () => {
      editing = null;
      act("POST", "/api/controls", {tn0: [Number($("tn1").value), Number($("tn2").value)]});
    };
  }
  $("run-tn").onclick = () => act("POST", "/api/trial",
    {tn0: [Number($("tn1").value), Number($("tn2").value)], origin: "controls", play: true});
  $("clamp").onchange = (e) => act("POST", "/api/clamp", {bn: e.target.checked ? bnValue() : null});
  for (const k of ["bn1", "bn2"]) {
    $(k).oninput = () => { editing = $(k); $(k + "-out").textContent = Number($(k).value).toFixed(2); };
    $(k).onchange = () => {
      editing = null;
      if ($("clamp").checked) act("POST", "/api/clamp", {bn: bnValue()});
    };
  }
  $("cut-upper").onchange = (e) => act("POST", "/api/lesion", {cut_upper: e.target.checked});
  $("cut-lower").onchange = (e) => act("POST", "/api/lesion", {cut_lower: e.target.checked});
  $("genome").onchange = (e) => act("POST", "/api/genome", {name: e.target.value});
  $("tn-compute").onclick = () => computeMap("tn");
  $("bn-compute").onclick = () => computeMap("bn");
}

async function main() {
  wire();
  await initLibrary();
  await applySharedUrl();  // a shared link's trial first: polling then shows it
  await refresh();
  initEvolution();
  setInterval(refresh, 250);
  setInterval(pollTrace, 120);
}

main();
