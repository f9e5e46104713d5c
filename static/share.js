// Shareable state: the page's URL holds the current trial (genome, session or TN pair, BN
// clamp, level cuts, noise, seed, and the cuts and clamps made while it ran, with their steps)
// and the TN map's window when it is zoomed (tnwin=x0,x1,y0,y1, with its grid tngrid=N).
// Cuts are none, upper, lower, both, or a list of them with the other cuts of a bottleneck
// named by its pair: cut=lower,bn34-below (BN3-BN4 from below, a three-level genome's middle
// level); a clamp of another pair than BN1-BN2 names it: clamp=1.5,-2@bn34 (events alike).
// Opening such a URL in a fresh browser starts that trial in the lab (one POST /api/trial), so
// it shows the same trial step for step, and shows (or computes) that window of the TN map.

import {api, showMessage} from "./api.js";

let shareReady = false;  // the URL is written only once the one we were opened with is applied

// A bottleneck's token (bn12, bn34: its pair) and back.
function pairToken(b) { return `bn${2 * b + 1}${2 * b + 2}`; }
function tokenPair(token) {
  const m = /^bn([13579])([02468])$/.exec(token);
  const b = m ? (Number(m[1]) - 1) / 2 : -1;
  return m && Number(m[2]) === 2 * b + 2 ? b : null;
}

function cutName(up, low, extra = []) {
  if (!extra.length) return up && low ? "both" : up ? "upper" : low ? "lower" : "none";
  return [...(low ? ["lower"] : []), ...(up ? ["upper"] : []),
          ...extra.map(([b, side]) => `${pairToken(b)}-${side}`)].join(",");
}

// [cut_upper, cut_lower, cut_bottlenecks] of a cut value.
function cutFlags(name, where) {
  const flags = {both: [true, true], upper: [true, false], lower: [false, true], none: [false, false]}[name];
  if (flags) return [...flags, []];
  let up = false, low = false;
  const extra = [];
  for (const token of String(name).split(",")) {
    const m = /^(bn\d\d)-(below|above)$/.exec(token);
    const b = m ? tokenPair(m[1]) : null;
    if (token === "upper") up = true;
    else if (token === "lower") low = true;
    else if (b !== null) extra.push([b, m[2]]);
    else {
      throw new Error(`${where}: cut must be upper, lower, both, none or a list of upper, ` +
                      `lower and bottleneck cuts (bn12-above, bn34-below), not '${name}'`);
    }
  }
  return [up, low, extra];
}

// A clamp value: "a,b" (BN1, BN2) or "a,b@bn34" (another pair).
function clampText(bn, b) { return pairText(bn) + (b ? `@${pairToken(b)}` : ""); }
function parseClamp(text, what) {
  const [pair, token] = String(text).split("@");
  const b = token === undefined ? 0 : tokenPair(token);
  if (b === null) throw new Error(`${what}: the pair after @ is bn12 or bn34, not '${token}'`);
  return [parsePair(pair, what), b];
}

function pairText(p) { return `${p[0]},${p[1]}`; }  // shortest exact decimals (JS toString)

function parsePair(text, what) {
  const parts = String(text).split(",");
  const v = parts.map(Number);
  if (parts.length !== 2 || v.some((x) => !Number.isFinite(x))) {
    throw new Error(`${what} must be two numbers 'a,b', not '${text}'`);
  }
  return v;
}

function encodeEvent(e) {
  if (e.kind === "lesion") {
    return `${e.step}:cut:${cutName(e.cut_upper, e.cut_lower, e.cut_bottlenecks || [])}`;
  }
  return `${e.step}:clamp:${e.bn ? clampText(e.bn, e.bottleneck || 0) : "off"}`;
}

function decodeEvent(text) {
  const [step, kind, value] = text.split(":");
  const k = Number(step);
  if (!Number.isInteger(k) || value === undefined) throw new Error(`bad event '${text}'`);
  if (kind === "cut") {
    const [up, low, extra] = cutFlags(value, `event '${text}'`);
    const e = {step: k, kind: "lesion", cut_upper: up, cut_lower: low};
    if (extra.length) e.cut_bottlenecks = extra;
    return e;
  }
  if (kind === "clamp") {
    if (value === "off") return {step: k, kind: "clamp", bn: null};
    const [bn, b] = parseClamp(value, `event '${text}'`);
    return b ? {step: k, kind: "clamp", bn, bottleneck: b} : {step: k, kind: "clamp", bn};
  }
  throw new Error(`event '${text}': the kind is cut or clamp`);
}

