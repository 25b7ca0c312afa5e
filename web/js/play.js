// Play and watch: one WebSocket per page (protocol v1, web/PROTOCOL.md),
// the operator's keys and pad, the step panel, the replay of watched trials.

import { $, actionName, dropToast, fmt, shortId, store, toast } from "./util.js";
import { Crane } from "./crane.js";
import { Grid, drawBars } from "./grid.js";
import { api } from "./api.js";
import { Replay } from "./replay.js";
import { route } from "./router.js";

const PROTOCOL = 1;
// The arrows, and W A S D beside them (either case: Caps Lock on).
const KEYS = { ArrowLeft: 0, ArrowRight: 1, ArrowUp: 2, ArrowDown: 3, " ": -1,
  a: 0, d: 1, w: 2, s: 3, A: 0, D: 1, W: 2, S: 3 };
// Seconds counted down before a real-time trial begins.
const COUNTDOWN = 3;
// A lockstep step without a human timeout waits for the operator for ever:
// after this long the page says so, and counts the wait.
const IDLE_NOTE_MS = 2000;

// Keypress-to-frame latencies (ms): from the key event to the end of drawing
// the frame of the step it caused, and where the time went (the key event
// to its handler, the handler to the step's message, drawing). The
// benchmark reads them.
window.tandemLatencies = [];
window.tandemBreakdown = [];
// The slew angle of every crane pose drawn during the last motion (tests
// read it: the arm passes through the poses between two key points).
window.tandemArmLog = [];

const socketUrl = () => `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/api/v1/ws${Play.socketQuery}`;

