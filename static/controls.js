// The controls panel: play / pause / step / reset, speed, noise, the session menu and TN
// sliders, and the levels (BN clamp, level cuts). Every range comes from the server
// (/api/state's limits, the engine's tables); the levels shown are the running trial's own.

import {$} from "./api.js";
import {act} from "./store.js";

let editing = null;      // the control the user is dragging (not overwritten by polling)
let shownLimits = null;  // the limits the fields were built with

function setIfIdle(el, value) {
  if (editing !== el && document.activeElement !== el) el.value = value;
}

function setRange(el, [lo, hi]) {
  el.min = String(lo);
  el.max = String(hi);
}

// Slider ranges, number-field bounds and the speed menu, from the server's limits.
export function applyLimits(limits) {
  const key = JSON.stringify(limits);
  if (key === shownLimits) return;
  shownLimits = key;
  for (const id of ["tn1", "tn2"]) setRange($(id), limits.tn0);
  for (const id of ["bn1", "bn2"]) setRange($(id), limits.bn_clamp);
  for (const id of ["tn-grid", "bn-grid"]) setRange($(id), limits.page_grid);
  setRange($("evo-seed"), limits.seed);
  setRange($("evo-generations"), limits.generations);
  const speed = $("speed");
  const was = speed.value;
  speed.replaceChildren(...limits.speeds.map((v) => new Option(`${v}x`, String(v))),
                        new Option("as fast as possible", "max"));
  if (was) speed.value = was;
}

function renderSessions(g, c) {
  const sel = $("session");
  if (sel.options.length !== g.sessions.length + 1 || sel.dataset.genome !== g.name) {
    sel.replaceChildren(new Option("(sliders)", ""), ...g.sessions.map((x) =>
      new Option(`${x.session}: ${x.tn0.map((v) => v.toFixed(2)).join(", ")}`, String(x.session))));
    sel.dataset.genome = g.name;
  }
  setIfIdle(sel, c.session === null ? "" : String(c.session));
}

export function renderControls(s) {
  applyLimits(s.limits);
  const g = s.genome;
  const c = s.controls;
  setIfIdle($("speed"), String(c.speed));
  $("sensor-noise").checked = c.sensor_noise;
  $("motor-noise").checked = c.motor_noise;
  if (g) renderSessions(g, c);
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
}

function bnValue() { return [Number($("bn1").value), Number($("bn2").value)]; }

function slider(k, onChange) {
  $(k).oninput = () => { editing = $(k); $(k + "-out").textContent = Number($(k).value).toFixed(2); };
  $(k).onchange = () => { editing = null; onChange(); };
}

export function wireControls() {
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
    slider(k, () => act("POST", "/api/controls", {tn0: [Number($("tn1").value), Number($("tn2").value)]}));
  }
  $("run-tn").onclick = () => act("POST", "/api/trial",
    {tn0: [Number($("tn1").value), Number($("tn2").value)], origin: "controls", play: true});
  $("clamp").onchange = (e) => act("POST", "/api/clamp", {bn: e.target.checked ? bnValue() : null});
  for (const k of ["bn1", "bn2"]) {
    slider(k, () => { if ($("clamp").checked) act("POST", "/api/clamp", {bn: bnValue()}); });
  }
  $("cut-upper").onchange = (e) => act("POST", "/api/lesion", {cut_upper: e.target.checked});
  $("cut-lower").onchange = (e) => act("POST", "/api/lesion", {cut_lower: e.target.checked});
  $("genome").onchange = (e) => act("POST", "/api/genome", {name: e.target.value});
}
