// The genome library panel: shipped (read-only) and saved genomes with their metadata; upload,
// download, delete, load. Every check is the server's (the same as loading a file); the page
// only shows its answer. Also the header's genome menu.

import {$, api, authHeaders, userHolds, withToken} from "./api.js";
import {act, current, onState, refresh} from "./store.js";

let library = null;  // the last GET /api/library

function libMessage(text, ok) {
  const el = $("lib-message");
  el.textContent = text;
  el.classList.toggle("ok", !!ok);
}

// Goals of the maze's goals (8, or 16 on the 16-goal maze): the re-evaluated mean of 10 trials
// where the file has it, else the goals it was evolved to; the cell's title says which.
function goalsCell(g) {
  const of = g.n_goals ? ` of ${g.n_goals}` : "";
  if (g.goals_reevaluated_mean !== null && g.goals_reevaluated_mean !== undefined) {
    return el("td", {title: "the re-evaluated mean of 10 trials (noise on)"},
              `${g.goals_reevaluated_mean}${of}`);
  }
  if (g.goals === null || g.goals === undefined) return el("td", {}, "");
  return el("td", {title: "the goals when it was evolved (the file has no re-evaluated mean)"},
            `${g.goals}${of}`);
}

function show(v) { return v === null || v === undefined ? "" : String(v); }

// Generations are counted from 1 on the page: "generation N" is the Nth, N generations
// evolved. A genome the engine evolved stores its 0-based index (origin.generation), and the
// server gives the count (generations_done = index + 1); another file's number is shown as
// it stands, since how it counts is not known.
function generationCell(g) {
  if (g.generations_done !== null && g.generations_done !== undefined) {
    return el("td", {title: `the best of generation ${g.generations_done} (counted from 1; ` +
                            `the file's origin.generation ${show(g.generation)} counts from 0)`},
              String(g.generations_done));
  }
  if (g.generation === null || g.generation === undefined) return el("td", {});
  const source = g.origin && g.origin.source !== undefined ? show(g.origin.source) : "not given";
  return el("td", {title: `origin.generation as the file gives it (source ${source}): ` +
                          "whether it counts from 0 or from 1 is not known"},
            String(g.generation));
}

// The engine's 0-based generation index as the page counts generations: the Nth, from 1.
export const shownGeneration = (index) => index + 1;

// What the page calls a run's genome (run:RUN:GEN, GEN the engine's 0-based index): the
// name, and which generation's best it is, counted from 1.
export function runGenomeLabel(name) {
  const m = /^run:([^:]+):(\d+|champion)$/.exec(String(name));
  if (!m) return String(name);
  return m[2] === "champion" ? `${name} (the champion)` :
    `${name} (best of generation ${shownGeneration(Number(m[2]))})`;
}

// An element with attributes and children (strings become text nodes: no data is ever
// parsed as markup).
function el(tag, attrs, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === null || v === undefined || v === false) continue;
    if (k === "className") e.className = v;
    else if (k.startsWith("data-")) e.dataset[k.slice(5)] = v;
    else e.setAttribute(k, v === true ? "" : String(v));
  }
  e.append(...children.filter((c) => c !== null && c !== undefined));
  return e;
}

// A folder under the user's data folder as ~/.local/share/... (the full path is its title).
function shortPath(path) { return String(path).replace(/^.*?(\/\.local\/share\/)/, "~$1"); }

function currentName() {
  const s = current();
  return s && s.genome ? s.genome.name : (library ? library.current : null);
}

// Read the library again (another tab or a script may have changed it).
export async function loadLibrary() {
  let d;
  try { d = await api("GET", "/api/library"); } catch (e) { return; }
  library = d;
  renderLibrary();
  renderGenomeSelect(d.genomes, d.current);
}

function libraryRow(g, now) {
  const cls = [g.name === now ? "current" : "", g.usable ? "" : "unusable"].filter(Boolean).join(" ");
  // each button names its genome (a screen reader's list of buttons is six "load"s otherwise)
  const actions = el("td", {className: "actions"},
    g.usable ? el("button", {className: "lib-load", "data-name": g.name,
                             "aria-label": `load ${g.name}`}, "load") : null, " ",
    el("a", {className: "lib-download", download: true, "aria-label": `download ${g.name}`,
             href: withToken(`/api/library/${encodeURIComponent(g.name)}/file`)}, "download"), " ",
    el("button", {className: "lib-delete", "data-name": g.name, disabled: !!g.read_only,
                  "aria-label": `delete ${g.name}`,
                  title: g.read_only ? "shipped genomes are read-only" : null}, "delete"));
  const tr = el("tr", {className: cls || null, "data-name": g.name,
                       "aria-current": g.name === now ? "true" : null},
                el("td", {}, g.name), el("td", {}, show(g.source)));
  if (!g.usable) {
    const error = show(g.error);
    tr.append(el("td", {colspan: 5, title: error}, `unusable: ${error.slice(0, 90)}`), actions);
    return tr;
  }
  const version = show(g.model_version);
  tr.append(el("td", {}, show(g.network)), goalsCell(g), el("td", {}, show(g.seed)),
            generationCell(g),
            el("td", {title: version}, version.split("/").pop()), actions);
  return tr;
}

