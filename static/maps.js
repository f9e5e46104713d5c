// The TN and BN map panels. The map figures are built on the server (app/figures.py, the
// paper's look) and kept there per genome; the page fits them to its panels, turns a click on
// a cell into that cell's trial (and marks the cell), and a rectangle dragged on the TN map
// into that window recomputed at the map's grid (zoom out: the whole TN range again); the
// boundary dimension of the window shown is dimension.js's. Each map is one tab stop for the
// keyboard too: the arrow keys move a dashed cell cursor (with Shift, ten cells), the readout
// beside the map says what the cell holds, and Enter (or Space) replays it as a click does.
// A genome whose maps were never computed gets its 21 x 21 maps when it is shown.

import {$, api, userHolds} from "./api.js";
import {readField} from "./controls.js";
import {renderDimension, wireDimension} from "./dimension.js";
import {isActive, jobStatusText} from "./jobs.js";
import {MAP_CONFIG, Plotly} from "./plot.js";
import {act, current, refresh} from "./store.js";

const KINDS = ["tn", "bn"];
const shown = {tn: null, bn: null};    // job id of the map drawn in each panel
const loading = {tn: null, bn: null};  // job id of the map being fetched for each panel
const figures = {tn: null, bn: null};  // the figure drawn (its data and layout)
const drawn = {tn: null, bn: null};    // the grid and window of the map drawn
const clicked = {tn: null, bn: null};  // the cell clicked last: {x, y, job}
const cursor = {tn: null, bn: null};   // the keyboard's cell: {r, c, job}
const keyed = {tn: false, bn: false};  // the map has the focus from, or is used by, the keyboard
const axes = {tn: null, bn: null};     // the map's cell coordinates: {x, y}, ascending
const bound = new Set();               // panels whose handlers are installed
const defaultsAsked = new Set();       // genomes whose default maps this page asked for

function wholeWindow() {
  const s = current();
  const [lo, hi] = s ? s.limits.tn0 : [-10, 10];
  return [lo, hi, lo, hi];
}

function sameWindow(a, b) {
  return a && b && a.length === 4 && a.every((v, i) => Math.abs(v - b[i]) < 1e-9);
}

// What a click on a cell (x, y) of each map starts: exactly the trial the cell was computed
// from (noise off; TN map: intact; BN map: session 1, the BNs clamped, the upper level cut,
// ending at P1 / P2), for this trial only.
const CLICKS = {
  tn: (x, y) => act("POST", "/api/trial", {
    tn0: [x, y], bn_clamp: null, cut_upper: false, cut_lower: false, sensor_noise: false,
    motor_noise: false, origin: "tn-map", play: true}, "tn-error"),
  bn: (x, y) => act("POST", "/api/trial", {
    session: 1, bn_clamp: [x, y], cut_upper: true, cut_lower: false, stop_at_checkpoint: true,
    sensor_noise: false, motor_noise: false, origin: "bn-map", play: true}, "bn-error"),
};

// A cell's outline: half a cell each way, a cell being the map's window over its grid (the
// figure's own axes arrive as typed arrays, not lists).
function outline(kind, x, y, line, name) {
  const m = drawn[kind];
  const [x0, x1, y0, y1] = m.window;
  const dx = m.grid > 1 ? Math.abs(x1 - x0) / (m.grid - 1) / 2 : 0.5;
  const dy = m.grid > 1 ? Math.abs(y1 - y0) / (m.grid - 1) / 2 : 0.5;
  return {type: "rect", xref: "x", yref: "y", x0: x - dx, x1: x + dx, y0: y - dy, y1: y + dy,
          line, name};
}

// The marks over a map: the clicked cell (solid red) and, while the keyboard uses the map,
// the cursor's cell (dotted black; a mouse user, whose click also focuses the map, never
// sees it).
function marks(kind) {
  const out = [];
  const c = clicked[kind], k = cursor[kind];
  if (!drawn[kind]) return out;
  if (c && c.job === shown[kind]) {
    out.push(outline(kind, c.x, c.y, {color: "#d62728", width: 3}, "clicked cell"));
  }
  if (k && k.job === shown[kind] && keyed[kind]) {
    // two tones, white under black, to be seen on every goal's colour, and at least
    // CURSOR_MIN_PX across where a cell is smaller (a 121 x 121 map's cells are 2 px)
    const [x, y] = cellAt(kind, k.r, k.c);
    const ring = outline(kind, x, y, {color: "#fff", width: 5}, "keyboard cell");
    const gd = $(`${kind}-map`), fl = gd._fullLayout;
    if (fl && fl.xaxis && fl.yaxis) {
      const perPx = (ax) => 1 / Math.abs(ax.l2p(1) - ax.l2p(0));
      const hx = CURSOR_MIN_PX / 2 * perPx(fl.xaxis), hy = CURSOR_MIN_PX / 2 * perPx(fl.yaxis);
      if (ring.x1 - x < hx) Object.assign(ring, {x0: x - hx, x1: x + hx});
      if (ring.y1 - y < hy) Object.assign(ring, {y0: y - hy, y1: y + hy});
    }
    out.push(ring, Object.assign({}, ring, {line: {color: "#111", width: 2, dash: "dot"},
                                            name: "keyboard cell (inner)"}));
  }
  return out;
}

