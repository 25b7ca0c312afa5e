// Tandem's operator UI: the lobby, a play/watch page drawing the radial grid,
// and the research page. It speaks the gateway's WebSocket protocol v1
// (web/PROTOCOL.md) and its small JSON API; it holds no game rules: every
// frame says what each cell is, the trial its tick limit, each step whether
// its event is a bad one. ES modules, no build step.

import { $, store, toast } from "./util.js";
import { Grid } from "./grid.js";
import { api } from "./api.js";
import { Lobby, operatorName } from "./lobby.js";
import { Play } from "./play.js";
import { Research } from "./research.js";
import { Studies } from "./studies.js";
import { Study } from "./study.js";
import { route } from "./router.js";

const VIEWS = ["lobby", "play", "research", "study"];

// Who this page is on a gateway with logins (GET /api/v1/me).
let me = { logins: false };

// With logins: an operator plays under its own name only and has no
// research page.
function applyLogin() {
  const operator = me.role === "operator";
  $("view-login").hidden = true;
  $("nav-research").hidden = operator;
  Research.admin = !me.logins || me.role === "admin";
  $("logout").hidden = !me.name;
  if (me.name) {
    $("who").textContent = `${me.name} (${me.role})`;
    $("operator").value = me.name;
    $("operator").disabled = operator;
    if (operator) store.setOperator(me.name);
  }
}

async function login(token) {
  try {
    me = await api("/api/v1/login", { token });
    applyLogin();
    return true;
  } catch (e) { toast("log in: " + e.message); return false; }
}

// A participant's page (/p/CODE): the study's steps, and the play view for
// its episodes (#/play/ID, #/watch/ID, so a reload rejoins).
function showStudy() {
  const r = route();
  const view = r.name === "play" ? "play" : "study";
  for (const v of VIEWS) $("view-" + v).hidden = v !== view;
  if (r.name !== "play") { Play.close(); Study.refresh(); return; }
  Study.showHints(r.watch);
  if (Play.id !== r.id) Play.open(r.id, r.watch || !store.token(r.id));
}

function show() {
  if (Study.code) return showStudy();
  let r = route();
  if (r.name === "login") {
    // A participant link: log in, then drop the token from the address bar.
    const token = r.token;
    history.replaceState(null, "", "#/lobby");
    login(decodeURIComponent(token)).then(show);
    return;
  }
  if (me.logins && !me.name) {
    for (const v of VIEWS) $("view-" + v).hidden = true;
    $("view-login").hidden = false;
    return;
  }
  if (r.name === "research" && me.role === "operator") r = { name: "lobby" };
  for (const v of VIEWS) $("view-" + v).hidden = v !== r.name;
  $("nav-lobby").classList.toggle("active", r.name === "lobby");
  $("nav-research").classList.toggle("active", r.name === "research");
  if (r.name !== "play") Play.close();
  if (r.name === "play" && Play.id !== r.id) Play.open(r.id, r.watch || !store.token(r.id));
  if (r.name === "lobby") Lobby.refresh();
  if (r.name === "research") { Research.refresh(); Studies.refresh(); }
}

// The page's state, for the browser tests and benchmarks to wait on (as
// window.tandemLatencies): modules keep their names to themselves.
window.tandem = { Play, Grid, Study };

// Leaving a trial that waits for this operator (the lobby link, the
// research page) asks first, and stops it: a lockstep trial without a human
// timeout would otherwise wait for ever. Declined, the page stays.
window.addEventListener("hashchange", async (e) => {
  const r = route();
  if (Play.active() && !(r.name === "play" && r.id === Play.id)) {
    if (!window.confirm("Leave this trial? It ends now (recorded as terminated).")) {
      history.replaceState(null, "", new URL(e.oldURL).hash);
      return;
    }
    await Play.stop();
  }
  show();
});
// Closing or reloading the tab while playing: the browser asks (a reload
// rejoins the trial where it was).
window.addEventListener("beforeunload", (e) => {
  if (Play.active()) e.preventDefault();
});
$("login-form").addEventListener("submit", async (e) => {
  e.preventDefault();
  if (await login($("login-token").value.trim())) { $("login-token").value = ""; show(); }
});
$("logout").addEventListener("click", async () => {
  await api("/api/v1/logout", {}).catch(() => {});
  location.reload();
});
const participant = location.pathname.match(/^\/p\/([^/]+)$/);
if (participant) {
  Study.init(decodeURIComponent(participant[1]));
  Play.socketQuery = `?participant=${encodeURIComponent(Study.code)}`;
  show();
} else {
  $("operator").value = store.operator();
  operatorName();
  api("/api/v1/me").then((m) => { me = m; applyLogin(); }, () => {}).finally(show);
}
