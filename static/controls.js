// The controls panel: play / pause / step / to the end / reset, speed, noise (the trial's seed,
// new noise, repeat x N), the session menu and the TN pair (a slider and an exact number field
// each), and the levels (BN clamp, level cuts). Every range comes from the server (/api/state's
// limits, the engine's tables) and is enforced here before a request is sent; an error is shown
// next to the control that caused it. The levels shown are the running trial's own; once it has
// ended, the standing ones (those the next trial starts with). The level controls are built
// from the bottlenecks the loaded genome has (/api/state's genome.bottlenecks): a two-level
// genome has the upper and lower cut; a three-level genome also the cuts of BN1-BN2 from above
// and BN3-BN4 from below (its middle level), and a choice of the pair the BN clamp holds.

import {$, fieldError, onPick, refusedOff, setOff, userHolds} from "./api.js";
import {startRepeat} from "./repeat.js";
import {act, current} from "./store.js";

let editing = null;      // the control the user is dragging (not overwritten by polling)
let shownLimits = null;  // the limits the fields were built with
let limits = null;

// A field the user is dragging, editing or holds a refused value in is left as it is
// (``userHolds``): polling never wipes what the user typed.
function setIfIdle(el, value) {
  if (editing !== el && !userHolds(el) && el.value !== String(value)) {
    el.value = value;
  }
}

function setRange(el, [lo, hi]) {
  el.min = String(lo);
  el.max = String(hi);
}

// The largest seed the page can carry exactly (a JavaScript number) within the engine's range.
export function seedRange() {
  return [limits.seed[0], Math.min(limits.seed[1], Number.MAX_SAFE_INTEGER)];
}

// The server's limits the page was last given (/api/state's limits).
export function pageLimits() {
  return limits;
}

// Slider ranges, number-field bounds and the speed menu, from the server's limits.
export function applyLimits(lim) {
  limits = lim;
  const key = JSON.stringify(lim);
  if (key === shownLimits) return;
  shownLimits = key;
  for (const id of ["tn1", "tn2", "tn1-num", "tn2-num"]) setRange($(id), lim.tn0);
  for (const id of ["bn1", "bn2"]) setRange($(id), lim.bn_clamp);
  for (const id of ["tn-grid", "bn-grid"]) setRange($(id), lim.page_grid);
  setRange($("repeat-n"), lim.repeats);
  setRange($("seed"), seedRange());
  setRange($("evo-seed"), seedRange());
  setRange($("evo-generations"), lim.generations);
  const speed = $("speed");
  const was = speed.value;
  speed.replaceChildren(...lim.speeds.map((v) => new Option(`${v}x`, String(v))),
                        new Option("as fast as possible", "max"));
  if (was) speed.value = was;
  const net = $("evo-network");
  const chosen = net.value;
  net.replaceChildren(...lim.networks.map(([kind, label]) => new Option(label, kind)));
  if (chosen && lim.networks.some(([kind]) => kind === chosen)) net.value = chosen;
}

// A number field's value if it is a number within [lo, hi] (an integer where asked), else
// null, with the reason next to the field (``errId``). The reason stays until the field is
// edited again: then it goes, with the field's mark (another field's reason stays).
export function readField(id, [lo, hi], what, errId, integer = false) {
  const el = $(id);
  const text = el.value.trim();
  const v = Number(text);
  let why = "";
  if (text === "" || !Number.isFinite(v)) why = `${what} must be a number`;
  else if (integer && !Number.isInteger(v)) why = `${what} must be a whole number`;
  else if (v < lo || v > hi) why = `${what} must be within [${lo}, ${hi}], not ${text}`;
  else if (integer && !Number.isSafeInteger(v)) {
    why = `${what} must be at most ${Number.MAX_SAFE_INTEGER} (the largest whole number ` +
      "the page carries exactly)";
  }
  el.classList.toggle("invalid", !!why);
  // the reason is the field's description: a screen reader reads it with the field
  el.setAttribute("aria-invalid", why ? "true" : "false");
  if (why) el.setAttribute("aria-describedby", errId);
  fieldError(errId, why);
  if (why) {
    el.addEventListener("input", () => {
      el.classList.remove("invalid");
      el.setAttribute("aria-invalid", "false");
      const err = $(errId);
      if (err && err.textContent === why) fieldError(errId, "");
    }, {once: true});
  }
  return why ? null : v;
}

function renderSessions(g, c) {
  const sel = $("session");
  if (sel.options.length !== g.sessions.length + 1 || sel.dataset.genome !== g.name) {
    sel.replaceChildren(new Option("(sliders)", ""), ...g.sessions.map((x) =>
      new Option(`${x.session}: ${x.tn0.map((v) => v.toFixed(3)).join(", ")}`, String(x.session))));
    sel.dataset.genome = g.name;
  }
  setIfIdle(sel, c.session === null ? "" : String(c.session));
}

