// The research page: recorded trials, training jobs and their live curves.

import { $, fillTable, fmt, shortId, toast } from "./util.js";
import { api } from "./api.js";
import { drawCurve } from "./grid.js";
import { button, watchButton } from "./lobby.js";

export const Research = {
  source: null,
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
        if (m.live) tr.classList.add("live");
      });
    } catch (e) { toast("models: " + e.message); }
  },
  async trials() {
    try {
      const { trials } = await api("/api/v1/trials");
      fillTable("research-trials", trials.slice(0, 300), (tr, t) => {
        const cells = [shortId(t.id), t.mode, t.operator || t.human || "—", t.agent || "—", t.outcome || t.state,
          t.metrics.steps, t.metrics.ha_interactions, t.metrics.aa_followed, fmt(t.metrics.return)];
        cells.forEach((c, i) => { const td = tr.insertCell(); td.textContent = c; if (i >= 5) td.className = "num"; });
        tr.insertCell().appendChild(watchButton(t.id));
      });
    } catch (e) { toast("trials: " + e.message); }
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
