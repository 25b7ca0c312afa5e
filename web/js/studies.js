// The research page's studies: create one from its JSON definition, make
// participant links, follow where each participant is, download the export,
// delete one.

import { $, fillTable, toast } from "./util.js";
import { api } from "./api.js";
import { button, watchButton } from "./lobby.js";

// How often the live view reads where the participants are.
const LIVE_MS = 2000;

// Minutes and seconds.
const clock = (ms) => `${Math.floor(ms / 60000)}:${String(Math.floor(ms / 1000) % 60).padStart(2, "0")}`;

// What the definition box starts with: every field a study may have.
const EXAMPLE = {
  name: "trust-1",
  consent: "You will steer a timber harvester's crane on a screen, alone and with an assistant. It takes about 15 minutes. Your answers and moves are recorded under a code, not your name. You may stop at any time.",
  instructions: "Cut the green trees and bring them to the blue storage cell, in as few moves as you can.",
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
    { id: "prefer", kind: "choice", text: "Which part did you prefer?", options: ["alone", "together"] },
    { id: "attention", kind: "choice", text: "To show that you read this, pick “blue”.", options: ["red", "green", "blue"], expect: "blue" },
    { id: "steered", kind: "choices", text: "What did you steer with?", options: ["arrow keys", "W A S D", "the on-screen pad"] },
    { id: "comments", kind: "text", text: "Anything else you would like to tell us? (optional)" },
  ],
  participant_panels: [],
  counterbalance: true,
  balanced: false,
  completion_code: "C0MPLETE",
  redirect_url: "",
};

export const Studies = {
  selected: null,
  definition: null,
  // The live view: its timer, and each participant as last read (to say
  // what changed).
  live: null,
  last: new Map(),
  async refresh() {
    if (!$("study-def").value) $("study-def").value = JSON.stringify(EXAMPLE, null, 2);
    try {
      const { studies } = await api("/api/v1/studies");
      fillTable("study-table", studies, (tr, s) => {
        tr.dataset.study = s.definition.name;
        // The name and its button first: in reach however narrow the window.
        const name = tr.insertCell();
        name.textContent = s.definition.name;
        name.appendChild(button("Participants", () => this.select(s.definition.name, s.definition), "secondary"));
        tr.insertCell().textContent = new Date(s.created_ms).toLocaleString();
        for (const n of [s.definition.blocks.length, s.participants, s.finished]) {
          const c = tr.insertCell(); c.className = "num"; c.textContent = n;
        }
      });
      if (this.selected) this.participants();
    } catch (e) { toast("studies: " + e.message); }
  },
  select(name, definition) {
    if (this.selected !== name) { this.last = new Map(); $("study-live-log").innerHTML = ""; }
    this.selected = name;
    this.definition = definition;
    $("study-detail").hidden = false;
    $("study-name").textContent = name;
    const base = `/api/v1/studies/${encodeURIComponent(name)}/export`;
    $("study-export").href = `${base}?format=csv`;
    $("study-export-jsonl").href = `${base}?format=jsonl`;
    this.participants();
    clearInterval(this.live);
    // Live while the research page shows the study; gone with the page.
    this.live = setInterval(() => {
      if ($("view-research").hidden || !this.selected) { clearInterval(this.live); this.live = null; return; }
      this.participants();
    }, LIVE_MS);
  },
  // A block's name from its index (none: the practice, or the final
  // questionnaire).
  blockName(p) {
    const d = this.definition;
    if (p.block === null || p.block === undefined) return p.stage === "practice" ? (d && d.practice ? d.practice.name : "practice") : "—";
    return d && d.blocks[p.block] ? d.blocks[p.block].name : String(p.block);
  },
  // What changed since the last read, as lines of the live log.
  changes(participants) {
    const now = new Date().toLocaleTimeString();
    for (const p of participants) {
      const was = this.last.get(p.code);
      this.last.set(p.code, p);
      if (!was) continue;
      const who = p.alias;
      const say = (text, cls) => {
        const li = document.createElement("li");
        li.textContent = `${now} ${who} ${text}`;
        if (cls) li.className = cls;
        $("study-live-log").prepend(li);
      };
      const inBlock = ["block", "questionnaire"].includes(p.stage) && p.block !== null && p.block !== undefined;
      if (was.stage !== p.stage || was.block !== p.block) say(`is at ${p.stage}${inBlock ? " " + this.blockName(p) : ""}`);
      else if (was.episode !== p.episode) say(`is at episode ${p.episode + 1}`);
      // Left: seen in their trial, or not seen since it started.
      if (was.connected !== false && p.connected === false) say("left their trial (disconnected)", "bad");
      if (was.connected === false && p.connected === true) say("came back to their trial (resumed)");
    }
  },
  async participants() {
    try {
      const { participants } = await api(`/api/v1/studies/${encodeURIComponent(this.selected)}/participants`);
      this.changes(participants);
      // The study's counts follow too.
      const study = document.querySelector(`#study-table tr[data-study="${CSS.escape(this.selected)}"]`);
      if (study) {
        study.cells[3].textContent = participants.length;
        study.cells[4].textContent = participants.filter((p) => p.stage === "finished").length;
      }
      $("study-live-at").textContent = `read at ${new Date().toLocaleTimeString()}`;
      fillTable("participant-table", participants, (tr, p) => {
        tr.dataset.code = p.code;
        tr.insertCell().innerHTML = `<span class="mono">${p.code}</span>`;
        tr.insertCell().innerHTML = `<span class="mono">${p.alias}</span>`;
        const link = document.createElement("a");
        link.href = location.origin + p.link;
        link.textContent = location.origin + p.link;
        link.className = "mono participant-link";
        tr.insertCell().appendChild(link);
        tr.insertCell().textContent = p.stage;
        tr.insertCell().textContent = this.blockName(p);
        for (const n of [p.episode + 1, p.trials]) {
          const c = tr.insertCell(); c.className = "num"; c.textContent = n;
        }
        const time = tr.insertCell(); time.className = "num";
        time.textContent = p.consented_ms ? clock((p.finished_ms || p.withdrawn_ms || Date.now()) - p.consented_ms) : "—";
        const now = tr.insertCell();
        if (p.trial_id) {
          now.className = p.connected === false ? "away" : p.connected ? "playing" : "";
          now.append(p.connected === false ? "away " : p.connected ? "playing " : "");
          now.appendChild(watchButton(p.trial_id));
        } else now.textContent = "—";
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
      this.select(s.definition.name, s.definition);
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
  // A preview participant's page, in a new tab.
  async preview() {
    try {
      const p = await api(`/api/v1/studies/${encodeURIComponent(this.selected)}/preview`, {});
      window.open(location.origin + p.link, "_blank");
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
$("study-preview").addEventListener("click", () => Studies.preview());
$("study-delete").addEventListener("click", () => Studies.remove());