function pairText(p) { return `(${p.map((v) => v.toFixed(2)).join(", ")})`; }

// The name of bottleneck b (lowest first): its pair, as the engine names it (BN1-BN2, BN3-BN4).
export function bottleneckLabel(b) { return `BN${2 * b + 1}-BN${2 * b + 2}`; }

// The cuts of a trial or of the standing levels other than upper and lower, as "b:side" keys.
function extraCuts(lesion) {
  return new Set((lesion.cut_bottlenecks || []).map(([b, side]) => `${b}:${side}`));
}

let levelsKey = null;  // the genome (name and load) the level controls were built for

// The level controls for the loaded genome's bottlenecks: the upper and lower cut name what
// they cut where the genome has more than one bottleneck; the other cuts of a bottleneck
// (neither the lowest from below nor the highest from above) get a checkbox each; the clamp's
// pair menu lists the pairs.
function buildLevels(g) {
  const key = g ? `${g.name}|${g.load}` : "";
  if (key === levelsKey) return;
  levelsKey = key;
  const bns = g ? g.bottlenecks : [];
  const n = bns.length;
  $("cut-lower-name").textContent = n > 1 ? `cut lower level (${bns[0].label} from below)` :
    "cut lower level";
  $("cut-upper-name").textContent = n > 1 ? `cut upper level (${bns[n - 1].label} from above)` :
    "cut upper level";
  const extras = [];
  bns.forEach((bn, b) => {
    for (const side of ["below", "above"]) {
      if ((b === 0 && side === "below") || (b === n - 1 && side === "above")) continue;
      const box = document.createElement("input");
      box.type = "checkbox";
      box.id = `cut-b${b}-${side}`;
      box.dataset.bottleneck = String(b);
      box.dataset.side = side;
      box.onchange = () => toggleCut(b, side, box.checked);
      const label = document.createElement("label");
      label.title = `every weight between ${bn.label} (neurons ${bn.neurons.join(", ")}) and ` +
        `neurons ${bn[side].join(", ")}, both directions`;
      label.append(box, ` cut ${bn.label} from ${side} (middle level)`);
      extras.push(label);
    }
  });
  $("bottleneck-cuts").replaceChildren(...extras);
  const pair = $("clamp-pair");
  pair.replaceChildren(...bns.map((bn) => new Option(bn.label, String(bn.index))));
  $("clamp-pair-label").hidden = n < 2;
}

// The clamp's pair (the menu's, BN1-BN2 where there is one pair only).
function clampPair() {
  const v = Number($("clamp-pair").value);
  return Number.isInteger(v) && v >= 0 ? v : 0;
}

function pairNames(b) { return [`BN${2 * b + 1}`, `BN${2 * b + 2}`]; }

// What the level controls show now: the running trial's levels, else the standing ones.
function shownLevels() {
  const s = current();
  if (!s) return null;
  const t = s.trial, c = s.controls;
  const running = t && t.status !== "done";
  return running ? t.lesion : c;
}

function toggleCut(b, side, on) {
  const now = shownLevels();
  const cuts = extraCuts(now || {});
  cuts[on ? "add" : "delete"](`${b}:${side}`);
  const list = [...cuts].map((k) => { const [x, y] = k.split(":"); return [Number(x), y]; });
  act("POST", "/api/lesion", {cut_bottlenecks: list}, "levels-error");
}

// What this trial does with its levels that the standing levels (the next trial's) do not: a
// BN-map cell's trial is clamped and cut for itself only.
function oneOffText(t, c) {
  if (!t || t.status === "done") return "";
  const parts = [];
  const clamp = t.bn_clamp, standing = c.bn_clamp;
  if (JSON.stringify(clamp) !== JSON.stringify(standing)) {
    parts.push(clamp ? `BNs clamped at ${pairText(clamp)}` : "BNs free");
  }
  if (clamp && (t.clamp_bottleneck || 0) !== (c.clamp_bottleneck || 0)) {
    parts.push(`the clamp holds ${bottleneckLabel(t.clamp_bottleneck || 0)}`);
  }
  for (const [level, key] of [["upper", "cut_upper"], ["lower", "cut_lower"]]) {
    if (t.lesion[key] !== c[key]) parts.push(`${level} level ${t.lesion[key] ? "cut" : "intact"}`);
  }
  const mine = extraCuts(t.lesion), next = extraCuts(c);
  for (const k of new Set([...mine, ...next])) {
    if (mine.has(k) === next.has(k)) continue;
    const [b, side] = k.split(":");
    parts.push(`${bottleneckLabel(Number(b))} from ${side} ${mine.has(k) ? "cut" : "intact"}`);
  }
  return oneOffNote(t, parts, "levels");
}

