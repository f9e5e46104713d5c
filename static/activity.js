// The activity panel (paper Fig. 3): TN and BN activity, the motor neurons and the IR inputs
// of the current trial, drawn as it runs, with its events marked (turns, P1 / P2, the end, and
// the cuts and clamps with the level and what they did). A three-level genome's top row also
// holds its second BN pair (BN3, BN4, dashed) and its middle level (dotted), each in the
// colour the server gives its label. Marks are the server's (engine.live
// builds them); a second exit of one junction is labelled as the re-exit after a U-turn.
// Pointing at the trace marks the robot's pose at that step in the 3-D scene (a ghost); from the
// keyboard the trace is one tab stop whose arrow keys move a step cursor that does the same and
// reads out every neuron's activity at that step (what the pointer's hover label shows).

import {$, api, authHeaders} from "./api.js";
import {PLOT_CONFIG, Plotly} from "./plot.js";
import {current} from "./store.js";

let traceTrial = null;   // trial id the panel shows
let traceUpto = 0;       // steps drawn
let traceBusy = false;
let columns = null;      // the neurons of the top and middle rows
let traceVersion = -1;   // the lab version last read
let shownEvents = [];    // the marks drawn

// The top row's roles (drawn in the neurons' order) and how each is drawn.
const TOP_ROLES = ["task", "bottleneck2", "middle", "bottleneck"];
const ROLE_LINES = {bottleneck2: {dash: "dash"}, middle: {dash: "dot", width: 1.2}};

function activityRows(neurons) {
  const pick = (roles) => neurons.filter((n) => roles.includes(n.role));
  return [pick(TOP_ROLES), pick(["motor"])];
}

function newActivityPlot(neurons, colours) {
  const [top, mid] = activityRows(neurons);
  const traces = [];
  top.forEach((n) => traces.push({x: [], y: [], name: n.label, mode: "lines",
    line: {color: colours.neurons[n.label], width: 1.6, ...(ROLE_LINES[n.role] || {})},
    xaxis: "x", yaxis: "y"}));
  mid.forEach((n) => traces.push({x: [], y: [], name: n.label, mode: "lines",
    line: {color: colours.neurons[n.label], width: 1}, xaxis: "x", yaxis: "y2"}));
  for (let k = 0; k < 8; k++) {
    traces.push({x: [], y: [], name: `IR ${k}`, mode: "lines", legendgroup: "sensors",
                 line: {color: colours.sensors[k % colours.sensors.length], width: 1},
                 xaxis: "x", yaxis: "y3"});
  }
  // Fig. 3's rows: task and bottleneck neurons, motor neurons, IR inputs
  const layout = {
    margin: {l: 50, r: 10, t: LABEL_MARGIN + MODEBAR_BAND + LABEL_ROW, b: 34},  // one label row
    showlegend: true, legend: {x: 1.0, font: {size: 10}},
    hovermode: "x unified",  // pointing anywhere at a step names it (and marks it in the scene)
    grid: {rows: 3, columns: 1, pattern: "coupled", roworder: "top to bottom"},
    xaxis: {title: {text: "time step"}, rangemode: "tozero"},
    yaxis: {title: {text: top.some((n) => n.role === "middle") ? "A (TN, BN, middle)" :
      "A (TN, BN)"}, range: [-0.02, 1.05]},
    yaxis2: {title: {text: "A (motor)"}, range: [-0.02, 1.05]},
    yaxis3: {title: {text: "I (IR)"}, range: [-0.02, 1.05]},
    shapes: [], annotations: [],
  };
  Plotly.newPlot("activity", traces, layout, PLOT_CONFIG);
  const gd = $("activity");
  delete gd.dataset.events;  // a new plot has no marks yet, whatever the last had
  shownEvents = [];
  // a zoom or a new width moves the labels closer or apart: place them again (their own
  // relayout changes nothing more, so it ends there)
  gd.on("plotly_relayout", () => drawEvents(shownEvents));
  bindHover();
  return {top, mid};
}

