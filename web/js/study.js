// A study's participant page (/p/CODE): consent and instructions, the
// practice with its hints, the blocks' episodes (played or watched in the
// play view), the questionnaire after each block, and the finish page with
// the completion code or the redirect. The gateway says where the
// participant is each time (GET /api/v1/participants/CODE), so a closed tab
// opened again resumes there.

import { $, fillTable, store, toast } from "./util.js";
import { api } from "./api.js";
import { button } from "./lobby.js";
import { Play } from "./play.js";
import { route } from "./router.js";

// URL parameters recruitment platforms put the participant's id in
// (Prolific, MTurk, SONA, a lab's own): kept by the platform as a salted hash.
const RECRUITMENT_PARAMS = ["PROLIFIC_PID", "workerId", "participant_id", "pid"];

const SECTIONS = ["sy-consent", "sy-block", "sy-questions", "sy-finish", "sy-withdrawn"];
// The longest free-text answer (the orchestrator's limit).
const MAX_TEXT = 2000;

export const Study = {
  code: null,
  view: null,

  // The page is a participant's: no lobby, no research page, and the play
  // view without a researcher's panels (style.css: body.participant).
  init(code) {
    this.code = code;
    document.body.classList.add("participant");
    for (const id of ["nav-lobby", "nav-research"]) $(id).hidden = true;
    document.querySelector(".brand").setAttribute("href", "#/study");
    $("sum-next").hidden = false;
    $("sum-again").hidden = true;
    $("sum-lobby").hidden = true;
  },
  base() { return `/api/v1/participants/${encodeURIComponent(this.code)}`; },

  async refresh() {
    try {
      this.show(await api(this.base()));
    } catch (e) {
      $("sy-title").textContent = "This link does not work";
      $("sy-progress").textContent = e.message;
      for (const id of SECTIONS) $(id).hidden = true;
    }
  },

  // The practice's play screen shows the hints (not a watched replay).
  async showHints(watching) {
    $("panel-hints").hidden = true;
    if (watching) return;
    if (!this.view) { try { this.view = await api(this.base()); } catch { return; } this.showPanels(this.view); }
    const b = this.view.block;
    $("panel-hints").hidden = !(b && b.practice && this.view.stage === "practice");
  },

  // The researcher's panels this study shows its participants.
  showPanels(v) {
    for (const e of document.querySelectorAll("[data-view]")) e.classList.toggle("shown", v.panels.includes(e.dataset.view));
  },

  show(v) {
    this.view = v;
    window.tandemStudy = v;
    this.showPanels(v);
    $("sy-preview").hidden = !v.preview;
    const b = v.block;
    // The heading says where the participant is; a questionnaire is about
    // the part just played (blocks_done already counts it).
    const part = (n) => `Part ${n} of ${v.blocks_total}`;
    $("sy-title").textContent = {
      consent: "Welcome", practice: "Practice", block: part(Math.min(v.blocks_done + 1, v.blocks_total)),
      questionnaire: b ? `Questions about part ${v.blocks_done} of ${v.blocks_total}` : "Last questions",
      finished: "Finished", withdrawn: "Withdrawn",
    }[v.stage] || "Study";
    $("sy-progress").textContent = ["consent", "finished", "withdrawn"].includes(v.stage) ? ""
      : `${v.blocks_done} of ${v.blocks_total} parts done`;
    for (const id of SECTIONS) $(id).hidden = true;
    // Withdrawing is offered from the consent on, until the end.
    $("sy-withdraw-box").hidden = ["consent", "finished", "withdrawn"].includes(v.stage);
    $("sy-withdraw-ask").hidden = true;
    $("sy-withdraw").hidden = false;
    if (v.stage === "withdrawn") {
      $("sy-withdrawn").hidden = false;
    } else if (v.stage === "consent") {
      $("sy-consent").hidden = false;
      $("sy-consent-text").textContent = v.consent || "Take part in this study?";
      $("sy-agree").checked = false;
      $("sy-consent-go").disabled = true;
    } else if (v.stage === "practice" || v.stage === "block") {
      $("sy-block").hidden = false;
      $("sy-instructions").textContent = v.instructions;
      $("sy-hints").hidden = !b.practice;
      const what = b.mode === "watch" ? "Watch the machine work on its own"
        : b.mode === "manual" ? "Drive the machine yourself" : "Drive the machine together with the agent";
      const pace = b.tick_ms > 0 ? ` It moves in real time, a step every ${(b.tick_ms / 1000).toFixed(1)} s: hold an arrow to keep moving.` : "";
      $("sy-block-text").textContent = `${b.practice ? "Practice" : b.name}: ${what}. Episode ${v.episode + 1} of ${b.episodes}.${pace}`;
      $("sy-start").textContent = v.trial_id ? "Resume" : (b.mode === "watch" ? "Watch" : "Start");
      $("sy-start").focus();
    } else if (v.stage === "questionnaire") {
      $("sy-questions").hidden = false;
      // No block: the final questionnaire, after the last one.
      $("sy-q-title").textContent = b ? `About "${b.name}"` : "Last questions";
      this.items(v.questionnaire);
    } else if (v.stage === "finished") {
      $("sy-finish").hidden = false;
      $("sy-code-line").hidden = !v.completion_code;
      $("sy-code").textContent = v.completion_code || "";
      $("sy-code-copy").textContent = "Copy";
      $("sy-redirect").hidden = !v.redirect_url;
      if (v.redirect_url) {
        $("sy-redirect-link").href = v.redirect_url;
        setTimeout(() => { if (this.view === v) location.assign(v.redirect_url); }, 3000);
      }
    }
    this.past(v.stage === "finished" || v.stage === "questionnaire");
  },

  // One field per item: a scale's radio group from min to max with its two
  // ends' labels, a text box, one radio per option, or one box per option.
  items(items) {
    const box = $("sy-items");
    box.innerHTML = "";
    for (const it of items) {
      const field = document.createElement("fieldset");
      field.className = "item";
      field.dataset.kind = it.kind || "scale";
      const legend = document.createElement("legend");
      legend.textContent = it.text;
      field.appendChild(legend);
      if (it.kind === "text") {
        const text = document.createElement("textarea");
        text.name = `q-${it.id}`;
        text.rows = 3;
        text.maxLength = MAX_TEXT;
        field.appendChild(text);
        box.appendChild(field);
        continue;
      }
      if (it.kind === "choice" || it.kind === "choices") {
        const list = document.createElement("div");
        list.className = "options";
        for (const option of it.options) {
          const l = document.createElement("label");
          const input = document.createElement("input");
          input.type = it.kind === "choice" ? "radio" : "checkbox";
          input.name = `q-${it.id}`;
          input.value = option;
          if (it.kind === "choice") input.required = true;
          l.append(input, option);
          list.appendChild(l);
        }
        field.appendChild(list);
        box.appendChild(field);
        continue;
      }
      const scale = document.createElement("div");
      scale.className = "scale";
      const end = (text) => { const s = document.createElement("span"); s.className = "end"; s.textContent = text; return s; };
      if (it.min_label) scale.appendChild(end(it.min_label));
      for (let n = it.min; n <= it.max; n++) {
        const l = document.createElement("label");
        l.innerHTML = `<input type="radio" name="q-${it.id}" value="${n}" required><span>${n}</span>`;
        scale.appendChild(l);
      }
      if (it.max_label) scale.appendChild(end(it.max_label));
      field.appendChild(scale);
      box.appendChild(field);
    }
  },

  // The participant's own past trials, to replay.
  async past(shown) {
    $("sy-past").hidden = !shown;
    if (!shown) return;
    try {
      const { trials } = await api(`${this.base()}/trials`);
      fillTable("sy-trials", trials.filter((t) => t.state === "ended"), (tr, t) => {
        for (const text of [t.block, t.outcome || "—"]) tr.insertCell().textContent = text;
        for (const n of [t.metrics.steps, t.metrics.score]) { const c = tr.insertCell(); c.className = "num"; c.textContent = n; }
        tr.insertCell().appendChild(button("Replay", () => { location.hash = `#/watch/${t.id}`; }, "secondary"));
      });
    } catch (e) { toast("your trials: " + e.message); }
  },

  async consent() {
    const params = new URLSearchParams(location.search);
    const key = RECRUITMENT_PARAMS.find((k) => params.get(k));
    const body = key ? { recruitment_id: params.get(key) } : {};
    try {
      const v = await api(`${this.base()}/consent`, body);
      // The id has done its work: out of the address bar (and the history).
      if (key) history.replaceState(null, "", location.pathname + location.hash);
      this.show(v);
    } catch (e) { toast(e.message); }
  },

  async start() {
    try {
      const e = await api(`${this.base()}/episode`, {});
      const id = e.trial.id;
      if (e.token) store.setToken(id, e.token);
      // A real-time episode not yet begun counts 3-2-1 before it joins.
      if (e.token && e.timing.mode === "realtime" && e.trial.steps === 0) Play.countdownFor = id;
      location.hash = `#/${e.token ? "play" : "watch"}/${id}`;
    } catch (err) { toast(err.message); this.refresh(); }
  },

  // Withdraws, from the study page or mid-episode from the play screen
  // (the page leaves the trial first: it ends with the withdrawal, and
  // leaving it is not to ask about).
  async withdraw() {
    try {
      const v = await api(`${this.base()}/withdraw`, {});
      $("pl-withdraw-ask").hidden = true;
      $("pl-withdraw").hidden = false;
      if (route().name === "play") { Play.close(); location.hash = "#/study"; }
      this.show(v);
    } catch (e) { toast(e.message); }
  },

  async answer() {
    const answers = {};
    for (const it of this.view.questionnaire) {
      const name = `q-${it.id}`;
      if (it.kind === "text") { answers[it.id] = document.querySelector(`textarea[name="${name}"]`).value; continue; }
      if (it.kind === "choices") { answers[it.id] = [...document.querySelectorAll(`input[name="${name}"]:checked`)].map((i) => i.value); continue; }
      const picked = document.querySelector(`input[name="${name}"]:checked`);
      if (!picked) { toast("please answer every question"); return; }
      answers[it.id] = it.kind === "choice" ? picked.value : Number(picked.value);
    }
    try {
      this.show(await api(`${this.base()}/answers`, { answers }));
    } catch (e) { toast(e.message); }
  },
};