// The query string of the lab's current trial (null: nothing to share).
export function shareQuery(s) {
  const t = s.trial, g = s.genome;
  if (!t || !g) return null;
  const su = t.setup;
  const parts = [["genome", encodeURIComponent(g.name).replace(/%3A/gi, ":")]];
  if (su.session !== null) parts.push(["session", su.session]);
  else parts.push(["tn", pairText(su.tn0)]);
  if (su.bn_clamp) parts.push(["clamp", clampText(su.bn_clamp, su.clamp_bottleneck || 0)]);
  const cut = cutName(su.cut_upper, su.cut_lower, su.cut_bottlenecks || []);
  if (cut !== "none") parts.push(["cut", cut]);
  const noise = [su.sensor_noise ? "sensor" : "", su.motor_noise ? "motor" : ""].filter(Boolean);
  parts.push(["noise", noise.length ? noise.join(",") : "off"]);
  parts.push(["seed", su.seed]);
  if (su.stop_at_checkpoint) parts.push(["stop", "checkpoint"]);
  if (t.replay_schedule && t.replay_schedule.length) {
    parts.push(["events", t.replay_schedule.map(encodeEvent).join(";")]);
  }
  const tn = s.maps && s.maps.tn;
  const [lo, hi] = s.limits.tn0;
  if (tn && tn.window && tn.window.join(",") !== [lo, hi, lo, hi].join(",")) {
    parts.push(["tnwin", tn.window.join(",")], ["tngrid", tn.grid]);
  }
  return parts.map(([k, v]) => `${k}=${v}`).join("&");
}

// The POST /api/trial body a shared query asks for; throws with what is wrong.
export function trialFromQuery(q) {
  const body = {genome: q.get("genome"), origin: "url", play: true, bn_clamp: null,
                cut_upper: false, cut_lower: false, cut_bottlenecks: [], sensor_noise: false,
                motor_noise: false};
  if (q.has("session")) {
    body.session = Number(q.get("session"));
    if (!Number.isInteger(body.session)) throw new Error(`session must be a whole number, not '${q.get("session")}'`);
  } else if (q.has("tn")) {
    body.tn0 = parsePair(q.get("tn"), "tn");
  }
  if (q.has("clamp")) [body.bn_clamp, body.clamp_bottleneck] = parseClamp(q.get("clamp"), "clamp");
  if (q.has("cut")) {
    [body.cut_upper, body.cut_lower, body.cut_bottlenecks] = cutFlags(q.get("cut"), "cut");
  }
  const noise = (q.get("noise") || "off").split(",");
  for (const n of noise) {
    if (!["sensor", "motor", "off"].includes(n)) throw new Error(`noise is sensor, motor, both (sensor,motor) or off, not '${n}'`);
  }
  body.sensor_noise = noise.includes("sensor");
  body.motor_noise = noise.includes("motor");
  if (q.has("seed")) {
    body.seed = Number(q.get("seed"));
    if (!Number.isSafeInteger(body.seed)) throw new Error(`seed must be a whole number, not '${q.get("seed")}'`);
  }
  if (q.get("stop") === "checkpoint") body.stop_at_checkpoint = true;
  if (q.get("events")) body.schedule = q.get("events").split(";").map(decodeEvent);
  return body;
}

// The TN map window of a shared URL: {window, grid}, or null (none); throws with what is wrong.
// The window lies within the TN range and the grid within the page's own (limits: the
// server's, /api/state's), as for a window dragged and a grid typed on the page: a link
// asks for no more than the page's controls could.
export function tnWindowFromQuery(q, limits) {
  if (!q.has("tnwin")) return null;
  const v = String(q.get("tnwin")).split(",").map(Number);
  if (v.length !== 4 || v.some((x) => !Number.isFinite(x))) {
    throw new Error(`tnwin must be four numbers 'x0,x1,y0,y1', not '${q.get("tnwin")}'`);
  }
  const [lo, hi] = limits.tn0;
  if (!(v[0] < v[1] && v[2] < v[3]) || Math.min(v[0], v[2]) < lo || Math.max(v[1], v[3]) > hi) {
    throw new Error(`tnwin must be x0 < x1 and y0 < y1 within [${lo}, ${hi}], not '${q.get("tnwin")}'`);
  }
  const grid = q.has("tngrid") ? Number(q.get("tngrid")) : 21;
  const [gmin, gmax] = limits.page_grid;
  if (!Number.isInteger(grid) || grid < gmin || grid > gmax) {
    throw new Error(`tngrid must be a whole number ${gmin}-${gmax}, not '${q.get("tngrid")}'`);
  }
  return {window: v, grid};
}

// Start the trial of the URL this page was opened with (if it holds one), and show the TN
// map window it names.
export async function applySharedUrl() {
  const q = new URLSearchParams(location.search);
  try {
    let zoom = null, zoomError = null;
    try {
      if (q.has("tnwin")) zoom = tnWindowFromQuery(q, (await api("GET", "/api/state")).limits);
    } catch (e) {
      zoomError = `this link's TN map window cannot be shown: ${e.message}`;
    }
    if (q.has("genome")) {
      let body;
      try { body = trialFromQuery(q); } catch (e) {
        showMessage(`this link cannot be opened: ${e.message}`);
        return;
      }
      try { await api("POST", "/api/trial", body); } catch (e) {
        showMessage(`this link cannot be opened: ${e.message}`);
        return;
      }
    }
    // said after the trial starts: a successful request clears the message line
    if (zoomError) showMessage(zoomError);
    if (zoom) {
      try {
        await api("POST", "/api/maps/tn", {grid: zoom.grid, window: zoom.window,
                                           sensor_noise: false, motor_noise: false}, "tn-error");
      } catch (e) { /* shown next to the TN map */ }
    }
  } finally { shareReady = true; }
}

export function renderShare(s) {
  if (!shareReady) return;
  const query = shareQuery(s);
  if (query !== null && location.search !== "?" + query) {
    history.replaceState(null, "", `${location.pathname}?${query}`);
  }
}
