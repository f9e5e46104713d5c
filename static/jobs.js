// The job queue: the worker's latest jobs (maps, a TN map's dimension, repeats, batches, an
// evolution) from the server's job table (/api/state's worker.jobs), each with its progress
// and, while it is queued or running, a cancel button. The worker runs one job at a time, in
// order.

import {$, api} from "./api.js";
import {refresh} from "./store.js";

const ACTIVE = ["queued", "running", "cancelling"];
const TITLES = {tn_map: "TN map", bn_map: "BN map", tn_dimension: "TN-map dimension",
                repeat: "repeat", batch: "batch", evolve: "evolution"};

export function isActive(j) { return ACTIVE.includes(j.status); }

// What a job is doing, in words. Before the worker has finished its first job its kernels may
// still be compiling (a first start, with numba's cache empty): "compiling", not "0 %".
export function jobStatusText(j, kernels) {
  if (j.status === "running" && !j.done && kernels && !kernels.worker_ready) {
    return kernels.cached ? "starting" : "compiling kernels (first start only)";
  }
  if (j.status === "running" || j.status === "cancelling") {
    const pct = j.total ? ` ${Math.round(100 * j.done / j.total)} %` : "";
    return `${j.status}${pct}`;
  }
  if (j.status === "failed") return `failed: ${j.error}`;
  return j.status;
}

function windowText(w) {
  return w ? ` [${w.map((v) => Number(v).toFixed(2)).join(", ")}]` : "";
}

function jobTitle(j) {
  const kind = TITLES[j.kind] || j.kind;
  if (j.kind === "tn_map" || j.kind === "bn_map") {
    const whole = j.window && j.window.join(",") === "-10,10,-10,10";
    return `${kind} ${j.grid}\u00D7${j.grid}${whole ? "" : windowText(j.window)}, ${j.genome}`;
  }
  if (j.kind === "tn_dimension") {
    const whole = j.window && j.window.join(",") === "-10,10,-10,10";
    return `${kind}${whole ? "" : windowText(j.window)}, ${j.max_points} points per level, ${j.genome}`;
  }
  if (j.kind === "repeat" || j.kind === "batch") return `${kind} \u00D7${j.repeats}, ${j.genome}`;
  return kind;
}

// A job's row, made once and then updated in place (a list rebuilt at each progress step
// took the keyboard's focus off its cancel button, to the top of the page).
function jobItem(j) {
  const li = document.createElement("li");
  li.dataset.job = String(j.id);
  const name = document.createElement("span");
  name.className = "job-name";
  const status = document.createElement("span");
  status.className = "job-status muted";
  li.append(name, status);
  return li;
}

function setText(el, text) {
  if (el.textContent !== text) el.textContent = text;
}

function updateItem(li, j, kernels) {
  li.dataset.status = j.status;
  setText(li.querySelector(".job-name"), `${j.id}. ${jobTitle(j)}`);
  setText(li.querySelector(".job-status"), jobStatusText(j, kernels));
  let bar = li.querySelector("progress");
  if (j.status === "running" && j.total) {
    if (!bar) {
      bar = document.createElement("progress");
      li.querySelector(".job-status").after(bar);
    }
    bar.max = j.total;
    bar.value = j.done;
    bar.setAttribute("aria-label", `job ${j.id} progress`);
  } else if (bar) {
    bar.remove();
  }
  let b = li.querySelector(".job-cancel");
  if (j.status === "queued" || j.status === "running") {
    if (!b) {
      b = document.createElement("button");
      b.className = "job-cancel";
      b.textContent = "cancel";
      b.onclick = async () => {
        try { await api("POST", `/api/jobs/${j.id}/cancel`); } catch (e) { return; }
        refresh();
      };
      li.append(b);
    }
    b.setAttribute("aria-label", `cancel job ${j.id}, ${jobTitle(j)}`);
  } else if (b) {
    b.remove();  // (its focus, if it had it, goes on in its panel: focus.js)
  }
}

export function renderJobs(s) {
  const jobs = s.worker.jobs.filter((j) => j.kind !== "evolve" || isActive(j));
  const el = $("jobs");
  const key = JSON.stringify([jobs, s.kernels.worker_ready]);
  if (el.dataset.shown === key) return;
  el.dataset.shown = key;
  if (!jobs.length) {
    const li = document.createElement("li");
    li.className = "muted";
    li.textContent = "no jobs yet";
    el.replaceChildren(li);
    return;
  }
  // newest first; rows kept are never moved (a moved node loses the focus), a new job's row
  // goes in above them, and rows of jobs no longer listed go
  const want = jobs.slice().reverse();
  const ids = new Set(want.map((j) => String(j.id)));
  for (const li of Array.from(el.children)) if (!ids.has(li.dataset.job)) li.remove();
  want.forEach((j, i) => {
    let li = el.querySelector(`li[data-job="${j.id}"]`);
    if (!li) {
      li = jobItem(j);
      el.insertBefore(li, el.children[i] || null);
    }
    updateItem(li, j, s.kernels);
  });
}