const CURSOR_MIN_PX = 12;

function drawMarks(kind) {
  const fig = figures[kind];
  if (!fig) return;
  Plotly.relayout(`${kind}-map`, {shapes: [...fig.shapes, ...marks(kind)]});
  $(`${kind}-map`).dataset.clicked = clicked[kind] ? `${clicked[kind].x},${clicked[kind].y}` : "";
}

// --- the keyboard's cell -----------------------------------------------------------------

function heat(kind) {
  const fig = figures[kind];
  return fig ? fig.data.find((t) => t.type === "heatmap") : null;
}

// A figure's array: a list, or plotly's typed-array spec ({dtype, bdata}: base64 of the
// array's bytes, little-endian as every browser is), decoded as plotly itself decodes it.
const TYPED = {f8: Float64Array, f4: Float32Array, i4: Int32Array, i2: Int16Array,
               i1: Int8Array, u4: Uint32Array, u2: Uint16Array, u1: Uint8Array};

function values(v) {
  if (Array.isArray(v) || ArrayBuffer.isView(v)) return Array.from(v, Number);
  const bytes = Uint8Array.from(atob(v.bdata), (ch) => ch.charCodeAt(0));
  return Array.from(new TYPED[v.dtype](bytes.buffer), Number);
}

// Cell (row r, column c) of the map drawn: its (x, y), the very values a click reports.
function cellAt(kind, r, c) {
  return [axes[kind].x[c], axes[kind].y[r]];
}

// What the cell holds, in the words of the map's hover text.
function cellText(kind, r, c) {
  const [x, y] = cellAt(kind, r, c);
  const cd = heat(kind).customdata[r][c];
  const f = (v) => v.toFixed(2);
  return kind === "tn"
    ? `TN1 ${f(x)}, TN2 ${f(y)}: ${cd[0]} ${cd[1]}`.trimEnd()
    : `BN1 ${f(x)}, BN2 ${f(y)}: ${cd[0]} (step ${cd[1]})`;
}

function showCursor(kind) {
  const k = cursor[kind];
  const text = k && k.job === shown[kind] && keyed[kind]
    ? `${cellText(kind, k.r, k.c)}; Enter ${kind === "tn" ? "replays" : "runs"} it` : "";
  if ($(`${kind}-cursor`).textContent !== text) $(`${kind}-cursor`).textContent = text;
  $(`${kind}-map`).dataset.cursor = k ? `${k.r},${k.c}` : "";
  drawMarks(kind);
}

// The cursor of a newly focused map: on the cell clicked last, else the map's middle.
function placeCursor(kind) {
  const m = drawn[kind];
  if (!m || (cursor[kind] && cursor[kind].job === shown[kind])) return;
  const c = clicked[kind];
  if (c && c.job === shown[kind]) {
    const col = axes[kind].x.indexOf(c.x), row = axes[kind].y.indexOf(c.y);
    if (col >= 0 && row >= 0) { cursor[kind] = {r: row, c: col, job: shown[kind]}; return; }
  }
  const mid = Math.floor((m.grid - 1) / 2);
  cursor[kind] = {r: mid, c: mid, job: shown[kind]};
}

function nearest(axis, v) {
  let best = 0;
  axis.forEach((a, i) => { if (Math.abs(a - v) < Math.abs(axis[best] - v)) best = i; });
  return best;
}

const STEPS = {ArrowLeft: [0, -1], ArrowRight: [0, 1], ArrowUp: [1, 0], ArrowDown: [-1, 0]};

function replay(kind, x, y) {
  CLICKS[kind](x, y);  // the request leaves first; then the cell is marked
  clicked[kind] = {x, y, job: shown[kind]};
}

