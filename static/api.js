// The lab's HTTP API as the page calls it, and the page's message line.

export const $ = (id) => document.getElementById(id);

export function showMessage(text) { $("message").textContent = text; }

// Whether a field is the user's just now: being edited (focused), or holding a value refused
// beside it (until they edit it again). Polling never writes over such a field.
export function userHolds(el) {
  return document.activeElement === el || el.classList.contains("invalid");
}

// A menu that acts when a value is picked: a mouse's pick (or a pick in the open list) at
// once; the keys that step through a closed menu (the arrows, Home, End, a letter), which
// change its value and fire "change" at each press, only choose, and Enter or leaving the
// menu acts on the choice (Escape: back to the value it had before the keys). Arrowing
// through the genome menu loaded every genome passed on the way.
const BROWSE_KEYS = new Set(["ArrowUp", "ArrowDown", "ArrowLeft", "ArrowRight", "Home", "End",
                             "PageUp", "PageDown"]);

export function onPick(el, apply) {
  let from = null;  // the value before the keys began to choose; null: not choosing
  const commit = () => {
    const was = from;
    from = null;
    if (was !== null && el.value !== was) apply(el.value);
  };
  el.addEventListener("keydown", (e) => {
    if (e.altKey || e.ctrlKey || e.metaKey) return;
    if (BROWSE_KEYS.has(e.key) || (e.key.length === 1 && e.key !== " ")) {
      if (from === null) from = el.value;
    } else if (e.key === "Enter") commit();
    else if (e.key === "Escape" && from !== null) { el.value = from; from = null; }
  });
  el.addEventListener("change", () => { if (from === null) apply(el.value); });
  el.addEventListener("blur", commit);
}

// A button that is off for a reason stays in the Tab order: a disabled button cannot have the
// focus, so its reason (a tooltip) is out of the keyboard's reach. It is announced as
// unavailable with the reason as its description, and a press says the reason in errId.
// ``setOff(el, "")`` puts it back on; ``refusedOff(el, errId)`` is its click's first line.
export function setOff(el, reason, title = "") {
  const off = !!reason;
  if (el.getAttribute("aria-disabled") !== String(off)) el.setAttribute("aria-disabled", String(off));
  el.title = off ? reason : title;
  let why = document.getElementById(`${el.id}-why`);
  if (!why) {
    why = document.createElement("span");
    why.id = `${el.id}-why`;
    why.className = "sr-only";
    el.after(why);
    el.setAttribute("aria-describedby", why.id);
  }
  if (why.textContent !== reason) why.textContent = reason;
}

export function refusedOff(el, errId) {
  if (el.getAttribute("aria-disabled") !== "true") return false;
  fieldError(errId, el.title);
  return true;
}

// An error shown next to the control that caused it (an element of class field-error);
// "" clears it.
export function fieldError(id, text) {
  const el = $(id);
  if (el && el.textContent !== text) el.textContent = text;
}

// The lab's token, where it requires one (served beyond loopback: app/security.py): the
// address ctrnn-lab serve prints holds it (?token=...); the page keeps it for this tab and
// takes it out of the address bar, so a shared link never carries it.
// A browser that denies the page its storage (a privacy setting) keeps the token for this
// page only: it works until reloaded.
const TOKEN_KEY = "ctrnn-lab-token";
function tabStorage() {
  try { return sessionStorage; } catch (e) { return null; }
}
function readToken() {
  const q = new URLSearchParams(location.search);
  const given = q.get("token");
  const store = tabStorage();
  if (given) {
    if (store) store.setItem(TOKEN_KEY, given);
    q.delete("token");
    const rest = q.toString();
    history.replaceState(null, "", location.pathname + (rest ? "?" + rest : "") + location.hash);
  }
  return given || (store ? store.getItem(TOKEN_KEY) : null);
}
const token = readToken();

// The headers every request of the page sends (the token, if the lab has one).
export function authHeaders() { return token ? {"X-Lab-Token": token} : {}; }

// A URL the page cannot send headers with (an event stream, a download link), with the token.
export function withToken(url) {
  if (!token) return url;
  return url + (url.includes("?") ? "&" : "?") + "token=" + encodeURIComponent(token);
}

// One request; a 4xx / 5xx answer is shown next to the control that asked (``where``, the id
// of its error element) or else in the message line (``quiet``: nowhere, for a read the next
// state poll makes good), and thrown (with the server's reason); a successful action clears
// the last error there.
export async function api(method, path, body, where, quiet = false) {
  const opts = {method, headers: authHeaders()};
  if (body !== undefined) {
    opts.headers["Content-Type"] = "application/json";
    opts.body = JSON.stringify(body);
  }
  const r = await fetch(path, opts);
  const data = await r.json().catch(() => ({}));
  if (!r.ok) {
    const msg = data.error || `${method} ${path}: HTTP ${r.status}`;
    if (quiet) { /* the caller's to handle */ } else if (where) fieldError(where, msg);
    else showMessage(msg);
    const e = new Error(msg);
    e.status = r.status;
    throw e;
  }
  if (method !== "GET") {  // an action worked: the last error is over
    if (where) fieldError(where, ""); else showMessage("");
  }
  return data;
}
