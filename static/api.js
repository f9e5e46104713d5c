// The lab's HTTP API as the page calls it, and the page's message line.

export const $ = (id) => document.getElementById(id);

export function showMessage(text) { $("message").textContent = text; }

// One request; a 4xx / 5xx answer is shown in the message line and thrown (with the server's
// reason); a successful action clears the last error.
export async function api(method, path, body) {
  const opts = {method, headers: {}};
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
