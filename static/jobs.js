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

function jobItem(j, kernels) {
  const li = document.createElement("li");
  li.dataset.job = String(j.id);
  li.dataset.status = j.status;
  const name = document.createElement("span");
  name.textContent = `${j.id}. ${jobTitle(j)}`;
  const status = document.createElement("span");
  status.className = "job-status muted";
  status.textContent = jobStatusText(j, kernels);
  li.append(name, status);
  if (j.status === "running" && j.total) {
    const bar = document.createElement("progress");
    bar.max = j.total;
    bar.value = j.done;
    li.append(bar);
  }
  if (j.status === "queued" || j.status === "running") {
    const b = document.createElement("button");
    b.className = "job-cancel";
    b.textContent = "cancel";
    b.onclick = async () => {
      try { await api("POST", `/api/jobs/${j.id}/cancel`); } catch (e) { return; }
      refresh();
    };
    li.append(b);
  }
  return li;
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
  el.replaceChildren(...jobs.slice().reverse().map((j) => jobItem(j, s.kernels)));
}