// "This trial only (where from): what differs. The next trial runs with the <what> set here."
// ("" where nothing differs).
function oneOffNote(t, parts, what) {
  if (!parts.length) return "";
  return `This trial only (${originText(t)}): ${parts.join(", ")}. The next trial runs with ` +
    `the ${what} set here.`;
}

// Where a trial's one-off settings come from, in words.
function originText(t) {
  return {"bn-map": "a BN-map cell", "tn-map": "a TN-map cell",
          "repeat": "a repeat's trial"}[t.setup.origin] || "its setup";
}

// The same for noise: a map cell's trial runs without noise, a repeat's with the noise it
// ran with, whatever the checkboxes (the next trial's) say.
function noiseOneOffText(t, c) {
  if (!t || t.status === "done") return "";
  const parts = [];
  for (const [name, key] of [["sensor", "sensor_noise"], ["motor", "motor_noise"]]) {
    if (t.setup[key] !== c[key]) parts.push(`${name} noise ${t.setup[key] ? "on" : "off"}`);
  }
  return oneOffNote(t, parts, "noise");
}

function renderHint(t, g) {
  const el = $("hint");
  let text = "";
  if (t && t.status === "paused" && t.step === 0 && !t.result) {
    const what = t.setup.session ? `Session ${t.setup.session}` : "The trial";
    text = `${what} is ready: press \u25B6 play` + (g ? ", pick another session, or click a " +
      "cell of a map (a TN-map cell replays from home what the cell shows)." : ".");
  }
  el.hidden = !text;
  if (el.textContent !== text) el.textContent = text;
}

export function renderControls(s) {
  applyLimits(s.limits);
  const g = s.genome;
  const c = s.controls;
  const t = s.trial;
  setIfIdle($("speed"), String(c.speed));
  $("speed-note").textContent = g ? `1x = real time: one ${g.dt_ms} ms control step per ` +
    `${g.dt_ms} ms (this genome's dt_ms)` : "";
  $("sensor-noise").checked = c.sensor_noise;
  $("motor-noise").checked = c.motor_noise;
  if (c.seed !== null && c.seed !== undefined) setIfIdle($("seed"), String(c.seed));
  if (g) renderSessions(g, c);
  for (const [k, v] of [["tn1", c.tn0[0]], ["tn2", c.tn0[1]]]) {
    setIfIdle($(k), v);
    if (editing !== $(k)) setIfIdle($(k + "-num"), String(v));
  }
  const done = !t || t.status === "done";
  $("finish").disabled = done;
  $("play").disabled = done;
  $("step").disabled = done;
  $("pause").disabled = !t || t.status !== "playing";
  // new noise runs this trial's setup with another seed: with its noise off (and no slip)
  // that is the same trial again
  const random = t && (t.setup.sensor_noise || t.setup.motor_noise ||
                       (g && g.conditions && g.conditions.slip > 0));
  setOff($("new-noise"), random ? "" :
    "this trial runs without noise: another seed would give the same trial (turn noise on)",
    "this trial's setup again with a fresh noise seed");
  renderHint(t, g);
  // levels: disabled (with the engine's reason) for a network without them
  buildLevels(g);
  const reason = s.lesion_unavailable;
  $("levels").disabled = reason !== null;
  $("levels-reason").hidden = reason === null;
  $("levels-reason").textContent = reason ? `Lesions and clamps are off: ${reason}.` : "";
  const running = t && t.status !== "done";
  const clampNow = running ? t.bn_clamp : c.bn_clamp;
  $("clamp").checked = clampNow !== null;
  if (clampNow) {
    setIfIdle($("bn1"), clampNow[0]);
    setIfIdle($("bn2"), clampNow[1]);
    setIfIdle($("clamp-pair"), String((running ? t.clamp_bottleneck : c.clamp_bottleneck) || 0));
  }
  const names = pairNames(clampPair());
  $("bn1-name").textContent = names[0];
  $("bn2-name").textContent = names[1];
  for (const k of ["bn1", "bn2"]) $(k + "-out").textContent = Number($(k).value).toFixed(2);
  const lesion = running ? t.lesion : c;
  $("cut-upper").checked = lesion.cut_upper;
  $("cut-lower").checked = lesion.cut_lower;
  const cuts = extraCuts(lesion);
  for (const box of $("bottleneck-cuts").querySelectorAll("input")) {
    box.checked = cuts.has(`${box.dataset.bottleneck}:${box.dataset.side}`);
  }
  for (const [id, text] of [["levels-oneoff", oneOffText(t, c)],
                            ["noise-oneoff", noiseOneOffText(t, c)]]) {
    $(id).hidden = !text;
    if ($(id).textContent !== text) $(id).textContent = text;
  }
}

