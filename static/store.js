// The page's copy of the lab state: the last /api/state, polled, and the views that follow it.
// The page never holds the only copy of anything: every change is a request to the server and
// the next state read shows it.

import {api} from "./api.js";

let state = null;        // the last /api/state
const views = [];        // functions called with each new state

export function current() { return state; }

export function onState(view) { views.push(view); }

// A state read that started before an action ended may show the lab from before it: such a
// read is dropped, so a control the user just set is never flipped back by a stale poll.
let actionSeq = 0;
let inFlight = 0;

export async function refresh() {
  const seq = actionSeq;
  let s;
  try {
    s = await api("GET", "/api/state");
  } catch (e) { return; }
  if (seq !== actionSeq || inFlight > 0) return;
  state = s;
  for (const view of views) view(s);
}

// An action (its error is shown by api(), next to ``where`` if given), then a fresh state;
// the action's answer (null if it was refused).
export async function act(method, path, body, where) {
  inFlight++;
  actionSeq++;
  let answer = null;
  try {
    answer = await api(method, path, body, where);
  } catch (e) { /* shown by api() */ }
  finally { inFlight--; actionSeq++; }
  await refresh();
  return answer;
}