function renderLibrary() {
  const d = library;
  if (!d) return;
  const now = currentName();
  // a study's folder offers its runs' champions (bottleneck-01, ...), read-only as well
  $("lib-folder").textContent = `${d.shipped_is_study ? "study" : "shipped"}: ` +
    `${d.shipped_folder} (read-only); saved: ` +
    shortPath(d.saved_folder);
  $("lib-folder").title = `saved genomes: ${d.saved_folder}`;
  const body = $("lib-table").tBodies[0];
  const key = JSON.stringify([now, d.genomes]);
  if (body.dataset.shown !== key) {
    body.replaceChildren(...d.genomes.map((g) => libraryRow(g, now)));
    body.dataset.shown = key;
  }
}

// The header's genome menu: every usable genome, plus the loaded one if it is a run's
// (run:RUN:GEN, replayed from the evolution panel or opened from a shared URL).
function renderGenomeSelect(genomes, now) {
  const sel = $("genome");
  const key = JSON.stringify([now, genomes.map((g) => [g.name, g.usable, g.network, g.source])]);
  if (sel.dataset.shown !== key) {
    const opt = (g) => g.usable ?
      el("option", {value: g.name}, `${g.name} (${show(g.network)})`) :
      el("option", {value: g.name, disabled: true}, `${g.name} (unusable)`);
    const groups = [["shipped", (g) => g.source !== "saved"], ["saved", (g) => g.source === "saved"]];
    const nodes = [];
    for (const [label, keep] of groups) {
      const items = genomes.filter(keep);
      if (items.length) nodes.push(el("optgroup", {label}, ...items.map(opt)));
    }
    if (now && !genomes.some((g) => g.name === now)) {
      const label = now.startsWith("run:") ? "from an evolution run" : "loaded, not in the library";
      nodes.push(el("optgroup", {label}, el("option", {value: now}, runGenomeLabel(now))));
    }
    sel.replaceChildren(...nodes);
    sel.dataset.shown = key;
  }
  if (now && sel.value !== now && !userHolds(sel)) sel.value = now;  // (a choice being made)
}

async function uploadGenome() {
  const f = $("lib-file").files[0];
  if (!f) { libMessage("choose a genome file (.json) first"); return; }
  if (library && f.size > library.max_upload_bytes) {
    libMessage(`${f.name} refused: ${f.size} bytes is more than a genome file may hold (${library.max_upload_bytes})`);
    return;
  }
  const r = await fetch(`/api/library?filename=${encodeURIComponent(f.name)}`,
                        {method: "POST", body: f,
                         headers: {...authHeaders(), "Content-Type": "application/json"}});
  const d = await r.json().catch(() => ({}));
  if (!r.ok) {
    const why = d.error || `HTTP ${r.status}`;
    // the server's reason may begin with "refused:" itself: say it once
    libMessage(`${f.name} refused: ${why.replace(/^refused:\s*/i, "")}`);
  } else {
    libMessage(`${f.name} added to the library as ${d.name}`, true);
    $("lib-file").value = "";
  }
  await loadLibrary();
}

// Delete a saved genome, after asking; if it is the one loaded, the server moves the lab to
// the default genome in the same step (the page's address follows with the next state).
async function deleteGenome(name) {
  const s = current();
  const loaded = s && s.genome && s.genome.name === name;
  const fallback = s ? s.default_genome : null;
  const question = loaded ?
    `Delete ${name}? It is the genome loaded now: the lab moves to ${fallback || "another genome"}.` :
    `Delete ${name} from the library?`;
  if (!confirm(question)) { libMessage(`${name} kept`, true); return; }
  try {
    const d = await api("DELETE", `/api/library/${encodeURIComponent(name)}`);
    libMessage(`${name} deleted` + (d.loaded ? `; the lab shows ${d.loaded} now` : ""), true);
    if (d.loaded) refresh();
  } catch (e) { libMessage(e.message); }
  await loadLibrary();
}

export function initLibrary() {
  $("lib-upload").onclick = uploadGenome;
  $("lib-table").addEventListener("click", (ev) => {
    const b = ev.target.closest("button");
    if (!b || b.disabled) return;
    if (b.classList.contains("lib-load")) {
      act("POST", "/api/trial", {genome: b.dataset.name, session: 1, play: true, origin: "script"});
    } else if (b.classList.contains("lib-delete")) {
      deleteGenome(b.dataset.name);
    }
  });
  // the loaded genome is marked in the table and chosen in the menu as the lab changes
  onState((s) => {
    if (!library) return;
    renderGenomeSelect(library.genomes, s.genome ? s.genome.name : null);
    renderLibrary();
  });
  setInterval(loadLibrary, 3000);  // another tab or a script may change it
  return loadLibrary();
}
