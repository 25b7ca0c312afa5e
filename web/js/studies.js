// The research page's studies: create one from its JSON definition, make
// participant links, follow where each participant is, download the export,
// delete one.

import { $, fillTable, toast } from "./util.js";
import { api } from "./api.js";
import { button } from "./lobby.js";

// What the definition box starts with: every field a study may have.
const EXAMPLE = {
  name: "trust-1",
  consent: "You will steer a timber harvester's crane on a screen, alone and with an assistant. It takes about 15 minutes. Your answers and moves are recorded under a code, not your name. You may stop at any time.",
  instructions: "Cut the green trees and bring them to the blue storage cells, in as few moves as you can.",
  practice: { name: "practice", mode: "shared", episodes: 1, seeds: [1] },
  blocks: [
    { name: "alone", mode: "manual", episodes: 2, seeds: [11, 12] },
    { name: "together", mode: "shared", episodes: 2, seeds: [21, 22], c1: 10, c2: 10,
      questionnaire: [{ id: "helped", text: "How much did the machine help?", min: 1, max: 7, min_label: "not at all", max_label: "very much" }] },
  ],
  questionnaire: [
    { id: "workload", text: "How demanding was this part?", min: 1, max: 7, min_label: "very low", max_label: "very high" },
    { id: "trust", text: "How much did you trust the machine?", min: 1, max: 7, min_label: "not at all", max_label: "completely" },
  ],
  final_questionnaire: [
    { id: "prefer", text: "Which part did you prefer: alone (1) or together (2)?", min: 1, max: 2, min_label: "alone", max_label: "together" },
  ],
  counterbalance: true,
  balanced: false,
  completion_code: "C0MPLETE",
  redirect_url: "",
};

export const Studies = {
  selected: null,
  async refresh() {
    if (!$("study-def").value) $("study-def").value = JSON.stringify(EXAMPLE, null, 2);
    try {
      const { studies } = await api("/api/v1/studies");
      fillTable("study-table", studies, (tr, s) => {
        tr.insertCell().textContent = s.definition.name;
        tr.insertCell().textContent = new Date(s.created_ms).toLocaleString();
        for (const n of [s.definition.blocks.length, s.participants, s.finished]) {
          const c = tr.insertCell(); c.className = "num"; c.textContent = n;
        }
        tr.insertCell().appendChild(button("Participants", () => this.select(s.definition.name), "secondary"));
      });
      if (this.selected) this.participants();
    } catch (e) { toast("studies: " + e.message); }
  },
  select(name) {
    this.selected = name;
    $("study-detail").hidden = false;
    $("study-name").textContent = name;
    const base = `/api/v1/studies/${encodeURIComponent(name)}/export`;
    $("study-export").href = `${base}?format=csv`;
    $("study-export-jsonl").href = `${base}?format=jsonl`;
    this.participants();
  },
  async participants() {
    try {
      const { participants } = await api(`/api/v1/studies/${encodeURIComponent(this.selected)}/participants`);
      fillTable("participant-table", participants, (tr, p) => {
        tr.insertCell().innerHTML = `<span class="mono">${p.code}</span>`;
        const link = document.createElement("a");
        link.href = location.origin + p.link;
        link.textContent = location.origin + p.link;
        link.className = "mono participant-link";
        tr.insertCell().appendChild(link);
        tr.insertCell().textContent = p.stage;
        for (const n of [p.block ?? "—", p.episode, p.trials]) {
          const c = tr.insertCell(); c.className = "num"; c.textContent = n;
        }
      });
    } catch (e) { toast("participants: " + e.message); }
  },
  async create() {
    let definition;
    try { definition = JSON.parse($("study-def").value); } catch (e) { toast("the definition is not JSON: " + e.message); return; }
    try {
      const s = await api("/api/v1/studies", definition);
      toast(`study ${s.definition.name} created`);
      await this.refresh();
      this.select(s.definition.name);
    } catch (e) { toast(e.message); }
  },
  async remove() {
    const name = this.selected;
    const trials = $("study-delete-trials").checked;
    const what = trials ? "its participants, their answers and every trial they played" : "its participants and their answers (their trials stay)";
    if (!confirm(`Delete study ${name}: ${what}? This cannot be undone.`)) return;
    try {
      const gone = await api(`/api/v1/studies/${encodeURIComponent(name)}/delete`, { trials });
      toast(`study ${name} deleted: ${gone.participants} participants, ${gone.trials} trials`);
      this.selected = null;
      $("study-detail").hidden = true;
      this.refresh();
    } catch (e) { toast(e.message); }
  },
  async links() {
    const count = Number($("study-count").value);
    try {
      await api(`/api/v1/studies/${encodeURIComponent(this.selected)}/participants`, { count });
      this.refresh();
    } catch (e) { toast(e.message); }
  },
};

$("studies-refresh").addEventListener("click", () => Studies.refresh());
$("study-create").addEventListener("click", () => Studies.create());
$("study-links").addEventListener("click", () => Studies.links());
$("study-delete").addEventListener("click", () => Studies.remove());