function bnValue() { return [Number($("bn1").value), Number($("bn2").value)]; }

// A slider sends its value when a drag ends; arrow keys send one change per press, so those
// are gathered and sent once the keys have rested KEYS_REST_MS (fifteen presses on a running
// trial's clamp were fifteen clamp events in its record).
const KEYS_REST_MS = 400;
function slider(k, onChange) {
  let keyed = false, timer = null;
  const send = () => { timer = null; keyed = false; editing = null; onChange(); };
  $(k).onkeydown = () => { keyed = true; };
  $(k).oninput = () => { editing = $(k); $(k + "-out").textContent = Number($(k).value).toFixed(2); };
  $(k).onchange = () => {
    clearTimeout(timer);
    if (keyed) timer = setTimeout(send, KEYS_REST_MS);
    else send();
  };
}

// The TN pair of the exact number fields (null, with the reason beside them, if out of range).
function tnPair() {
  const a = readField("tn1-num", limits.tn0, "TN1", "tnpair-error");
  const b = a === null ? null : readField("tn2-num", limits.tn0, "TN2", "tnpair-error");
  return a === null || b === null ? null : [a, b];
}

export function wireControls() {
  $("play").onclick = () => act("POST", "/api/play");
  $("pause").onclick = () => act("POST", "/api/pause");
  $("step").onclick = () => act("POST", "/api/step", {steps: 1});
  $("finish").onclick = () => act("POST", "/api/trial/finish");
  $("reset").onclick = () => act("POST", "/api/reset");
  $("speed").onchange = (e) => {
    const v = e.target.value;
    act("POST", "/api/controls", {speed: v === "max" ? "max" : Number(v)});
  };
  $("sensor-noise").onchange = (e) => act("POST", "/api/controls", {sensor_noise: e.target.checked});
  $("motor-noise").onchange = (e) => act("POST", "/api/controls", {motor_noise: e.target.checked});
  $("seed").onchange = () => {
    const seed = readField("seed", seedRange(), "the seed", "noise-error", true);
    if (seed !== null) act("POST", "/api/trial/again", {seed}, "noise-error");
  };
  $("new-noise").onclick = () => {
    if (!refusedOff($("new-noise"), "noise-error")) act("POST", "/api/trial/again", {}, "noise-error");
  };
  $("repeat").onclick = () => {
    const n = readField("repeat-n", limits.repeats, "repeats", "noise-error", true);
    if (n !== null) startRepeat(n);
  };
  onPick($("session"), (v) => {
    if (v) act("POST", "/api/trial", {session: Number(v), origin: "session", play: true});
  });
  for (const k of ["tn1", "tn2"]) {
    $(k).oninput = () => { editing = $(k); $(k + "-num").value = $(k).value; };
    $(k).onchange = () => {
      editing = null;
      const pair = tnPair();
      if (pair) act("POST", "/api/controls", {tn0: pair}, "tnpair-error");
    };
    $(k + "-num").onchange = () => {
      const pair = tnPair();
      if (!pair) return;
      $(k).value = $(k + "-num").value;
      act("POST", "/api/controls", {tn0: pair}, "tnpair-error");
    };
  }
  $("run-tn").onclick = () => {
    const pair = tnPair();
    if (pair) act("POST", "/api/trial", {tn0: pair, origin: "controls", play: true}, "tnpair-error");
  };
  $("clamp").onchange = (e) => act("POST", "/api/clamp", e.target.checked ?
    {bn: bnValue(), bottleneck: clampPair()} : {bn: null}, "levels-error");
  for (const k of ["bn1", "bn2"]) {
    slider(k, () => {
      if ($("clamp").checked) act("POST", "/api/clamp", {bn: bnValue(), bottleneck: clampPair()}, "levels-error");
    });
  }
  $("clamp-pair").onchange = () => {
    const names = pairNames(clampPair());
    $("bn1-name").textContent = names[0];
    $("bn2-name").textContent = names[1];
    if ($("clamp").checked) act("POST", "/api/clamp", {bn: bnValue(), bottleneck: clampPair()}, "levels-error");
  };
  $("cut-upper").onchange = (e) => act("POST", "/api/lesion", {cut_upper: e.target.checked}, "levels-error");
  $("cut-lower").onchange = (e) => act("POST", "/api/lesion", {cut_lower: e.target.checked}, "levels-error");
  onPick($("genome"), (name) => act("POST", "/api/genome", {name}));
}