export const Play = {
  socket: null, trial: null, frame: null, role: null, timing: null,
  waiting: null, acted: null, ended: false, held: null, pressed: null, streamDone: false, seen: 0,
  replay: { steps: [], end: null, timer: null, paused: false, shown: 0, start: null },
  tally: { ticks: 0, moves: 0, score: 0 },
  countdown: null, deadline: null, retries: 0, id: null, watchOnly: false,
  crane: null, pose: null, motion: null, machineTime: 0, shownHint: null,
  // A participant's page opens its sockets with `?participant=CODE`; the
  // trial whose start counts down first (a real-time one just made).
  socketQuery: "", countdownFor: null, counting: null,
  // Starts another trial of the same mode ("Play again"); the lobby, which
  // starts trials, sets it.
  again: null,

  open(id, watchOnly) {
    this.close();
    Object.assign(this, { id, watchOnly, ended: false, streamDone: false, seen: 0, waiting: null, acted: null, held: null, pressed: null, retries: 0, machineTime: 0 });
    this.stopMotion();
    this.replay = { steps: [], end: null, timer: null, paused: false, shown: 0, start: null };
    this.tally = { ticks: 0, moves: 0, score: 0 };
    $("summary").hidden = true;
    $("log").innerHTML = "";
    $("panel-replay").hidden = !watchOnly;
    $("panel-keys").hidden = watchOnly;
    $("st-stop").hidden = true;
    $("st-take").hidden = true;
    $("stop-ask").hidden = true;
    this.note("");
    // What a toast said before this trial (a missing name, say) is over.
    dropToast();
    $("rp-play").textContent = "Pause";
    // Keys belong to the grid, not to the lobby button that led here.
    if (document.activeElement instanceof HTMLElement) document.activeElement.blur();
    this.clearStep();
    if (this.countdownFor === id) { this.countdownFor = null; this.countIn(); } else this.connect();
  },
  // 3, 2, 1 over the grid, then the page joins: a real-time trial's first
  // tick comes when its operator joins, not before they are ready.
  countIn() {
    let left = COUNTDOWN;
    const n = $("countdown-n");
    $("countdown").hidden = false;
    n.textContent = left;
    this.counting = setInterval(() => {
      if (--left > 0) { n.textContent = left; return; }
      clearInterval(this.counting);
      this.counting = null;
      $("countdown").hidden = true;
      this.connect();
    }, 1000);
  },
  close() {
    clearInterval(this.counting);
    this.counting = null;
    $("countdown").hidden = true;
    if (this.socket) { this.socket.onclose = null; this.socket.close(); this.socket = null; }
    this.setConn("closed", "");
    clearInterval(this.countdown);
    clearTimeout(this.replay.timer);
    this.id = null;
  },
  connect() {
    const ws = new WebSocket(socketUrl());
    this.socket = ws;
    this.setConn("connecting", "");
    this.role = null;
    ws.onopen = () => {
      const token = store.token(this.id);
      if (!this.watchOnly && token) this.send({ type: "join", trial: this.id, token });
      else this.send({ type: "watch", trial: this.id });
    };
    ws.onmessage = (e) => this.onMessage(JSON.parse(e.data), performance.now());
    ws.onclose = () => {
      this.socket = null;
      if (this.ended || this.streamDone || this.id === null) return;
      // Dropped: rejoin (the trial keeps the human slot's step for us
      // within its human timeout).
      this.setConn("reconnecting", "bad");
      const delay = Math.min(200 * 2 ** this.retries++, 3000);
      setTimeout(() => { if (this.id !== null && !this.socket) this.connect(); }, delay);
    };
  },
  send(msg) {
    if (this.socket && this.socket.readyState === WebSocket.OPEN) this.socket.send(JSON.stringify({ v: PROTOCOL, ...msg }));
  },
  setConn(text, cls) { const c = $("st-conn"); c.textContent = text; c.className = "pill conn " + cls; },
  // The line above the grid: what this page is doing that its controls
  // alone do not say (watching a trial another page took over, say).
  note(text) { const n = $("st-note"); n.textContent = text; n.hidden = !text; },

  onMessage(m, received) {
    switch (m.type) {
      case "welcome": return this.welcome(m);
      case "observation": return this.observation(m);
      case "step":
        if (this.role === "watcher") {
          // A rejoined watch starts from the first step again: skip what is here.
          if (m.step < this.seen) return;
          this.seen = m.step + 1;
          this.replay.steps.push(m); this.pump(); return;
        }
        return this.step(m, received);
      case "assist": this.showAssist(m); this.log(`autonomy now c1 ${m.c1}, c2 ${m.c2}, override ${m.override_enabled ? "on" : "off"}`); return;
      case "ended":
        this.streamDone = true;
        if (this.role === "watcher") { this.replay.end = m.trial; this.pump(); return; }
        return this.finish(m.trial);
      case "error": return this.error(m);
      case "pong": return;
    }
  },
  welcome(m) {
    this.retries = 0;
    this.role = m.role;
    this.trial = m.trial;
    this.timing = m.timing;
    this.frame = m.frame;
    this.crane = m.crane;
    this.pose = m.frame.pose;
    $("panel-crane").hidden = !m.crane;
    // A trial paced by machine time animates at its own pace.
    if (m.trial.time_scale > 0) $("arm-speed").value = String([1, 4, 16].reduce((b, v) => Math.abs(1 / m.trial.time_scale - v) < Math.abs(1 / m.trial.time_scale - b) ? v : b));
    this.setConn(m.role === "operator" ? "playing" : "watching", "ok");
    $("st-mode").textContent = m.trial.mode + (m.timing && m.timing.mode === "realtime" ? " · real time" : "");
    $("st-trial").textContent = shortId(m.trial.id);
    $("st-trial").dataset.trialId = m.trial.id;
    // An operator (re)joins where the trial is; a watcher replays it from
    // its first step.
    if (m.role === "operator") {
      const t = m.trial, manual = t.mode === "manual";
      this.tally = { ticks: t.steps, moves: manual ? t.metrics.ha_interactions : t.steps, score: t.metrics.score };
      if (t.steps > 0 && $("log").childElementCount === 0) this.backfill(t.steps);
    } else if (this.seen === 0) this.replay.start = m.frame;
    this.showTally();
    // A participant's page has no Stop: an episode stopped is played again.
    $("st-stop").hidden = m.role !== "operator" || this.socketQuery !== "";
    this.showAssist(m.trial.assist);
    if (m.role === "operator" || this.seen === 0) this.render(null);
    // A participant sees the autonomy panel only where their block lets
    // them set it; a researcher sees it in every trial with an agent.
    $("panel-assist").hidden = m.trial.mode === "manual" || (this.socketQuery !== "" && !m.trial.assist.adjustable);
  },
  observation(m) {
    this.waiting = m.step;
    this.frame = m.frame;
    if (!this.motion) this.pose = m.frame.pose;
    $("agent-now").textContent = this.trial.mode === "manual" ? "—" : actionName(m.agent_action);
    $("suggest-text").textContent = this.suggestion(m.timeout_ms);
    this.showResponses(m.agent_responses);
    if (m.z1 && m.z1.length) drawBars($("z1"), m.z1);
    this.shownHint = m.agent_action;
    this.render(this.hintNow());
    this.startTimer(m.timeout_ms);
    window.dispatchEvent(new Event("tandem:observation"));
  },
  step(m, received) {
    this.frame = m.frame;
    this.waiting = null;
    this.stopTimer();
    this.startMotion(m);
    this.render(null);
    this.record(m);
    if (this.pressed && this.pressed.step === m.step) {
      const drawn = performance.now(), p = this.pressed;
      window.tandemLatencies.push(drawn - p.at);
      window.tandemBreakdown.push({ input: p.sent - p.at, network: received - p.sent, draw: drawn - received });
      this.pressed = null;
    }
    window.dispatchEvent(new Event("tandem:step"));
  },
  // A page that (re)joins a trial under way, after a reload, fills its event
  // log and "Last step" with the steps before: a watcher's socket of its own
  // replays them from the first, and closes once it has them.
  backfill(upto) {
    const id = this.id, past = [], ws = new WebSocket(socketUrl());
    const done = () => {
      ws.onmessage = null;
      ws.close();
      if (this.id !== id || past.length === 0) return;
      const first = $("log").firstChild; // steps played since the rejoin
      for (const m of past) this.logStep(m, first);
      if (!first) this.showStep(past[past.length - 1]);
    };
    ws.onopen = () => ws.send(JSON.stringify({ v: PROTOCOL, type: "watch", trial: id }));
    ws.onmessage = (e) => {
      const m = JSON.parse(e.data);
      if (m.type === "step" && m.step < upto) past.push(m);
      if (past.length >= upto || m.type === "ended" || m.type === "error") done();
    };
  },
  // Steps, ticks and score so far. A manual trial counts its grid steps
  // against the episode's limit and its ticks (idle ones too) against the
  // trial's; a trial with an agent takes a grid step every tick.
  count(m) {
    const t = this.tally;
    t.ticks = m.step + 1;
    if (this.trial.mode !== "manual" || m.executed_action !== null) t.moves++;
    t.score += m.r1;
  },
  showTally() {
    const t = this.tally, manual = this.trial.mode === "manual";
    $("st-step").textContent = t.moves;
    $("st-max").textContent = manual ? this.trial.max_steps : this.trial.tick_limit;
    $("st-ticks").hidden = !manual;
    $("st-tick").textContent = t.ticks;
    $("st-tick-max").textContent = this.trial.tick_limit;
    $("st-score").textContent = t.score;
  },
  // A step's own figures: the count, the "Last step" panel, its log line.
  record(m) {
    this.count(m);
    this.showTally();
    this.showStep(m);
    this.logStep(m);
    // What a screen reader says of each step.
    const moved = m.executed_action === null ? "nothing moved" : `moved ${actionName(m.executed_action).split(" ")[1]}`;
    $("sr-step").textContent = `Step ${m.step + 1}: ${moved}, ${m.event.replace(/_/g, " ")}, reward ${fmt(m.reward)}, score ${this.tally.score}.`;
  },
  showStep(m) {
    $("ls-human").textContent = actionName(m.human_action);
    const agent = this.trial.mode === "manual" ? `(suggests) ${actionName(m.agent_action)}` : actionName(m.agent_action);
    // A degraded step: the agent could not be reached and the fallback stood in.
    $("ls-agent").textContent = m.degraded ? `${agent} (agent unreachable: fallback)` : agent;
    $("ls-exec").textContent = m.executed_action === null ? "nothing moved" : actionName(m.executed_action) + (m.overridden ? " (override)" : "");
    $("ls-followed").textContent = m.human_action === null || this.trial.mode === "manual" ? "—" : (m.followed ? "yes" : "no");
    $("ls-reward").textContent = `${fmt(m.reward)} · R1 ${m.r1} · R2 ${fmt(m.r2, 2)}`;
    $("ls-event").textContent = m.event.replace(/_/g, " ");
    if (m.z1 && m.z1.length) drawBars($("z1"), m.z1);
  },
  logStep(m, before) {
    this.log(`${m.step}: ${actionName(m.executed_action)} → ${m.event.replace(/_/g, " ")} (${fmt(m.reward)})${m.degraded ? " · degraded" : ""}`,
      m.bad || m.degraded ? "bad" : (m.event === "goal" ? "good" : ""), before);
  },
  render(hint) {
    Grid.draw($("grid"), this.trial, this.frame, hint, this.crane, this.pose);
    if (this.crane && this.pose) Crane.side($("crane-side"), this.crane, this.pose, this.frame.payload, this.trial.p_max);
    const boxes = $("payload-boxes");
    if (boxes.childElementCount !== this.trial.p_max) boxes.innerHTML = "<i></i>".repeat(this.trial.p_max);
    [...boxes.children].forEach((b, i) => b.classList.toggle("on", i < this.frame.payload));
    boxes.classList.toggle("full", this.frame.payload >= this.trial.p_max);
    $("payload-text").textContent = `${this.frame.payload} / ${this.trial.p_max}`;
    $("grid").dataset.ee = `${this.frame.sector},${this.frame.ring}`;
  },
  // The crane moves along the step's motion samples (machine seconds) at
  // the chosen speed, one drawing per animation frame; the grid already
  // shows the world after the step.
  startMotion(m) {
    this.stopMotion();
    if (m.options) {
      const o = m.options;
      this.machineTime += o.motion_s + o.operation_s;
      const op = o.operation === "none" ? "" : ` + O2 ${o.operation} ${o.trees} (${o.operation_s.toFixed(1)} s)`;
      $("op-last").textContent = o.motion_s > 0 ? `O1 ${o.motion_s.toFixed(2)} s${op}` : (op ? op.slice(3) : "no motion");
      $("op-time").textContent = `${this.machineTime.toFixed(1)} s`;
    }
    const speed = Number($("arm-speed").value);
    const motion = m.motion || [];
    if (!this.crane || motion.length < 2 || speed <= 0) { this.pose = m.frame.pose; return; }
    window.tandemArmLog = [];
    const total = motion[motion.length - 1][0];
    const start = performance.now();
    this.motion = { frame: 0 };
    this.pose = motion[0].slice(1);
    // About 30 drawings a second: smooth enough for a crane, and it leaves
    // the (two, shared) cores to the next step's messages.
    let drawn = -Infinity;
    const tick = (now) => {
      const t = ((performance.now() - start) / 1000) * speed;
      if (now - drawn >= 30 || t >= total) {
        drawn = now;
        this.pose = Crane.at(motion, t);
        window.tandemArmLog.push(this.pose[0]);
        this.render(this.hintNow());
      }
      if (t < total && this.motion) this.motion.frame = requestAnimationFrame(tick);
      else { this.motion = null; this.pose = m.frame.pose; this.render(this.hintNow()); window.dispatchEvent(new Event("tandem:arrived")); }
    };
    this.motion.frame = requestAnimationFrame(tick);
  },
  // Under each pad button, what the agent does if that key is pressed (the
  // key is the agent's input): shared trials, while a step waits.
  showResponses(responses) {
    const shown = this.trial.mode === "shared" && responses && responses.length === 5;
    for (const b of $("pad").querySelectorAll("button")) {
      let r = b.querySelector(".resp");
      if (!r) { r = document.createElement("span"); r.className = "resp"; b.appendChild(r); }
      const a = shown ? responses[Number(b.dataset.a) + 1] : undefined;
      r.textContent = shown ? `agent ${actionName(a).split(" ")[0]}` : "";
      r.dataset.action = shown ? String(a ?? -1) : "";
    }
  },
  // What the agent's move shown for the waiting step means: when it is
  // made without a key depends on the trial's timing.
  suggestion(timeoutMs) {
    if (this.trial.mode === "manual") return "No agent acts in a manual trial; its suggestion is recorded:";
    if (this.role !== "operator") return "The agent's move for this step:";
    if (this.timing && this.timing.mode === "realtime") return "If you hold no key, the agent moves:";
    if (timeoutMs > 0) return `If you press nothing for ${(timeoutMs / 1000).toFixed(0)} s, the agent moves:`;
    return "The trial waits for your key; with space (no key), the agent moves:";
  },
  // The agent's outline while the trial waits for the operator (shared).
  hintNow() {
    return this.waiting !== null && this.trial.mode === "shared" ? this.shownHint : null;
  },
  // A key pressed while the crane still moves ends the animation at once,
  // without drawing (nothing is drawn between a key and its step): frames
  // rendered meanwhile would hold the step's message back.
  cutMotion() {
    if (this.motion) cancelAnimationFrame(this.motion.frame);
    this.motion = null;
  },
  stopMotion() {
    if (this.motion) cancelAnimationFrame(this.motion.frame);
    this.motion = null;
    if (this.frame) this.pose = this.frame.pose;
  },
  clearStep() {
    for (const id of ["ls-human", "ls-agent", "ls-exec", "ls-followed", "ls-reward", "ls-event", "agent-now"]) $(id).textContent = "—";
    drawBars($("z1"), []);
    $("st-timer").textContent = "";
  },
  // Adds a line to the event log: at its end, or before line `before`.
  log(text, cls, before) {
    const li = document.createElement("li");
    li.textContent = text;
    if (cls) li.className = cls;
    const log = $("log");
    log.insertBefore(li, before || null);
    while (log.childElementCount > 200) log.removeChild(log.firstChild);
    log.scrollTop = log.scrollHeight;
  },
  error(m) {
    if (m.code === "already_acted" || m.code === "wrong_step") return; // a late or repeated key
    // Joining did not work (another operator's trial, an ended one), or
    // another page of ours took the trial over: follow it instead.
    const refused = this.role === null && ["not_your_trial", "occupied", "not_allowed"].includes(m.code);
    if (m.code === "replaced") {
      // Another page plays the trial now: this one watches it, and "Play
      // here" takes the slot back (that page is then the one replaced).
      // Said above the grid, where it covers nothing, for as long as it holds.
      this.streamDone = true; // the gateway closes this socket; do not rejoin
      this.open(this.id, true);
      this.note(m.message + " — this page watches it; “Play here” plays it here again.");
      $("st-take").hidden = false;
      return;
    }
    if (refused) {
      this.watchOnly = true;
      $("panel-keys").hidden = true;
      this.send({ type: "watch", trial: this.id });
      toast(m.message + " — watching instead");
      return;
    }
    toast(m.message);
    this.log(`error: ${m.message}`, "bad");
  },
  finish(trial) {
    this.ended = true;
    window.dispatchEvent(new Event("tandem:ended"));
    this.stopTimer();
    store.dropToken(trial.id);
    const m = trial.metrics;
    $("sum-title").textContent = m.success ? "Goal reached" : "Episode over";
    $("sum-outcome").textContent = trial.outcome || trial.state;
    $("sum-steps").textContent = m.steps;
    $("sum-ha").textContent = m.ha_interactions;
    // A manual trial keeps the surrogate's suggestions, but no agent acts.
    $("sum-aa").textContent = trial.mode === "manual" ? "— (no agent acts in a manual trial)"
      : `${m.aa_followed} (${(100 * m.follow_rate).toFixed(1)} %)`;
    $("sum-score").textContent = m.score;
    $("sum-return").textContent = fmt(m.return);
    $("sum-success").textContent = m.success ? "yes" : "no";
    $("summary").hidden = false;
    // The summary is a dialog that takes the focus (a screen reader reads
    // it); not its buttons, which the space key would press.
    $("summary-dialog").focus();
    $("summary").dataset.trialId = trial.id;
    $("summary").dataset.mode = trial.mode;
    $("st-stop").hidden = true;
    this.setConn("ended", "");
  },

  // A step with a human timeout counts down to it; one without counts the
  // operator's wait up once it passes IDLE_NOTE_MS ("your move · 8 s"): the
  // trial waits, and the page says so.
  startTimer(ms) {
    this.stopTimer();
    if (this.role !== "operator" || (this.timing && this.timing.mode === "realtime")) return;
    const timer = $("st-timer"), since = performance.now();
    this.deadline = ms ? since + ms : null;
    const tick = () => {
      const now = performance.now();
      if (this.deadline !== null) timer.textContent = Math.max(0, (this.deadline - now) / 1000).toFixed(1) + " s";
      else if (now - since >= IDLE_NOTE_MS) timer.textContent = `your move · ${Math.floor((now - since) / 1000)} s`;
      timer.classList.toggle("idle", this.deadline === null && timer.textContent !== "");
    };
    tick();
    this.countdown = setInterval(tick, 100);
  },
  stopTimer() { clearInterval(this.countdown); this.countdown = null; $("st-timer").textContent = ""; $("st-timer").classList.remove("idle"); },

  // One action per observed step; auto-repeat never reaches here.
  act(action, at) {
    if (this.role !== "operator" || this.ended) return;
    if (this.timing && this.timing.mode === "realtime") return this.hold(action);
    if (this.waiting === null || this.acted === this.waiting) return;
    this.acted = this.waiting;
    this.cutMotion();
    this.pressed = { step: this.waiting, at, sent: performance.now() };
    this.send({ type: "action", step: this.waiting, action });
  },
  hold(action) {
    if (this.held === action) return;
    this.held = action;
    this.send({ type: "hold", action: action < 0 ? null : action });
  },
  release(action) {
    if (this.timing && this.timing.mode === "realtime" && this.held === action) {
      this.held = null;
      this.send({ type: "hold", action: null });
    }
  },
  // Whether leaving the page would leave a trial waiting for this operator.
  active() {
    return this.id !== null && this.role === "operator" && !this.ended;
  },
  // Stop trial asks first, in the page (a browser's own dialog would hold
  // the trial's messages while it is open); "Keep playing" has the focus.
  askStop() {
    if (!this.active()) return;
    $("stop-ask").hidden = false;
    $("stop-no").focus();
  },
  keepPlaying() {
    $("stop-ask").hidden = true;
    $("grid").focus();
  },
  // Ends the trial for good (terminated); its `ended` message brings the
  // summary.
  async stop() {
    if (!this.active()) return;
    try {
      await api(`/api/v1/trials/${this.id}/stop`, { token: store.token(this.id) });
    } catch (e) { toast("stop: " + e.message); }
  },
  showAssist(a) {
    $("as-c1").value = a.c1; $("as-c1-v").textContent = fmt(a.c1);
    $("as-c2").value = a.c2; $("as-c2-v").textContent = fmt(a.c2);
    $("as-ov").checked = a.override_enabled;
    this.overrideP = a.override_probability || 0.8;
    this.showOverride();
    const adjustable = this.trial && this.trial.assist.adjustable && this.role === "operator";
    for (const id of ["as-c1", "as-c2", "as-ov", "as-apply"]) $(id).disabled = !adjustable;
    $("assist-note").textContent = adjustable ? "you may change it" : "fixed for this trial";
  },
  // The override's probability as it would be: shown as soon as the box is
  // ticked, not only once applied.
  overrideP: 0.8,
  showOverride() { $("as-p").textContent = $("as-ov").checked ? fmt(this.overrideP, 2) : "—"; },
};
Object.assign(Play, Replay);

