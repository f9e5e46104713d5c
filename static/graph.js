// The network panel: the loaded genome's graph (GET /api/genome/graph, read once per load of
// a genome). Every neuron is drawn by its role, a row per level from the motors (bottom) to the
// TNs (top): for a masked genome with the roles of the levels that emerged in its connections;
// every connection that is on (a masked genome's enable bits, another kind's topology) as an
// arrow from j into i, its colour the weight's sign and its width the weight's size; the
// neurons of the separator between TNs and motors ringed. The graph measures
// (engine.graph.graph_measures: connections, modularity Q, the separator, an emerged
// bottleneck) are written beside it. Built from DOM nodes (SVG elements, textContent): nothing
// the server sends is parsed as markup.

import {$, api} from "./api.js";
import {runGenomeLabel} from "./library.js";

const SVG = "http://www.w3.org/2000/svg";
const W = 600, R = 12, ROW_PX = 46;  // the height grows with the rows (levels) drawn
// rows from the bottom: the motors' level up to the TNs'
const ROWS = ["motor", "lower", "hidden", "bottleneck", "middle", "bottleneck2", "upper", "task"];
const ROLE_COLOURS = {motor: "#2ca02c", lower: "#a3be8c", hidden: "#d8dee9",
                      bottleneck: "#1f77b4", middle: "#b0b0b0", bottleneck2: "#8c564b",
                      upper: "#f3c98b", task: "#d62728"};
const ROLE_NAMES = {motor: "motor", lower: "lower level", hidden: "hidden",
                    bottleneck: "BN (BN1, BN2)", middle: "middle level",
                    bottleneck2: "second BN pair (BN3, BN4)", upper: "upper level", task: "TN"};
const SIGN_COLOURS = {"+": "#5e81ac", "-": "#bf616a", "0": "#9a9a9a"};
const ARROWS = {"+": "pos", "-": "neg", "0": "zero"};  // the arrowheads' ids

let shownKey = null;   // genome name and load drawn
let fetching = null;

function el(tag, attrs = {}, text = null) {
  const e = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, String(v));
  if (text !== null) e.textContent = text;
  return e;
}

function titled(node, text) {
  node.appendChild(el("title", {}, text));
  return node;
}

// Each neuron's place: a row per role present (ROWS, bottom up; a role not listed there just
// above the motors), the neurons of a row spread across it. The drawing's height.
function layout(neurons) {
  const rows = ROWS.filter((r) => neurons.some((n) => n.role === r));
  const others = neurons.filter((n) => !ROWS.includes(n.role));
  if (others.length) rows.splice(1, 0, "?");
  const height = 40 + ROW_PX * rows.length;
  const pos = {};
  rows.forEach((role, k) => {
    const here = neurons.filter((n) => (role === "?" ? !ROWS.includes(n.role) : n.role === role));
    const y = height - 34 - k * ROW_PX;
    here.forEach((n, q) => {
      pos[n.index] = [(W * (q + 1)) / (here.length + 1), y];
    });
  });
  return [pos, height];
}

function edgePath(p, q) {
  // a quadratic curve from p (sender) to q (receiver), bent to its right so that i -> j and
  // j -> i are two lines, ending at q's rim (where the arrowhead sits)
  const [x1, y1] = p, [x2, y2] = q;
  const dx = x2 - x1, dy = y2 - y1, len = Math.hypot(dx, dy) || 1;
  const cx = (x1 + x2) / 2 - (dy / len) * len * 0.12, cy = (y1 + y2) / 2 + (dx / len) * len * 0.12;
  const ex = x2 - cx, ey = y2 - cy, el2 = Math.hypot(ex, ey) || 1;
  const tx = x2 - (ex / el2) * (R + 2), ty = y2 - (ey / el2) * (R + 2);
  return `M ${x1.toFixed(1)} ${y1.toFixed(1)} Q ${cx.toFixed(1)} ${cy.toFixed(1)} ` +
    `${tx.toFixed(1)} ${ty.toFixed(1)}`;
}

function loopPath([x, y]) {
  return `M ${(x - 6).toFixed(1)} ${(y - R + 2).toFixed(1)} A 8 8 0 1 1 ` +
    `${(x + 6).toFixed(1)} ${(y - R + 2).toFixed(1)}`;
}

function sign(w) { return w > 0 ? "+" : w < 0 ? "-" : "0"; }