// --- pointing at the trace: the step, and the robot's pose then in the scene -------------------
let lastSent = null;         // the step last asked for (a move within one step asks nothing)
let markerWant = undefined;  // the step to mark next (null: none), sent one request at a time
let markerBusy = false;
let markerShown = false;     // whether the scene shows a mark

async function sendMarker() {
  if (markerBusy) return;
  markerBusy = true;
  try {
    while (markerWant !== undefined) {
      const step = markerWant;
      markerWant = undefined;
      let r = null;
      try { r = await api("POST", "/api/scene/marker", {step}); } catch (e) { /* shown */ }
      if (r && r.step !== null && step !== null) {
        const p = r.pose;
        $("trace-readout").textContent = `step ${r.step}: x ${p.x_mm.toFixed(0)} mm, ` +
          `y ${p.y_mm.toFixed(0)} mm (marked in the scene)`;
      }
    }
  } finally { markerBusy = false; }
}

function markStep(step) {
  if (step === null && !markerShown && markerWant === undefined) return;
  if (step !== null && step === lastSent && markerWant === undefined) return;
  lastSent = step;
  markerShown = step !== null;
  markerWant = step;
  sendMarker();
}

// The step under the pointer, read from the plot's x axis at every move (plotly's own hover
// events are throttled and may leave out the last move: the mark would lag the pointer).
function stepUnder(ev) {
  const gd = $("activity");
  const full = gd._fullLayout;
  if (!full || !full.xaxis || !columns) return null;
  const box = gd.getBoundingClientRect();
  const x = ev.clientX - box.left - full._size.l, y = ev.clientY - box.top - full._size.t;
  if (x < 0 || x > full._size.w || y < 0 || y > full._size.h) return null;
  const step = Math.round(full.xaxis.p2l(x));
  return Math.min(Math.max(step, 0), traceUpto);
}

// Once per page: the plot element stays (Plotly.newPlot draws into it again). The mark stays at
// the last step pointed at, as a cursor does, until another step or another trial.
function bindHover() {
  const el = $("activity");
  $("trace-readout").textContent = "";
  markStep(null);  // a new trial: no step of it pointed at yet
  keyStep = null;
  $("trace-cursor").textContent = "";
  if (el.dataset.pointer) return;
  el.dataset.pointer = "1";
  el.addEventListener("mousemove", (ev) => {
    const step = stepUnder(ev);
    if (step !== null) markStep(step);
  });
  el.addEventListener("keydown", (ev) => { if (ev.target === el) onKey(ev); });
  // a click puts the keys' cursor at the step clicked; Tab, where the robot is now
  el.addEventListener("mousedown", (ev) => {
    const step = stepUnder(ev);
    if (step !== null) keyStep = step;
  });
  el.addEventListener("focus", () => {
    if (!el.matches(":focus-visible")) return;
    if (keyStep === null) keyStep = traceUpto;
    showKeyStep();
  });
  el.addEventListener("blur", () => drawEvents(shownEvents));  // the cursor line goes
}

// --- the same from the keyboard: a step cursor ---------------------------------------------
let keyStep = null;  // the step the keys point at (of the trial drawn); null: none yet

function stepValues(step) {
  // the row of step k is drawn at x = k + 1 (the pose after k + 1 steps): x = step here
  const gd = $("activity");
  if (step < 1 || !gd.data) return "the start, before the first step";
  const parts = [], ir = [];
  for (const t of gd.data) {
    const v = t.y[step - 1];
    if (v === undefined) continue;
    if (t.legendgroup === "sensors") ir.push(v.toFixed(2));
    else parts.push(`${t.name} ${v.toFixed(2)}`);
  }
  return parts.join(", ") + (ir.length ? `; IR ${ir.join(" ")}` : "");
}