function onKey(kind, ev) {
  const k = cursor[kind], m = drawn[kind];
  if (!k || !m || k.job !== shown[kind] || ev.altKey || ev.ctrlKey || ev.metaKey) return;
  if (ev.key in STEPS || ev.key === "Enter" || ev.key === " ") keyed[kind] = true;
  if (ev.key in STEPS) {
    const [dr, dc] = STEPS[ev.key].map((v) => v * (ev.shiftKey ? 10 : 1));
    const clip = (v) => Math.min(m.grid - 1, Math.max(0, v));
    cursor[kind] = {r: clip(k.r + dr), c: clip(k.c + dc), job: k.job};  // y ascends upwards
  } else if (ev.key === "Enter" || ev.key === " ") {
    if (ev.repeat) { ev.preventDefault(); return; }  // a held key is one replay
    replay(kind, ...cellAt(kind, k.r, k.c));
  } else {
    return;
  }
  ev.preventDefault();  // the page does not scroll under the map
  showCursor(kind);
}

async function loadMap(kind, job) {
  // one fetch and one draw per map: the state poll (every 250 ms) must not start a second
  // fetch while the first is on its way, or a late Plotly.react redraws the panel under a
  // click that is already in progress and plotly drops it
  loading[kind] = job;
  let entry;
  // quiet: a genome switched elsewhere (another tab, a script) between the state naming
  // the map and this read answers 404; the next poll shows the new genome's maps instead
  try { entry = await api("GET", `/api/maps/${kind}/figure`, undefined, undefined, true); }
  catch (e) { return; }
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
    legend: {font: {size: 9}, x: 1.01, y: 1, tracegroupgap: 2},
    // a new map (another window) brings its own axes; the user's zoom of one map is kept
    uirevision: `${kind}:${entry.job}`,
  });
  // the figure's own shapes, kept apart: plotly keeps the layout it is given and its
  // relayouts write the marks into it (read back, marks drawn before would pile up)
  figures[kind] = {data: fig.data, layout, shapes: [...(fig.layout.shapes || [])]};
  // a new map (another grid, a zoom): the cursor goes on from the cell nearest to its place
  const was = cursor[kind] && axes[kind] ? cellAt(kind, cursor[kind].r, cursor[kind].c) : null;
  drawn[kind] = {grid: entry.grid, window: entry.window};
  const h = heat(kind);
  axes[kind] = {x: values(h.x), y: values(h.y)};
  cursor[kind] = was ? {r: nearest(axes[kind].y, was[1]), c: nearest(axes[kind].x, was[0]),
                        job: entry.job} : null;
  layout.shapes = [...figures[kind].shapes, ...marks(kind)];
  await Plotly.react(`${kind}-map`, fig.data, layout, MAP_CONFIG);
  $(`${kind}-map`).dataset.job = String(entry.job);
  showGrid(kind);
  bindHandlers(kind);
  if (document.activeElement === $(`${kind}-map`)) placeCursor(kind);
  showCursor(kind);
}

// The grid field shows the grid of the map drawn (a map another tab or a script computed, or
// the one kept from before a reload), so that *compute* means the map the user sees; a field
// being edited, or holding a value refused beside it, is left as the user has it.
function showGrid(kind) {
  const el = $(`${kind}-grid`);
  if (userHolds(el)) return;
  el.value = String(drawn[kind].grid);
}

function bindHandlers(kind) {
  if (bound.has(kind)) return;
  bound.add(kind);
  const gd = $(`${kind}-map`);
  gd.on("plotly_click", (ev) => {
    const p = ev.points && ev.points.find((q) => q.data.type === "heatmap");
    if (!p) return;
    const x = Number(p.x), y = Number(p.y);
    replay(kind, x, y);
    // the keyboard goes on from the cell clicked (plotly keeps a click from focusing the map)
    if (p.pointNumber) cursor[kind] = {r: p.pointNumber[0], c: p.pointNumber[1], job: shown[kind]};
    if (document.activeElement !== gd) gd.focus({preventScroll: true});
    showCursor(kind);
  });
  if (kind === "tn") {
    // a rectangle dragged on the TN map: that window, recomputed at the map's grid
    gd.on("plotly_relayout", (ev) => {
      const keys = ["xaxis.range[0]", "xaxis.range[1]", "yaxis.range[0]", "yaxis.range[1]"];
      if (!keys.every((k) => k in ev)) return;
      const [lo, hi] = current().limits.tn0;
      // within the TN range, to 1e-4 (a window as short as the URL that keeps it)
      const clip = (v) => Math.round(1e4 * Math.min(hi, Math.max(lo, Number(v)))) / 1e4;
      const [x0, x1] = [clip(ev[keys[0]]), clip(ev[keys[1]])].sort((a, b) => a - b);
      const [y0, y1] = [clip(ev[keys[2]]), clip(ev[keys[3]])].sort((a, b) => a - b);
      if (x1 - x0 < 1e-6 || y1 - y0 < 1e-6) return;
      computeMap("tn", [x0, x1, y0, y1], drawn.tn.grid);
    });
  }
}

