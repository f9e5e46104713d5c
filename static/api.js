// The lab's HTTP API as the page calls it, and the page's message line.

export const $ = (id) => document.getElementById(id);

export function showMessage(text) { $("message").textContent = text; }

// The lab's token, where it requires one (served beyond loopback: app/security.py): the
// address ctrnn-lab serve prints holds it (?token=...); the page keeps it for this tab and
// takes it out of the address bar, so a shared link never carries it.
const TOKEN_KEY = "ctrnn-lab-token";
function readToken() {
  const q = new URLSearchParams(location.search);
  const given = q.get("token");
  if (given) {
    sessionStorage.setItem(TOKEN_KEY, given);
    q.delete("token");
    const rest = q.toString();
    history.replaceState(null, "", location.pathname + (rest ? "?" + rest : "") + location.hash);
  }
  return sessionStorage.getItem(TOKEN_KEY);
}
const token = readToken();

// The headers every request of the page sends (the token, if the lab has one).
export function authHeaders() { return token ? {"X-Lab-Token": token} : {}; }

// A URL the page cannot send headers with (an event stream, a download link), with the token.
export function withToken(url) {
  if (!token) return url;
  return url + (url.includes("?") ? "&" : "?") + "token=" + encodeURIComponent(token);
}

// One request; a 4xx / 5xx answer is shown in the message line and thrown (with the server's
// reason); a successful action clears the last error.
export async function api(method, path, body) {
  const opts = {method, headers: authHeaders()};
  if (body !== undefined) {
    opts.headers["Content-Type"] = "application/json";
    opts.body = JSON.stringify(body);
  }
  const r = await fetch(path, opts);
  const data = await r.json().catch(() => ({}));
  if (!r.ok) {
    const msg = data.error || `${method} ${path}: HTTP ${r.status}`;
    showMessage(msg);
    throw new Error(msg);
  }
  if (method !== "GET") showMessage("");  // an action worked: the last error is over
  return data;
}