function showKeyStep() {
  if (keyStep === null) return;
  keyStep = Math.min(Math.max(keyStep, 0), traceUpto);
  markStep(keyStep);  // the ghost in the scene, and the pose in the readout
  const text = `step ${keyStep} of ${traceUpto}: ${stepValues(keyStep)}`;
  if ($("trace-cursor").textContent !== text) $("trace-cursor").textContent = text;
  drawEvents(shownEvents);  // the cursor's line
}

const KEY_MOVES = {ArrowLeft: -1, ArrowRight: 1, ArrowDown: -1, ArrowUp: 1,
                   PageDown: -100, PageUp: 100};

function onKey(ev) {
  if (ev.altKey || ev.ctrlKey || ev.metaKey) return;
  if (keyStep === null) keyStep = traceUpto;
  if (ev.key in KEY_MOVES) keyStep += KEY_MOVES[ev.key] * (ev.shiftKey ? 10 : 1);
  else if (ev.key === "Home") keyStep = 0;
  else if (ev.key === "End") keyStep = traceUpto;
  else return;
  ev.preventDefault();  // the page does not scroll under the trace
  showKeyStep();
}

const MARK_COLOURS = {turn: "#4c566a", P1: "#d08770", P2: "#d08770", lesion: "#bf616a",
                      clamp: "#b48ead", goal: "#2e3440", collision: "#bf616a",
                      timeout: "#bf616a"};

function markLabel(e, seen) {
  if (e.kind === "turn") {
    // the robot entered an arm, turned round and left the junction again: not a new turn
    const again = seen.has(e.junction);
    seen.add(e.junction);
    return again ? `${e.side} (re-exit after U-turn)` : e.side;
  }
  if (e.kind === "clamp" && e.bn) {
    return `${e.action} (${e.bn.map((v) => v.toFixed(1)).join(", ")})`;  // "clamp BN3-BN4 (..)"
  }
  if (e.kind === "lesion" || e.kind === "clamp") return e.action;
  if (e.kind === "goal") return `goal ${e.goal}`;
  return e.kind in MARK_COLOURS ? e.kind : null;
}

// Where the marks' labels stand, above the plot: a band of rows for each group (from the plot
// up: the route, the cuts and clamps, the end), so labels of different groups never share a
// row; within a group a label that would touch one before it goes a row higher.
const LABEL_GROUPS = {turn: 0, P1: 0, P2: 0, lesion: 1, clamp: 1, goal: 2, collision: 2,
                      timeout: 2};
const LABEL_FONT = 10;     // px
const LABEL_ROW = 15;      // px from one row to the next (a label is about 14 px high)
const LABEL_GAP = 6;       // px at least between two labels of one row
const LABEL_MARGIN = 10;   // px of the top margin besides the rows ...
const MODEBAR_BAND = 24;   // ... and plotly's mode bar above them (its buttons hid a label)

let measure = null;  // a canvas context measuring text as the plot's font draws it

function labelWidth(text, family) {
  if (!measure) measure = document.createElement("canvas").getContext("2d");
  measure.font = `${LABEL_FONT}px ${family}`;
  return measure.measureText(text).width;
}

// Each label's row (0: the lowest) and the rows used, for labels [{group, x, text}] at plot
// x (steps): within a group, the lowest of its rows where the label keeps LABEL_GAP from the
// labels already there; a group's rows start above the rows of the groups below it.
function labelRows(labels) {
  const gd = $("activity");
  const full = gd._fullLayout;
  const xa = full && full.xaxis;
  const toPx = xa && xa._length > 0 ? (x) => xa.l2p(x) : (x) => x;
  const family = (full && full.font && full.font.family) || "sans-serif";
  const rows = new Array(labels.length);
  const placed = labels.map((l, i) => ({...l, i, px: toPx(l.x)}));
  let base = 0;
  for (const group of [...new Set(labels.map((l) => l.group))].sort((a, b) => a - b)) {
    const ends = [];  // per row of this group: the right edge (px) of its last label
    placed.filter((l) => l.group === group)
      .sort((a, b) => a.px - b.px)
      .forEach((l) => {
        const half = labelWidth(l.text, family) / 2;
        let r = ends.findIndex((end) => l.px - half >= end + LABEL_GAP);
        if (r < 0) r = ends.push(-Infinity) - 1;
        ends[r] = l.px + half;
        rows[l.i] = base + r;
      });
    base += ends.length;
  }
  return {rows, used: base};
}

