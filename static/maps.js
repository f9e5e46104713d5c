// The TN and BN map panels. The map figures are built on the server (app/figures.py, the
// paper's look); the page only fits them to its panels and turns a click on a cell into a
// trial.

import {$, api} from "./api.js";
import {MAP_CONFIG, Plotly} from "./plot.js";
import {act, refresh} from "./store.js";

const KINDS = ["tn", "bn"];
const shown = {tn: null, bn: null};    // job id of the map drawn in each panel
const loading = {tn: null, bn: null};  // job id of the map being fetched for each panel
const bound = new Set();               // panels whose click handler is installed

// What a click on a cell (x, y) of each map starts.
const CLICKS = {
  tn: (x, y) => act("POST", "/api/trial", {tn0: [x, y], origin: "tn-map", play: true}),
  bn: (x, y) => act("POST", "/api/trial", {
    bn_clamp: [x, y], cut_upper: true, stop_at_checkpoint: true, origin: "bn-map", play: true}),
};

async function loadMap(kind, job) {
  // one fetch and one draw per map: the state poll (every 250 ms) must not start a second
  // fetch while the first is on its way, or a late Plotly.react redraws the panel under a
  // click that is already in progress and plotly drops it
  loading[kind] = job;
  let entry;
  try { entry = await api("GET", `/api/maps/${kind}/figure`); } catch (e) { return; }
  finally { loading[kind] = null; }
  if (entry.job === shown[kind]) return;
  shown[kind] = entry.job;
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
  bindClick(kind);
}

function bindClick(kind) {
  if (bound.has(kind)) return;
  bound.add(kind);
  $(`${kind}-map`).on("plotly_click", (ev) => {
    const p = ev.points && ev.points.find((q) => q.data.type === "heatmap");
    if (p) CLICKS[kind](Number(p.x), Number(p.y));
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

function renderJobs(jobs) {
  for (const kind of KINDS) {
    const mine = jobs.filter((j) => j.kind === `${kind}_map`);
    const j = mine[mine.length - 1];
    let text = "";
    if (j && (j.status === "queued" || j.status === "running" || j.status === "cancelling")) {
      text = `${j.status} ${j.total ? Math.round(100 * j.done / j.total) + "%" : ""}`;
    } else if (j && j.status === "failed") text = `failed: ${j.error}`;
    $(`${kind}-job`).textContent = text;
  }
}

export function renderMaps(s) {
  for (const kind of KINDS) {
    const m = s.maps[kind];
    if (m && m.job !== shown[kind] && m.job !== loading[kind]) loadMap(kind, m.job);
    if (!m && shown[kind] !== null) { shown[kind] = null; Plotly.purge($(kind + "-map")); }
  }
  renderJobs(s.worker.jobs);
}

export function wireMaps() {
  for (const kind of KINDS) $(`${kind}-compute`).onclick = () => computeMap(kind);
}
