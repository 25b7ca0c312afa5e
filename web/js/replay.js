// A watched trial's replay, mixed into Play: the steps arrive at once, the
// page keeps them all and shows them one at a time, forward, back, or from
// any step on the scrub bar.

import { $ } from "./util.js";

export const Replay = {
  pump() {
    const r = this.replay;
    this.showReplay();
    if (r.shown >= r.steps.length) {
      if (r.end && !this.ended) this.finish(r.end);
      return;
    }
    if (r.timer || r.paused) return;
    r.timer = setTimeout(() => { r.timer = null; this.advance(); this.pump(); }, Number($("rp-speed").value));
  },
  advance() {
    const r = this.replay;
    if (r.shown >= r.steps.length) return;
    const m = r.steps[r.shown++];
    this.frame = m.frame;
    this.startMotion(m);
    this.render(null);
    this.record(m);
    this.showReplay();
  },
  // Shows the world after `n` steps: the log, the tally and the last step's
  // panel as they stood then.
  seek(n) {
    const r = this.replay;
    if (!r.start) return;
    r.shown = Math.max(0, Math.min(n, r.steps.length));
    this.stopMotion();
    this.ended = false;
    $("summary").hidden = true;
    this.tally = { ticks: 0, moves: 0, score: 0 };
    this.clearStep();
    $("log").innerHTML = "";
    const shown = r.steps.slice(0, r.shown);
    for (const m of shown) { this.count(m); this.logStep(m); }
    if (shown.length) this.showStep(shown[shown.length - 1]);
    this.showTally();
    this.frame = shown.length ? shown[shown.length - 1].frame : r.start;
    this.pose = this.frame.pose;
    this.render(null);
    this.showReplay();
  },
  pause() {
    const r = this.replay;
    r.paused = true;
    clearTimeout(r.timer);
    r.timer = null;
    $("rp-play").textContent = "Play";
  },
  showReplay() {
    const r = this.replay, total = r.steps.length;
    $("rp-pos").textContent = `step ${r.shown} / ${total}${r.end ? "" : " so far"}`;
    const bar = $("rp-scrub");
    bar.max = total;
    bar.value = r.shown;
  }
};