// Fields that take typing, and the c1/c2 sliders, keep their arrow keys (a
// slider tabbed to moves with them, as everywhere); on anything else (the
// grid, the pad, the override box) the arrows steer the arm. Applying the
// autonomy settings hands the keys back to the grid.
const TYPING = new Set(["text", "number", "search", "email", "password", "url", "tel", "range"]);
const typing = (el) => el instanceof HTMLTextAreaElement || el instanceof HTMLSelectElement
  || (el instanceof HTMLInputElement && TYPING.has(el.type));

// A watched trial's replay keys: space plays or pauses, ← and → step, Home
// and End go to the first and the last step.
const REPLAY_KEYS = {
  " ": () => $("rp-play").click(),
  ArrowLeft: () => $("rp-back").click(),
  ArrowRight: () => $("rp-step").click(),
  Home: () => { Play.pause(); Play.seek(0); },
  End: () => { Play.pause(); Play.seek(Play.replay.steps.length); },
};

document.addEventListener("keydown", (e) => {
  if (route().name !== "play") return;
  if (!$("stop-ask").hidden) {
    // The stop dialog holds the keys: Escape keeps playing; Tab and Enter
    // work its two buttons; nothing steers meanwhile.
    if (e.key === "Escape") { e.preventDefault(); Play.keepPlaying(); }
    else if (e.key in KEYS) e.preventDefault();
    return;
  }
  if (typing(e.target)) return;
  if (Play.role === "watcher" && !$("panel-replay").hidden && e.key in REPLAY_KEYS) {
    // A button that has the focus answers space itself.
    if (e.key === " " && e.target instanceof HTMLButtonElement) return;
    e.preventDefault();
    if (e.key.startsWith("Arrow") && !$("st-take").hidden) Play.note("This page watches the trial: the arrows step through its replay; “Play here” plays it here again.");
    REPLAY_KEYS[e.key]();
    return;
  }
  if (!(e.key in KEYS)) return;
  e.preventDefault();
  if (e.repeat) return; // a held key's auto-repeat is not a new action
  // Nothing in the page changes before the step arrives: a change here would
  // have the browser render a frame before it delivers the step's message.
  Play.act(KEYS[e.key], e.timeStamp);
});
document.addEventListener("keyup", (e) => {
  if (!(e.key in KEYS)) return;
  Play.release(KEYS[e.key]);
});
$("pad").addEventListener("pointerdown", (e) => {
  const b = e.target.closest("button");
  if (b) Play.act(Number(b.dataset.a), e.timeStamp);
});
$("pad").addEventListener("pointerup", (e) => {
  const b = e.target.closest("button");
  if (b) Play.release(Number(b.dataset.a));
});
for (const [id, out] of [["as-c1", "as-c1-v"], ["as-c2", "as-c2-v"]]) {
  $(id).addEventListener("input", () => { $(out).textContent = fmt($(id).value); });
}
$("as-ov").addEventListener("change", () => Play.showOverride());
$("as-apply").addEventListener("click", () => {
  Play.send({
    type: "assist", c1: Number($("as-c1").value), c2: Number($("as-c2").value),
    override_enabled: $("as-ov").checked, override_probability: 0,
  });
  $("grid").focus();
});
$("rp-play").addEventListener("click", () => {
  const r = Play.replay;
  if (!r.paused) { Play.pause(); return; }
  r.paused = false;
  $("rp-play").textContent = "Pause";
  // Played from the end: from the start again.
  if (r.end && r.shown >= r.steps.length) Play.seek(0);
  Play.pump();
});
$("rp-step").addEventListener("click", () => { Play.pause(); Play.advance(); Play.pump(); });
$("rp-back").addEventListener("click", () => { Play.pause(); Play.seek(Play.replay.shown - 1); });
$("rp-scrub").addEventListener("input", () => { Play.pause(); Play.seek(Number($("rp-scrub").value)); });
$("st-stop").addEventListener("click", () => Play.askStop());
$("stop-no").addEventListener("click", () => Play.keepPlaying());
$("stop-yes").addEventListener("click", () => { $("stop-ask").hidden = true; Play.stop(); });
$("st-take").addEventListener("click", () => Play.open(Play.id, false));
$("sum-lobby").addEventListener("click", () => { location.hash = "#/lobby"; });
$("sum-close").addEventListener("click", () => { $("summary").hidden = true; });
// Another episode of the same kind as the one that ended.
$("sum-again").addEventListener("click", () => { Play.again?.($("summary").dataset.mode || "manual"); });