$("sy-agree").addEventListener("change", () => { $("sy-consent-go").disabled = !$("sy-agree").checked; });
$("sy-consent-go").addEventListener("click", () => Study.consent());
// Withdrawing asks first, in the page; what they did until now stays.
$("sy-withdraw").addEventListener("click", () => { $("sy-withdraw").hidden = true; $("sy-withdraw-ask").hidden = false; $("sy-withdraw-no").focus(); });
$("sy-withdraw-no").addEventListener("click", () => { $("sy-withdraw-ask").hidden = true; $("sy-withdraw").hidden = false; });
$("sy-withdraw-yes").addEventListener("click", () => Study.withdraw());
// The same on the play screen, mid-episode: the episode ends with it.
$("pl-withdraw").addEventListener("click", () => { $("pl-withdraw").hidden = true; $("pl-withdraw-ask").hidden = false; $("pl-withdraw-no").focus(); });
$("pl-withdraw-no").addEventListener("click", () => { $("pl-withdraw-ask").hidden = true; $("pl-withdraw").hidden = false; $("grid").focus(); });
$("pl-withdraw-yes").addEventListener("click", () => Study.withdraw());
$("sy-start").addEventListener("click", () => Study.start());
$("sy-questions").addEventListener("submit", (e) => { e.preventDefault(); Study.answer(); });
$("sum-next").addEventListener("click", () => { location.hash = "#/study"; });
// Copies the completion code: the clipboard where the browser allows it,
// else the page's own copy of the selected code; the button says which.
$("sy-code-copy").addEventListener("click", async () => {
  const code = $("sy-code").textContent, button = $("sy-code-copy");
  try {
    await navigator.clipboard.writeText(code);
    button.textContent = "Copied";
    return;
  } catch { /* no clipboard access: select it and copy */ }
  const range = document.createRange();
  range.selectNodeContents($("sy-code"));
  getSelection().removeAllRanges();
  getSelection().addRange(range);
  button.textContent = document.execCommand("copy") ? "Copied" : "Selected: press Ctrl+C";
});
