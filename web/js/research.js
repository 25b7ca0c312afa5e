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
        const result = Object.entries(j.metrics || {}).sort().map(([k, v]) => `${k} ${fmt(v, 3)}`).join(", ");
        const res = tr.insertCell(); res.textContent = result || "—"; res.className = "result";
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
        const gate = m.evaluation;
        const metrics = Object.entries(m.metrics).map(([k, v]) => `${k} ${fmt(v, 3)}`).join(", ");
        const cells = [`${m.name}:${m.version}`, m.kind, m.live ? "live" : "candidate",
          gate ? `${gate.metric}: ${gate.verdict}` : "—",
          gate ? fmt(gate.candidate, 3) : "—",
          gate && gate.live_version ? `${fmt(gate.live, 3)} (v${gate.live_version})` : "—", metrics || "—"];
        cells.forEach((c, i) => { const td = tr.insertCell(); td.textContent = c; if (i === 4 || i === 5) td.className = "num"; });
        tr.dataset.version = `${m.name}:${m.version}`;
        if (m.live) tr.classList.add("live");
        const act = tr.insertCell();
        if (!this.admin) return;
        const done = () => this.models();
        const failed = (e) => toast(e.message);
        if (!m.live) act.appendChild(button("Promote", () => api(`/api/v1/models/${m.name}/promote`, { version: m.version }).then(done, failed)));
        else act.appendChild(button("Roll back", () => api(`/api/v1/models/${m.name}/rollback`, {}).then(done, failed), "secondary"));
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
  // The rows the filter lets through: every word must be in a row.
  shown() {
    const words = $("rt-filter").value.toLowerCase().split(/\s+/).filter(Boolean);
    return this.rows.filter((r) => words.every((w) => r.cells.join(" ").toLowerCase().includes(w)));
  },
  show() {
    fillTable("research-trials", this.shown(), (tr, r) => {
      tr.dataset.trialId = r.id;
      r.cells.forEach((c, i) => { const td = tr.insertCell(); td.textContent = c; if (NUMERIC.has(COLUMNS[i])) td.className = "num"; });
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
    const reward = [], spr = [];
    $("curve-job").textContent = shortId(id);
    drawCurve($("curve-reward"), reward, "#1d6fa5");
    drawCurve($("curve-spr"), spr, "#2f7d32");
    const src = new EventSource(`/api/v1/jobs/${id}/progress`);
    this.source = src;
    src.addEventListener("progress", (e) => {
      const p = JSON.parse(e.data);
      if (p.step === 0 && p.total_steps === 0) return; // the closing state message
      reward.push([p.step, p.mean_reward]);
      spr.push([p.step, p.spr]);
      drawCurve($("curve-reward"), reward, "#1d6fa5");
      drawCurve($("curve-spr"), spr, "#2f7d32");
    });
    src.addEventListener("end", () => { src.close(); this.refresh(); });
    src.onerror = () => src.close();
  },
};

// The trials table's columns, and one trial's row: what it shows, and the
// values the export writes. A simulated trial's human is its preset; the
// operator who started it is not who played.
const COLUMNS = ["trial", "created", "mode", "human", "agent", "outcome", "steps", "ha_interactions",
  "aa_followed", "follow_rate", "score", "return", "success"];
const NUMERIC = new Set(["steps", "ha_interactions", "aa_followed", "follow_rate", "score", "return"]);
function row(t) {
  const m = t.metrics, human = t.mode === "simulated" ? t.human : (t.operator || t.human || "—");
  const created = t.created_ms ? new Date(t.created_ms) : null;
  const ended = t.state === "ended";
  const follow = m.ha_interactions ? (100 * m.follow_rate).toFixed(1) : "—";
  const success = ended ? (m.success ? "yes" : "no") : "—";
  return {
    id: t.id,
    cells: [shortId(t.id), created ? created.toLocaleString() : "—", t.mode, human, t.agent || "—", t.outcome || t.state,
      m.steps, m.ha_interactions, m.aa_followed, follow, m.score, fmt(m.return), success],
    raw: [t.id, created ? created.toISOString() : "", t.mode, human, t.agent, t.outcome || t.state,
      m.steps, m.ha_interactions, m.aa_followed, m.follow_rate, m.score, m.return, ended ? m.success : ""],
  };
}

$("rt-filter").addEventListener("input", () => Research.show());
$("rt-export").addEventListener("click", () => Research.exportCsv());
$("jobs-refresh").addEventListener("click", () => Research.refresh());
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
