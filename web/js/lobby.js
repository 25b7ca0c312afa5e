// The lobby: the trial table, starting and claiming trials, the operator's name.

import { $, fillTable, fmt, shortId, store, toast } from "./util.js";
import { api } from "./api.js";
import { Play } from "./play.js";

export const Lobby = {
  lastMode: null,
  async refresh() {
    try {
      const { trials } = await api("/api/v1/trials");
      fillTable("trial-table", trials.slice(0, 200), (tr, t) => {
        tr.dataset.trialId = t.id;
        tr.insertCell().innerHTML = `<span class="mono" title="${t.id}">${shortId(t.id)}</span>`;
        tr.insertCell().textContent = t.mode;
        tr.insertCell().textContent = t.operator || t.human || "—";
        const st = tr.insertCell(); st.textContent = t.outcome || t.state; st.className = "state-" + t.state;
        const steps = tr.insertCell(); steps.textContent = t.steps; steps.className = "num";
        const ret = tr.insertCell(); ret.textContent = fmt(t.metrics.return); ret.className = "num";
        const act = tr.insertCell();
        const mine = store.token(t.id);
        const open = (t.mode === "manual" || t.mode === "shared") && t.state !== "ended";
        if (open && mine) act.appendChild(button(t.joined ? "Rejoin" : "Play", () => { location.hash = `#/play/${t.id}`; }));
        else if (open && !t.claimed && !t.joined) act.appendChild(button("Claim", () => claim(t.id)));
        act.appendChild(watchButton(t.id));
      });
    } catch (e) { toast("trials: " + e.message); }
  },
};

// A button that opens trial `id` to watch.
export function watchButton(id) {
  return button("Watch", () => { location.hash = `#/watch/${id}`; }, "secondary");
}

export function button(text, onclick, cls) {
  const b = document.createElement("button");
  b.className = "small " + (cls || "");
  b.textContent = text;
  b.addEventListener("click", onclick);
  return b;
}

export function operatorName() {
  const name = $("operator").value.trim();
  if (name) store.setOperator(name);
  $("who").textContent = name ? `operator: ${name}` : "";
  return name;
}

function options(mode) {
  const body = { mode };
  const name = operatorName();
  if (name) body.operator = name;
  if (mode === "manual" || mode === "shared") {
    if ($("opt-timing").value === "realtime") {
      body.timing = { mode: "realtime", tick_ms: Number($("opt-tick").value) };
      if (Number($("opt-pace").value) > 0) body.time_scale = Number($("opt-pace").value);
    }
    else body.human_timeout_ms = Math.round(Number($("opt-timeout").value) * 1000);
  }
  if ($("opt-seed").value !== "") body.seed = Number($("opt-seed").value);
  if (mode !== "manual") {
    if ($("opt-agent").value.trim()) body.agent = $("opt-agent").value.trim();
    body.c1 = Number($("opt-c1").value);
    body.c2 = Number($("opt-c2").value);
    body.override_enabled = $("opt-override").value === "on";
  }
  if (mode === "simulated") body.human = $("opt-human").value;
  return body;
}

async function startTrial(mode) {
  Lobby.lastMode = mode;
  try {
    const body = options(mode);
    const started = await api("/api/v1/trials", body);
    if (started.token) {
      store.setToken(started.trial.id, started.token);
      if (body.timing && body.timing.mode === "realtime") Play.countdownFor = started.trial.id;
      location.hash = `#/play/${started.trial.id}`;
    } else {
      location.hash = `#/watch/${started.trial.id}`;
    }
  } catch (e) { toast(e.message); }
}

async function claim(id) {
  const operator = operatorName();
  if (!operator) { toast("enter an operator name first"); $("operator").focus(); return; }
  const body = { operator };
  if ($("opt-timing").value === "realtime") body.timing = { mode: "realtime", tick_ms: Number($("opt-tick").value) };
  try {
    const c = await api(`/api/v1/trials/${id}/claim`, body);
    store.setToken(id, c.token);
    location.hash = `#/play/${id}`;
  } catch (e) { toast(e.message); }
}

document.querySelectorAll("button.mode").forEach((b) => b.addEventListener("click", () => startTrial(b.dataset.mode)));
Play.again = startTrial;
$("refresh").addEventListener("click", () => Lobby.refresh());
$("operator").addEventListener("change", operatorName);

// The lobby's options outlive a reload: each field is kept as it changes.
const fields = [...document.querySelectorAll(".options input, .options select")];
const saved = store.options();
for (const f of fields) if (f.id in saved) f.value = saved[f.id];
const keep = () => store.setOptions(Object.fromEntries(fields.map((f) => [f.id, f.value])));
for (const f of fields) f.addEventListener("change", keep);
