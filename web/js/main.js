// Tandem's operator UI: the lobby, a play/watch page drawing the radial grid,
// and the research page. It speaks the gateway's WebSocket protocol v1
// (web/PROTOCOL.md) and its small JSON API; it holds no game rules: every
// frame says what each cell is, the trial its tick limit, each step whether
// its event is a bad one. ES modules, no build step.

import { $, store } from "./util.js";
import { Lobby, operatorName } from "./lobby.js";
import { Play } from "./play.js";
import { Research } from "./research.js";
import { route } from "./router.js";

function show() {
  const r = route();
  for (const v of ["lobby", "play", "research"]) $("view-" + v).hidden = v !== r.name;
  $("nav-lobby").classList.toggle("active", r.name === "lobby");
  $("nav-research").classList.toggle("active", r.name === "research");
  if (r.name !== "play") Play.close();
  if (r.name === "play" && Play.id !== r.id) Play.open(r.id, r.watch || !store.token(r.id));
  if (r.name === "lobby") Lobby.refresh();
  if (r.name === "research") Research.refresh();
}

// The page's state, for the browser tests and benchmarks to wait on (as
// window.tandemLatencies): modules keep their names to themselves.
window.tandem = { Play };

window.addEventListener("hashchange", show);
$("operator").value = store.operator();
operatorName();
show();
