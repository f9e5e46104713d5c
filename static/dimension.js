// The TN map's boundary dimension (MODEL.md section 11) for the window the TN map shows (the
// window of the page's address): a job of the worker, queued like a map and cancellable, with
// the lab's small settings (points per level far below the CLI's 200,000; stated in the
// readout). The readout gives alpha with its error, the dimension 2 - alpha and the points; the
// plot (built on the server, app/figures.py) the fitted line through log eps against log f.
// Everything from the server reaches the page as text (textContent), never as markup.

import {$, api, fieldError} from "./api.js";
import {readField} from "./controls.js";
import {isActive, jobStatusText} from "./jobs.js";
import {PLOT_CONFIG, Plotly} from "./plot.js";
import {current, refresh} from "./store.js";

const shownFor = new Map();  // "genome|window" -> the last result the page has for it
const fetched = new Set();   // finished jobs whose result was fetched (or is on its way)
let drawn = null;            // the result drawn (its object)
let lastJob = null;          // the job this page's last request was answered with

function tnWindow(s) {
  if (s.maps.tn && s.maps.tn.window) return s.maps.tn.window.map(Number);
  const [lo, hi] = s.limits.tn0;
  return [lo, hi, lo, hi];
}

function sameWindow(a, b) {
  return a && b && a.length === 4 && a.every((v, i) => Math.abs(v - b[i]) < 1e-9);
}

function context(genome, win) { return `${genome}|${win.map(Number).join(",")}`; }

// The newest dimension job of the genome shown over the window shown.
function latestJob(s, win) {
  const name = s.genome ? s.genome.name : null;
  const mine = s.worker.jobs.filter((j) => j.kind === "tn_dimension" && j.genome === name &&
                                         sameWindow(j.window, win));
  return mine[mine.length - 1];
}

async function compute() {
  const s = current();
  if (!s) return;
  const points = readField("tn-dim-points", s.limits.dimension_points, "points per level",
                           "tn-dim-error", true);
  if (points === null) return;
  const win = tnWindow(s);
  const body = {window: win, max_points: points, levels: s.limits.dimension_levels[0], seed: 0};
  let entry;
  try {
    entry = await api("POST", "/api/maps/tn/dimension", body, "tn-dim-error");
  } catch (e) { return; }
  lastJob = entry.id;
  if (entry.cached) {
    fetched.add(entry.id);
    shownFor.set(context(entry.genome, entry.window), entry.result);
  }
  refresh();
}

async function cancel() {
  if (lastJob === null) return;
  try { await api("POST", `/api/jobs/${lastJob}/cancel`, undefined, "tn-dim-error"); }
  catch (e) { return; }
  refresh();
}

async function fetchResult(j) {
  fetched.add(j.id);
  let entry;
  try { entry = await api("GET", `/api/jobs/${j.id}`); } catch (e) { fetched.delete(j.id); return; }
  if (entry.status === "done" && entry.result) {
    shownFor.set(context(entry.genome, entry.window), entry.result);
    refresh();
  }
}

function fmt(v, digits) { return v === null || v === undefined ? "n/a" : v.toFixed(digits); }

function line(text, cls) {
  const div = document.createElement("div");
  if (cls) div.className = cls;
  div.textContent = text;
  return div;
}

// The readout's lines, as text nodes.
function readoutLines(r) {
  const levels = r.eps.length;
  const drawnPoints = Math.max(...r.n_points);
  const [x0, x1, y0, y1] = r.window;
  const head = r.alpha === null
    ? `no fit: ${r.n_fitted} of ${levels} levels have >= ${r.min_fit_uncertain} uncertain ` +
      "points, 2 are needed (more points per level, or a window with a boundary)"
    : `alpha = ${fmt(r.alpha, 3)} \u00B1 ${fmt(r.alpha_se, 3)}, boundary dimension ` +
      `2 \u2212 alpha = ${fmt(r.boundary_dimension, 3)} (${r.n_fitted} of ${levels} levels fitted)`;
  // one sequence of points serves every level: each takes as many of them as it needs
  const cost = `${drawnPoints.toLocaleString("en")} points drawn, one sequence for all ` +
    `levels (each level takes what it needs, at most ${r.max_points.toLocaleString("en")} ` +
    `per level; the command line's default ${r.cli_max_points.toLocaleString("en")}), ` +
    `${r.trials.toLocaleString("en")} trials, ${r.seconds.toFixed(1)} s`;
  // the exponent is a limit as eps -> 0: the fine scales alone, where the cap reaches them
  const fine = r.n_fitted_fine >= 2
    ? `fine scales (eps \u2264 1e-4 of the width, ${r.n_fitted_fine} levels): alpha = ` +
      `${fmt(r.alpha_fine, 3)} \u00B1 ${fmt(r.alpha_fine_se, 3)}, dimension ` +
      `${fmt(r.boundary_dimension_fine, 3)}`
    : `fine scales (eps \u2264 1e-4 of the width): ${r.n_fitted_fine} level(s) fitted, 2 are ` +
      "needed (more points per level reach them)";
  const where = `TN1 ${x0}..${x1}, TN2 ${y0}..${y1}, noise off, seed ${r.seed}`;
  return [line(head, "dim-head"), line(fine, "muted"), line(cost, "muted"),
          line(where, "muted")];
}

function draw(r) {
  const box = $("tn-dim-readout"), plot = $("tn-dim-plot");
  if (r === drawn) return;
  drawn = r;
  if (!r) {
    box.replaceChildren();
    box.dataset.alpha = "";
    plot.hidden = true;
    Plotly.purge(plot);
    return;
  }
  box.replaceChildren(...readoutLines(r));
  box.dataset.alpha = r.alpha === null ? "none" : String(r.alpha);
  plot.hidden = false;
  const fig = r.figure;
  const title = fig.layout.title && fig.layout.title.text ? fig.layout.title.text : "";
  const layout = Object.assign({}, fig.layout, {
    height: undefined, width: undefined, autosize: true, margin: {l: 52, r: 6, t: 24, b: 36},
    title: {text: title, font: {size: 11}, x: 0.01, xanchor: "left"},
    legend: {font: {size: 9}, x: 0.99, xanchor: "right", y: 0.02, yanchor: "bottom"},
  });
  Plotly.react(plot, fig.data, layout, PLOT_CONFIG);
}

export function renderDimension(s) {
  const el = $("tn-dim-points");
  const [lo, hi] = s.limits.dimension_points;
  if (el.min !== String(lo)) {
    el.min = String(lo);
    el.max = String(hi);
    if (!el.value) el.value = String(s.limits.dimension_points_default);
  }
  if (!s.genome) {
    $("tn-dim-job").textContent = "";
    $("tn-dim-cancel").hidden = true;
    draw(null);
    return;
  }
  const win = tnWindow(s);
  const j = latestJob(s, win);
  let text = "";
  if (j && (isActive(j) || j.status === "failed")) text = jobStatusText(j, s.kernels);
  if (j && j.status === "cancelled") text = "cancelled";
  if ($("tn-dim-job").textContent !== text) $("tn-dim-job").textContent = text;
  $("tn-dim-cancel").hidden = !(j && isActive(j) && j.status !== "cancelling");
  if (j) lastJob = j.id;
  if (j && j.status === "done" && !fetched.has(j.id)) fetchResult(j);
  draw(shownFor.get(context(s.genome.name, win)) || null);
}

export function wireDimension() {
  $("tn-dim-compute").onclick = compute;
  $("tn-dim-cancel").onclick = cancel;
  $("tn-dim-points").oninput = () => fieldError("tn-dim-error", "");
}
