// The lab page: one client of the lab's HTTP API. It reads the server's state and asks for
// changes; the trial itself runs in the server and the 3-D scene comes from viser (iframe).
// This module only puts the panels together: each panel is a module of its own, and the state
// they show comes from one store (store.js).

import {pollTrace} from "./activity.js";
import {renderControls, wireControls} from "./controls.js";
import {initEvolution} from "./evolve.js";
import {keepFocus} from "./focus.js";
import {renderGraph} from "./graph.js";
import {renderJobs} from "./jobs.js";
import {initLibrary} from "./library.js";
import {renderMaps, wireMaps} from "./maps.js";
import {renderRepeat} from "./repeat.js";
import {applySharedUrl, renderShare} from "./share.js";
import {renderGenomeInfo, renderLog, renderOutcome, renderScene, renderSceneReadout,
        renderWorker} from "./status.js";
import {onState, refresh} from "./store.js";

const STATE_POLL_MS = 250;
const TRACE_POLL_MS = 120;

function render(s) {
  renderGenomeInfo(s);
  renderControls(s);
  renderGraph(s);
  renderOutcome(s.trial);
  renderSceneReadout(s.trial);
  renderLog(s.history);
  renderScene(s.scene);
  renderMaps(s);
  renderJobs(s);
  renderRepeat(s);
  renderWorker(s.worker);
  renderShare(s);
  keepFocus();
}

async function main() {
  wireControls();
  wireMaps();
  onState(render);
  await initLibrary();
  await applySharedUrl();  // a shared link's trial first: polling then shows it
  await refresh();
  initEvolution();
  setInterval(refresh, STATE_POLL_MS);
  setInterval(pollTrace, TRACE_POLL_MS);
}

main();
