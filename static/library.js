// The genome library panel: shipped (read-only) and saved genomes with their metadata; upload,
// download, delete, load. Every check is the server's (the same as loading a file); the page
// only shows its answer. Also the header's genome menu.

import {$, api} from "./api.js";
import {act, current, onState} from "./store.js";

let library = null;  // the last GET /api/library

function libMessage(text, ok) {
  const el = $("lib-message");
  el.textContent = text;
  el.classList.toggle("ok", !!ok);
}

function esc(text) {
  return String(text).replace(/[&<>"']/g, (c) => ({"&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;"}[c]));
}

function goalsText(g) {
  if (g.goals_reevaluated_mean !== null && g.goals_reevaluated_mean !== undefined) {
    return `${g.goals_reevaluated_mean} (mean of 10)`;
  }
  return g.goals === null || g.goals === undefined ? "" : String(g.goals);
}

function show(v) { return v === null || v === undefined ? "" : esc(v); }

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

function renderLibrary() {
  const d = library;
  if (!d) return;
  const now = currentName();
  $("lib-folder").textContent = `shipped: ${d.shipped_folder} (read-only); saved: ${d.saved_folder}`;
  const rows = d.genomes.map((g) => {
    const name = esc(g.name);
    const cls = [g.name === now ? "current" : "", g.usable ? "" : "unusable"].filter(Boolean).join(" ");
    const actions = [
      g.usable ? `<button class="lib-load" data-name="${name}">load</button>` : "",
      `<a class="lib-download" href="/api/library/${encodeURIComponent(g.name)}/file" download>download</a>`,
      `<button class="lib-delete" data-name="${name}" ${g.read_only ? "disabled title=\"shipped genomes are read-only\"" : ""}>delete</button>`,
    ].join(" ");
    if (!g.usable) {
      return `<tr class="${cls}" data-name="${name}"><td>${name}</td><td>${esc(g.source)}</td>` +
        `<td colspan="5" title="${esc(g.error)}">unusable: ${esc(g.error.slice(0, 90))}</td><td class="actions">${actions}</td></tr>`;
    }
    return `<tr class="${cls}" data-name="${name}"><td>${name}</td><td>${esc(g.source)}</td><td>${esc(g.network)}</td>` +
      `<td>${goalsText(g)}</td><td>${show(g.seed)}</td><td>${show(g.generation)}</td>` +
      `<td title="${esc(g.model_version)}">${esc(g.model_version.split("/").pop())}</td><td class="actions">${actions}</td></tr>`;
  }).join("");
  const body = $("lib-table").tBodies[0];
  if (body.dataset.html !== rows) { body.innerHTML = rows; body.dataset.html = rows; }
}

// The header's genome menu: every usable genome, plus the loaded one if it is a run's
// (run:RUN:GEN, replayed from the evolution panel or opened from a shared URL).
function renderGenomeSelect(genomes, now) {
  const sel = $("genome");
  const opt = (g) => g.usable ?
    `<option value="${esc(g.name)}">${esc(g.name)} (${esc(g.network)})</option>` :
    `<option value="${esc(g.name)}" disabled>${esc(g.name)} (unusable)</option>`;
  const groups = [["shipped", (g) => g.source !== "saved"], ["saved", (g) => g.source === "saved"]];
  let html = groups.map(([label, keep]) => {
    const items = genomes.filter(keep);
    return items.length ? `<optgroup label="${label}">${items.map(opt).join("")}</optgroup>` : "";
  }).join("");
  if (now && !genomes.some((g) => g.name === now)) {
    const label = now.startsWith("run:") ? "from an evolution run" : "loaded, not in the library";
    html += `<optgroup label="${label}"><option value="${esc(now)}">${esc(now)}</option></optgroup>`;
  }
  if (sel.dataset.html !== html) { sel.innerHTML = html; sel.dataset.html = html; }
  if (now && sel.value !== now) sel.value = now;
}

async function uploadGenome() {
  const f = $("lib-file").files[0];
  if (!f) { libMessage("choose a genome file (.json) first"); return; }
  if (library && f.size > library.max_upload_bytes) {
    libMessage(`${f.name} refused: ${f.size} bytes is more than a genome file may hold (${library.max_upload_bytes})`);
    return;
  }
  const r = await fetch(`/api/library?filename=${encodeURIComponent(f.name)}`,
                        {method: "POST", body: f, headers: {"Content-Type": "application/json"}});
  const d = await r.json().catch(() => ({}));
  if (!r.ok) {
    libMessage(`${f.name} refused: ${d.error || `HTTP ${r.status}`}`);
  } else {
    libMessage(`${f.name} added to the library as ${d.name}`, true);
    $("lib-file").value = "";
  }
  await loadLibrary();
}

async function deleteGenome(name) {
  try {
    await api("DELETE", `/api/library/${encodeURIComponent(name)}`);
    libMessage(`${name} deleted`, true);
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
