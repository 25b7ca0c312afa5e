// The research page: recorded trials, training jobs and their live curves.

import { $, fillTable, fmt, shortId, toast } from "./util.js";
import { api } from "./api.js";
import { drawCurve } from "./grid.js";
import { button, watchButton } from "./lobby.js";

export const Research = {
  source: null,
  // Whether this page may promote and roll back models (an admin, or a
  // gateway without logins).
  admin: true,
  async refresh() {
    this.trials();
    this.models();
    try {
      const { jobs } = await api("/api/v1/jobs");
      fillTable("job-table", jobs, (tr, j) => {
        tr.insertCell().innerHTML = `<span class="mono">${shortId(j.id)}</span>`;
        tr.insertCell().textContent = j.stage;
        tr.insertCell().textContent = j.state + (j.error ? `: ${j.error}` : "");
        tr.insertCell().textContent = j.model_version || "—";
        // The job's own evaluation (what its gate compared).
        const res = tr.insertCell(); res.className = "result";
        res.appendChild(metricList(j.metrics));
        const act = tr.insertCell();
        act.appendChild(button("Curves", () => this.follow(j.id), "secondary"));
        if (j.state === "running" || j.state === "queued") act.appendChild(button("Cancel", () => api(`/api/v1/jobs/${j.id}/cancel`, {}).then(() => this.refresh(), (e) => toast(e.message))));
      });
      if (!this.source && jobs.length) this.follow(jobs[0].id);
    } catch (e) { toast("jobs: " + e.message); }
  },
  async models() {
    try {
      const { models } = await api("/api/v1/models");
      fillTable("model-table", models, (tr, m) => {
        // The latest gate that scored it: a promotion's, else its job's.
        const scored = m.history.filter((e) => e.kind === "promoted" || e.kind === "refused").pop();
        const gate = m.evaluation;
        const last = m.history[m.history.length - 1];
        const cells = [`${m.name}:${m.version}`, m.kind, m.live ? "live" : "candidate",
          scored && scored.verdict ? scored.verdict : gate ? `${gate.metric}: ${gate.verdict}` : "—",
          gate ? fmt(gate.candidate, 3) : "—",
          gate && gate.live_version ? `${fmt(gate.live, 3)} (v${gate.live_version})` : "—",
          last ? `${last.kind.replace("_", " ")} by ${last.by || "—"}` : "—"];
        cells.forEach((c, i) => { const td = tr.insertCell(); td.textContent = c; if (i === 4 || i === 5) td.className = "num"; });
        tr.cells[3].className = "verdict";
        tr.cells[6].className = "history";
        const metrics = tr.insertCell(); metrics.className = "metrics";
        metrics.appendChild(metricList(m.metrics));
        tr.dataset.version = `${m.name}:${m.version}`;
        if (m.live) tr.classList.add("live");
        const act = tr.insertCell();
        if (!this.admin) return;
        const done = () => this.models();
        // A refusal is in the version's history too: show it there.
        const failed = (e) => { toast(e.message); this.models(); };
        const promote = (force) => api(`/api/v1/models/${m.name}/promote`, { version: m.version, force }).then(done, failed);
        if (!m.live) {
          // Promote passes the gate a job's candidate passes; Force skips it
          // (recorded with who did it).
          act.appendChild(button("Promote", () => promote(false)));
          act.appendChild(button("Force", () => promote(true), "secondary"));
        }
        // Only where a version was live before this one: else the registry refuses.
        else if (m.rollback_to) act.appendChild(button(`Roll back to v${m.rollback_to}`, () => api(`/api/v1/models/${m.name}/rollback`, {}).then(done, failed), "secondary"));
      });
    } catch (e) { toast("models: " + e.message); }
  },
  rows: [],
  async trials() {
    try {
      const { trials } = await api("/api/v1/trials");
      this.rows = trials.slice(0, 300).map(row);
      this.show();
    } catch (e) { toast("trials: " + e.message); }
  },
  // The rows the filter lets through: every word must be in a row; a
  // mode's name matches the mode column only (the agent of a simulated trial
  // is a "shared:N" policy, and "shared" means shared trials).
  shown() {
    const words = $("rt-filter").value.toLowerCase().split(/\s+/).filter(Boolean);
    const mode = COLUMNS.indexOf("mode");
    return this.rows.filter((r) => words.every((w) => MODES.has(w) ? r.cells[mode] === w
      : r.cells.join(" ").toLowerCase().includes(w)));
  },
  show() {
    fillTable("research-trials", this.shown(), (tr, r) => {
      tr.dataset.trialId = r.id;
      r.cells.slice(0, SHOWN).forEach((c, i) => { const td = tr.insertCell(); td.textContent = c; if (NUMERIC.has(COLUMNS[i])) td.className = "num"; });
      tr.insertCell().appendChild(watchButton(r.id));
    });
  },
  // The trials shown, as CSV (the full id, the creation time in ISO 8601).
  exportCsv() {
    const quote = (v) => /[",\n]/.test(String(v)) ? `"${String(v).replace(/"/g, '""')}"` : String(v);
    const lines = [COLUMNS.map(quote).join(",")].concat(this.shown().map((r) => r.raw.map(quote).join(",")));
    const a = $("rt-download");
    a.href = "data:text/csv;charset=utf-8," + encodeURIComponent(lines.join("\n") + "\n");
    a.click();
  },
  follow(id) {
    if (this.source) this.source.close();
    const reward = [], spr = [], greedy = [];
    $("curve-job").textContent = shortId(id);
    drawCurve($("curve-reward"), reward, "#1d6fa5");
    drawCurve($("curve-spr"), spr, "#2f7d32");
    drawCurve($("curve-greedy"), greedy, "#8a4baf");
    $("curve-greedy-figure").hidden = true;
    const src = new EventSource(`/api/v1/jobs/${id}/progress`);
    this.source = src;
    src.addEventListener("progress", (e) => {
      const p = JSON.parse(e.data);
      if (p.step === 0 && p.total_steps === 0) return; // the closing state message
      reward.push([p.step, p.mean_reward]);
      spr.push([p.step, p.spr]);
      drawCurve($("curve-reward"), reward, "#1d6fa5");
      drawCurve($("curve-spr"), spr, "#2f7d32");
      // A Stage III job with checkpoints: the policy as it plays.
      if (p.checkpoint_r1 != null) {
        greedy.push([p.step, p.checkpoint_r1]);
        $("curve-greedy-figure").hidden = false;
        drawCurve($("curve-greedy"), greedy, "#8a4baf");
      }
    });
    src.addEventListener("end", () => { src.close(); this.refresh(); });
    src.onerror = () => src.close();
  },
};

// A figure per line ("name value"), for a model's or a job's metrics.
function metricList(metrics) {
  const list = document.createElement("ul");
  list.className = "metric-list";
  const entries = Object.entries(metrics || {}).sort(([a], [b]) => a.localeCompare(b));
  for (const [k, v] of entries) {
    const li = list.appendChild(document.createElement("li"));
    li.appendChild(document.createElement("span")).textContent = k;
    li.append(" ");
    const n = li.appendChild(document.createElement("b"));
    n.className = "mono";
    n.textContent = fmt(v, 3);
  }
  if (!entries.length) list.appendChild(document.createElement("li")).textContent = "—";
  return list;
}

const MODES = new Set(["manual", "shared", "simulated", "autonomous"]);
// The trials table's columns, and one trial's row: what it shows, and the
// values the export writes: the figures, then the conditions the trial ran
// under (so conditions can be told apart in an analysis). A simulated
// trial's human is its preset; the operator who started it is not who
// played. A manual trial has no follow rate: no agent acts in it.
const COLUMNS = ["trial", "created", "mode", "human", "agent", "outcome", "steps", "ha_interactions",
  "aa_followed", "follow_rate", "score", "return", "success",
  "seed", "c1", "c2", "override", "override_probability", "timing", "tick_ms", "human_timeout_ms",
  "time_scale", "study", "block"];
const SHOWN = COLUMNS.indexOf("success") + 1;
const NUMERIC = new Set(["steps", "ha_interactions", "aa_followed", "follow_rate", "score", "return"]);
function row(t) {
  const m = t.metrics, a = t.assist, human = t.mode === "simulated" ? t.human : (t.operator || t.human || "—");
  const created = t.created_ms ? new Date(t.created_ms) : null;
  const ended = t.state === "ended";
  const follow = m.follow_rate === null ? "—" : (100 * m.follow_rate).toFixed(1);
  const success = ended ? (m.success ? "yes" : "no") : "—";
  const withOperator = t.mode === "manual" || t.mode === "shared";
  const timing = !withOperator ? "" : t.tick_ms > 0 ? "realtime" : "lockstep";
  const withAgent = t.mode !== "manual";
  const conditions = [t.seed, withAgent ? a.c1 : "", withAgent ? a.c2 : "", withAgent ? a.override_enabled : "",
    withAgent && a.override_enabled ? (a.override_probability || 0.8) : "", timing, t.tick_ms || "",
    withOperator ? t.human_timeout_ms : "", t.time_scale || "", t.study, t.block];
  return {
    id: t.id,
    cells: [shortId(t.id), created ? created.toLocaleString() : "—", t.mode, human, t.agent || "—", t.outcome || t.state,
      m.steps, m.ha_interactions, m.aa_followed, follow, m.score, fmt(m.return), success].concat(conditions),
    raw: [t.id, created ? created.toISOString() : "", t.mode, human, t.agent, t.outcome || t.state,
      m.steps, m.ha_interactions, m.aa_followed, m.follow_rate ?? "", m.score, m.return, ended ? m.success : ""].concat(conditions),
  };
}

$("rt-filter").addEventListener("input", () => Research.show());
$("rt-export").addEventListener("click", () => Research.exportCsv());
$("jobs-refresh").addEventListener("click", () => Research.refresh());
// Each stage's settings box starts from settings that stage takes; what was
// typed for a stage comes back when that stage is picked again.
const JOB_SETTINGS = { pretrain: '{"steps": 20000}', cvae: '{"epochs": 20}', shared: '{"steps": 20000}', eval: '{"tests": 10}' };
const typed = {};
let stage = $("job-stage").value;
$("job-config").value = JOB_SETTINGS[stage];
$("job-stage").addEventListener("change", () => {
  typed[stage] = $("job-config").value;
  stage = $("job-stage").value;
  $("job-config").value = typed[stage] ?? JOB_SETTINGS[stage];
});
$("job-form").addEventListener("submit", async (e) => {
  e.preventDefault();
  let config;
  try { config = JSON.parse($("job-config").value || "{}"); } catch { toast("settings are not JSON"); return; }
  try {
    const job = await api("/api/v1/jobs", { stage: $("job-stage").value, config });
    await Research.refresh();
    Research.follow(job.id);
  } catch (err) { toast(err.message); }
});