function drawEvents(events) {
  shownEvents = events;
  const shapes = [], labels = [];
  const seen = new Set();
  for (const e of events) {
    const label = markLabel(e, seen);
    if (!label) continue;
    const color = MARK_COLOURS[e.kind];
    const x = e.step + 1;  // the row of step k is drawn at k + 1
    shapes.push({type: "line", xref: "x", yref: "paper", x0: x, x1: x, y0: 0, y1: 1,
                 line: {color, width: 1, dash: "dot"}});
    labels.push({group: LABEL_GROUPS[e.kind], x, text: label, color});
  }
  // the labels stand over their step's line, in the row labelRows gives (the plot's x range
  // grows as the trial runs, bringing labels closer: they are placed again at each read)
  const gd = $("activity");
  if (keyStep !== null && document.activeElement === gd) {  // the keyboard's step
    shapes.push({type: "line", xref: "x", yref: "paper", x0: keyStep, x1: keyStep, y0: 0, y1: 1,
                 line: {color: "#1f5fbf", width: 2}, name: "keyboard step"});
  }
  const {rows, used} = labelRows(labels);
  const annotations = labels.map((l, i) => ({
    x: l.x, y: 1, xref: "x", yref: "paper", text: l.text, showarrow: false,
    xanchor: "center", yanchor: "bottom", yshift: 2 + LABEL_ROW * rows[i],
    font: {size: LABEL_FONT, color: l.color}}));
  const top = LABEL_MARGIN + MODEBAR_BAND + LABEL_ROW * Math.max(used, 1);
  const key = JSON.stringify([shapes, annotations, top]);
  if (gd.dataset.events === key) return;
  gd.dataset.events = key;
  Plotly.relayout("activity", {shapes, annotations, "margin.t": top});
}

// Read the trace from the last step drawn and extend the plot.
export async function pollTrace() {
  const state = current();
  if (traceBusy || !state || !state.trial) return;
  const t = state.trial;
  if (traceTrial === null || t.id > traceTrial) {
    traceTrial = t.id;
    traceUpto = 0;
    columns = null;
    traceVersion = -1;
  }
  // while playing, read as it happens; otherwise only after a change (a step, a cut)
  if (columns && t.status !== "playing" && state.version === traceVersion) return;
  traceVersion = state.version;
  traceBusy = true;
  try {
    // no trial_id: the answer is about the current trial, whichever it is by now
    const r = await fetch(`/api/trace?since=${traceUpto}`, {headers: authHeaders()});
    if (!r.ok) return;
    const d = await r.json();
    if (d.trial_id !== traceTrial) { traceTrial = null; return; }  // a new trial: restart
    if (!columns) columns = newActivityPlot(d.neurons, d.colours);
    const n = d.act.length;
    if (n > 0) {
      const xs = Array.from({length: n}, (_, i) => d.since + i + 1);  // step k ends at k + 1
      const cols = [...columns.top, ...columns.mid].map((nr) => d.act.map((row) => row[nr.index]));
      for (let k = 0; k < 8; k++) cols.push(d.inputs.map((row) => row[k]));
      // awaited: the labels are placed on the x axis as it stands with these steps
      await Plotly.extendTraces("activity", {x: cols.map(() => xs), y: cols},
                                cols.map((_, i) => i));
      traceUpto = d.upto;
    }
    drawEvents(d.events);
  } finally { traceBusy = false; }
}