// Compute (or show again, if the server keeps it) a map at the grid field's size, or at
// ``grid`` for a zoom; ``window``: the TN window (default: the whole range).
export async function computeMap(kind, window, grid) {
  const s = current();
  if (grid) $(`${kind}-grid`).value = String(grid);
  const g = readField(`${kind}-grid`, s.limits.page_grid, "grid", `${kind}-error`, true);
  if (g === null) return;
  const body = {grid: g, sensor_noise: false, motor_noise: false};
  if (window) body.window = window;
  try {
    await api("POST", `/api/maps/${kind}`, body, `${kind}-error`);
  } catch (e) { return; }
  refresh();
}

function latestJob(s, kind) {
  const name = s.genome ? s.genome.name : null;
  const mine = s.worker.jobs.filter((j) => j.kind === `${kind}_map` && j.genome === name);
  return mine[mine.length - 1];
}

function renderJobStatus(s) {
  for (const kind of KINDS) {
    const j = latestJob(s, kind);
    let text = "";
    if (j && (isActive(j) || j.status === "failed")) text = jobStatusText(j, s.kernels);
    $(`${kind}-job`).textContent = text;
  }
}

// A genome shown without its maps gets the 21 x 21 ones (once per page and genome).
function askDefaults(s) {
  const g = s.genome;
  if (!g || !s.worker.alive || defaultsAsked.has(g.name)) return;
  const want = ["tn", ...(s.lesion_unavailable === null ? ["bn"] : [])];
  const missing = want.filter((k) => !s.maps[k] && !(latestJob(s, k) && isActive(latestJob(s, k))));
  if (!missing.length) return;
  defaultsAsked.add(g.name);
  api("POST", "/api/maps/defaults", {}, "tn-error").then(refresh, () => {});
}

export function renderMaps(s) {
  for (const kind of KINDS) {
    // a tab stop only while a map is drawn (no dead stop for a network without levels)
    const stop = shown[kind] !== null ? 0 : -1;
    if ($(`${kind}-map`).tabIndex !== stop) $(`${kind}-map`).tabIndex = stop;
    const m = s.maps[kind];
    if (m && m.job !== shown[kind] && m.job !== loading[kind]) loadMap(kind, m.job);
    if (!m && shown[kind] !== null) {
      shown[kind] = null;
      figures[kind] = null;
      drawn[kind] = null;
      axes[kind] = null;
      cursor[kind] = null;
      $(`${kind}-cursor`).textContent = "";
      Plotly.purge($(kind + "-map"));  // and its listeners: bound again with the next map
      bound.delete(kind);
      $(`${kind}-map`).dataset.job = "";
    }
  }
  const tn = s.maps.tn;
  $("tn-zoom-out").hidden = !(tn && tn.window && !sameWindow(tn.window, wholeWindow()));
  // the BN map needs levels: its controls are off, with the reason, for a network without
  const reason = s.lesion_unavailable;
  $("bn-compute").disabled = reason !== null;
  $("bn-grid").disabled = reason !== null;
  $("bn-reason").hidden = reason === null;
  const why = reason ? `No BN map for this genome: ${reason}.` : "";
  if ($("bn-reason").textContent !== why) $("bn-reason").textContent = why;
  renderJobStatus(s);
  renderDimension(s);
  askDefaults(s);
}

export function wireMaps() {
  for (const kind of KINDS) {
    $(`${kind}-compute`).onclick = () => computeMap(kind);
    // installed once: plotly's purge of a map leaves the element's own listeners in place
    const gd = $(`${kind}-map`);
    gd.addEventListener("keydown", (ev) => { if (ev.target === gd) onKey(kind, ev); });
    gd.addEventListener("focus", () => {
      keyed[kind] = gd.matches(":focus-visible");  // Tab, not a click
      placeCursor(kind);
      showCursor(kind);
    });
    gd.addEventListener("blur", () => { keyed[kind] = false; showCursor(kind); });
  }
  $("tn-zoom-out").onclick = () => computeMap("tn", wholeWindow());
  wireDimension();
}