function drawGraph(g) {
  const svg = $("graph");
  svg.replaceChildren();
  const [pos, height] = layout(g.neurons);
  svg.setAttribute("viewBox", `0 0 ${W} ${height}`);
  const defs = el("defs");
  for (const [s, colour] of Object.entries(SIGN_COLOURS)) {
    const m = el("marker", {id: `arrow-${ARROWS[s]}`,
                            viewBox: "0 0 10 10", refX: 9, refY: 5, markerWidth: 7,
                            markerHeight: 7, markerUnits: "userSpaceOnUse",
                            orient: "auto-start-reverse"});
    m.appendChild(el("path", {d: "M 0 0 L 10 5 L 0 10 z", fill: colour}));
    defs.appendChild(m);
  }
  svg.appendChild(defs);
  const label = Object.fromEntries(g.neurons.map((n) => [n.index, n.label]));
  const sep = new Set(g.measures.separator.first || []);
  const wmax = Math.max(1e-9, ...g.connections.map((c) => Math.abs(c[2])));
  const edges = el("g", {class: "edges"});
  for (const [i, j, w] of g.connections) {
    const s = sign(w);
    const d = i === j ? loopPath(pos[i]) : edgePath(pos[j], pos[i]);
    const path = el("path", {d, fill: "none", stroke: SIGN_COLOURS[s],
                             "stroke-width": (0.4 + 2.6 * Math.abs(w) / wmax).toFixed(2),
                             "stroke-opacity": 0.55, "marker-end": `url(#arrow-${ARROWS[s]})`});
    path.dataset.i = String(i);
    path.dataset.j = String(j);
    path.dataset.sign = s;
    titled(path, `w(${label[i]} \u2190 ${label[j]}) = ${w >= 0 ? "+" : ""}${w.toFixed(3)}`);
    edges.appendChild(path);
  }
  svg.appendChild(edges);
  const nodes = el("g", {class: "nodes"});
  for (const n of g.neurons) {
    const [x, y] = pos[n.index];
    const node = el("g", {class: "neuron" + (sep.has(n.index) ? " separator" : "")});
    node.dataset.index = String(n.index);
    node.dataset.role = n.role;
    if (sep.has(n.index)) {
      node.appendChild(el("circle", {cx: x, cy: y, r: R + 4, fill: "none", stroke: "#d08c00",
                                     "stroke-width": 3}));
    }
    node.appendChild(el("circle", {cx: x, cy: y, r: R, fill: ROLE_COLOURS[n.role] || "#eceff4",
                                   stroke: "#2e3440", "stroke-width": 1}));
    node.appendChild(el("text", {x, y: y + 4, "text-anchor": "middle", "font-size": 10},
                        String(n.index)));
    node.appendChild(el("text", {x, y: y + R + 11, "text-anchor": "middle", "font-size": 9,
                                 fill: "#4c566a", stroke: "#fff", "stroke-width": 3,
                                 "paint-order": "stroke"}, n.label));
    titled(node, `${n.label}: neuron ${n.index}, ${ROLE_NAMES[n.role] || n.role}` +
      `${sep.has(n.index) ? ", in the separator" : ""}, tau ${n.tau.toFixed(1)}, ` +
      `theta ${n.theta.toFixed(2)}${n.sensors ? ", fed by the IR sensors" : ""}`);
    nodes.appendChild(node);
  }
  svg.appendChild(nodes);
  svg.dataset.edges = String(g.connections.length);
  svg.dataset.genome = g.name;
}

function setText(id, text) {
  const e = $(id);
  if (e.textContent !== text) e.textContent = text;
}

function listOf(ids, label) {
  return ids.map((i) => `${label[i]} (${i})`).join(", ");
}

function measuresText(g) {
  const m = g.measures, label = Object.fromEntries(g.neurons.map((n) => [n.index, n.label]));
  const n = g.neurons.length;
  const lines = [];
  lines.push(g.masked ? `connections: ${m.connections} enabled of ${n * n} (its enable bits)` :
    `connections: ${m.connections} (the ${g.network} topology's)`);
  const [a, b] = m.modularity_split;
  lines.push(`modularity Q = ${m.modularity.toFixed(3)}` +
    (b.length ? ` (split ${a.join(" ")} | ${b.join(" ")})` : " (no split helps)"));
  if (g.null) {  // a sparse random graph is modular by chance: Q means little without this
    lines.push(`against ${g.null.samples} random graphs of ${m.connections} connections ` +
      `(seed ${g.null.seed}): their mean Q ${g.null.modularity_mean.toFixed(3)}, ` +
      `p = ${g.null.modularity_p.toFixed(3)} for a Q this high; a two-neuron separator in ` +
      `${(100 * g.null.two_neuron_rate).toFixed(1)} % of them`);
  }
  const sep = m.separator;
  let sepText;
  if (sep.size === null) sepText = "none: a TN and a motor are joined directly";
  else if (sep.size === 0) sepText = "none needed: the TNs and the motors are apart";
  else {
    const others = sep.sets.slice(1).map((s) => s.join(", "));
    sepText = `${sep.size} neuron${sep.size === 1 ? "" : "s"}: ${listOf(sep.first, label)}` +
      (others.length ? `; also ${others.join("; ")}` : "");
  }
  lines.push(`separator (TNs | motors): ${sepText}`);
  const dsep = m.separator_directed;
  lines.push(`directed separator: ${dsep.size === null ? "none" : dsep.size === 0 ?
    "none needed" : `${dsep.size} (${dsep.first.join(", ")})`}`);
  lines.push(`${g.masked ? "emerged bottleneck" : "two-neuron separator"}: ` +
    `${m.two_neuron_separator ? "yes" : "no"}`);
  if (g.bottlenecks.length) {
    lines.push("levels cut at: " + g.bottlenecks.map((x) =>
      `${x.label} = neurons ${x.neurons.join(", ")} (below: ${x.below.join(" ")}; ` +
      `above: ${x.above.join(" ")})`).join("; "));
  }
  if (g.levels_unavailable) lines.push(`level controls off: ${g.levels_unavailable}`);
  return lines;
}

// The same numbers as the drawing's tooltips, in two tables: the keyboard's and a screen
// reader's way to them (a tooltip needs a pointer).
function row(cells) {
  const tr = document.createElement("tr");
  for (const c of cells) {
    const td = document.createElement("td");
    td.textContent = c;
    tr.appendChild(td);
  }
  return tr;
}

function drawTables(g) {
  const label = Object.fromEntries(g.neurons.map((n) => [n.index, n.label]));
  const sep = new Set(g.measures.separator.first || []);
  document.querySelector("#graph-neurons tbody").replaceChildren(...g.neurons.map((n) => row([
    String(n.index), n.label,
    (ROLE_NAMES[n.role] || n.role) + (sep.has(n.index) ? ", in the separator" : ""),
    n.tau.toFixed(1), n.theta.toFixed(2), n.sensors ? "IR sensors" : ""])));
  document.querySelector("#graph-edges tbody").replaceChildren(...g.connections.map(([i, j, w]) =>
    row([`${label[i]} (${i})`, `${label[j]} (${j})`, `${w >= 0 ? "+" : ""}${w.toFixed(3)}`])));
}

function drawMeasures(g) {
  const box = $("graph-measures");
  box.replaceChildren(...measuresText(g).map((t) => {
    const li = document.createElement("li");
    li.textContent = t;
    return li;
  }));
  setText("graph-title", `${runGenomeLabel(g.name)}: ${g.network} network, ` + (g.masked ?
    "the connections its enable bits switch on" : "its topology's connections"));
}

async function load(key) {
  try {
    const g = await api("GET", "/api/genome/graph");
    if (`${g.name}|${g.load}` !== key) return;  // another genome since: the next render asks
    drawGraph(g);
    drawMeasures(g);
    drawTables(g);
    shownKey = key;
  } catch (e) { /* shown in the message line */ } finally { fetching = null; }
}

// Draw the loaded genome's graph once per load (the state names the genome and its load).
export function renderGraph(s) {
  const g = s.genome;
  if (!g) {
    if (shownKey !== null) {
      $("graph").replaceChildren();
      $("graph-measures").replaceChildren();
      for (const t of ["graph-neurons", "graph-edges"]) {
        document.querySelector(`#${t} tbody`).replaceChildren();
      }
      setText("graph-title", "no genome loaded");
      shownKey = null;
    }
    return;
  }
  const key = `${g.name}|${g.load}`;
  if (key === shownKey || fetching === key) return;
  fetching = key;
  load(key);
}
