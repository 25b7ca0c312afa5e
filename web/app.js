// Tandem's operator UI: the lobby, a play/watch page drawing the radial grid,
// and the research page. It speaks the gateway's WebSocket protocol v1
// (web/PROTOCOL.md) and its small JSON API; it holds no game rules: every
// frame says what each cell is.
"use strict";

const PROTOCOL = 1;
const ACTIONS = ["left", "right", "front", "back"];
const ARROWS = ["←", "→", "↑", "↓"];
const KEYS = { ArrowLeft: 0, ArrowRight: 1, ArrowUp: 2, ArrowDown: 3, " ": -1 };
const $ = (id) => document.getElementById(id);

// ---------------------------------------------------------------- helpers

function toast(text) {
  const t = $("toast");
  t.textContent = text;
  t.classList.add("show");
  clearTimeout(toast.timer);
  toast.timer = setTimeout(() => t.classList.remove("show"), 4000);
}

async function api(path, body) {
  const init = body === undefined ? {} : {
    method: "POST", headers: { "content-type": "application/json" }, body: JSON.stringify(body),
  };
  const res = await fetch(path, init);
  const data = await res.json().catch(() => ({}));
  if (!res.ok) throw new Error((data.error && data.error.message) || res.statusText);
  return data;
}

const store = {
  operator() { return localStorage.getItem("tandem.operator") || ""; },
  setOperator(name) { localStorage.setItem("tandem.operator", name); },
  tokens() { try { return JSON.parse(localStorage.getItem("tandem.tokens") || "{}"); } catch { return {}; } },
  token(id) { return this.tokens()[id]; },
  setToken(id, token) { const t = this.tokens(); t[id] = token; localStorage.setItem("tandem.tokens", JSON.stringify(t)); },
  dropToken(id) { const t = this.tokens(); delete t[id]; localStorage.setItem("tandem.tokens", JSON.stringify(t)); },
};

const actionName = (a) => (a === null || a === undefined || a < 0) ? "none" : `${ARROWS[a]} ${ACTIONS[a]}`;
const fmt = (x, d = 1) => (x === null || x === undefined) ? "—" : Number(x).toFixed(d);
const shortId = (id) => id.length > 12 ? id.slice(0, 8) + "…" + id.slice(-4) : id;

// ---------------------------------------------------------------- the grid

// Sector s is centred at angle -90° - s·(360°/n_c) on screen: sector 0 (the
// storage) at the top, "left" (sector + 1) counter-clockwise.
const Grid = {
  geometry(size, trial) {
    const c = size / 2;
    const r0 = size * 0.13;
    const ring = (size * 0.44 - r0) / trial.n_r;
    const step = (2 * Math.PI) / trial.n_c;
    return { c, r0, ring, step, angle: (s) => -Math.PI / 2 - s * step };
  },
  centre(g, s, r) {
    const rad = g.r0 + (r + 0.5) * g.ring;
    const a = g.angle(s);
    return [g.c + rad * Math.cos(a), g.c + rad * Math.sin(a)];
  },
  colours: { empty: "#faf8f3", storage: "#d4e3f2", subgoal: "#cfe8c8", shadowed: "#e3e1da", full: "#f1cdb8" },
  treeInk: { subgoal: "#2f6b2f", shadowed: "#8d9a8a", full: "#9a4a20" },

  draw(canvas, trial, frame, hint) {
    // Sharp on any screen: the backing store follows the device pixel ratio.
    const css = canvas.clientWidth || 468, dpr = window.devicePixelRatio || 1;
    if (canvas.width !== Math.round(css * dpr)) { canvas.width = Math.round(css * dpr); canvas.height = canvas.width; }
    const ctx = canvas.getContext("2d");
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    const g = this.geometry(css, trial);
    ctx.clearRect(0, 0, css, css);
    ctx.lineWidth = 1;
    for (let s = 0; s < trial.n_c; s++) {
      for (let r = 0; r < trial.n_r; r++) {
        const i = s * trial.n_r + r;
        const kind = frame.cells[i];
        const a = g.angle(s);
        ctx.beginPath();
        ctx.arc(g.c, g.c, g.r0 + (r + 1) * g.ring, a - g.step / 2, a + g.step / 2);
        ctx.arc(g.c, g.c, g.r0 + r * g.ring, a + g.step / 2, a - g.step / 2, true);
        ctx.closePath();
        ctx.fillStyle = this.colours[kind] || this.colours.empty;
        ctx.fill();
        ctx.strokeStyle = "#c9c5ba";
        ctx.stroke();
        if (kind === "shadowed") this.hatch(ctx, g, s, r);
        if (kind === "storage") this.storage(ctx, g, frame.payload > 0);
        else if (frame.trees[i] > 0) this.trees(ctx, g, s, r, frame.trees[i], this.treeInk[kind] || "#555");
      }
    }
    // Sector numbers outside the last ring.
    ctx.fillStyle = "#8a8f94";
    ctx.font = "12px system-ui, sans-serif";
    ctx.textAlign = "center";
    ctx.textBaseline = "middle";
    for (let s = 0; s < trial.n_c; s++) {
      const a = g.angle(s);
      const rad = g.r0 + trial.n_r * g.ring + 14;
      ctx.fillText(String(s), g.c + rad * Math.cos(a), g.c + rad * Math.sin(a));
    }
    if (hint !== null && hint !== undefined && hint >= 0) this.hint(ctx, g, trial, frame, hint);
    // The base, the arm and the end effector.
    const [x, y] = this.centre(g, frame.sector, frame.ring);
    ctx.strokeStyle = "#34444c";
    ctx.lineWidth = 7;
    ctx.lineCap = "round";
    ctx.beginPath(); ctx.moveTo(g.c, g.c); ctx.lineTo(x, y); ctx.stroke();
    ctx.fillStyle = "#34444c";
    ctx.beginPath(); ctx.arc(g.c, g.c, g.r0 * 0.62, 0, 2 * Math.PI); ctx.fill();
    ctx.fillStyle = "#fff";
    ctx.font = "bold 12px system-ui, sans-serif";
    ctx.fillText("base", g.c, g.c);
    const full = frame.payload >= trial.p_max;
    ctx.fillStyle = full ? "#c0501f" : "#f0b429";
    ctx.strokeStyle = "#34444c";
    ctx.lineWidth = 3;
    ctx.beginPath(); ctx.arc(x, y, 15, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
    ctx.fillStyle = "#1f2a30";
    ctx.font = "bold 13px system-ui, sans-serif";
    ctx.fillText(String(frame.payload), x, y + 1);
  },
  hatch(ctx, g, s, r) {
    const [x, y] = this.centre(g, s, r);
    ctx.save();
    ctx.strokeStyle = "rgba(90, 90, 90, .35)";
    ctx.lineWidth = 1;
    for (let k = -2; k <= 2; k++) {
      ctx.beginPath(); ctx.moveTo(x - 14 + k * 7, y + 14); ctx.lineTo(x + 14 + k * 7, y - 14); ctx.stroke();
    }
    ctx.restore();
  },
  trees(ctx, g, s, r, n, ink) {
    const [x, y] = this.centre(g, s, r);
    const shown = Math.min(n, 6);
    for (let k = 0; k < shown; k++) {
      const a = (k / shown) * 2 * Math.PI;
      const d = shown === 1 ? 0 : 11;
      ctx.fillStyle = ink;
      ctx.beginPath(); ctx.arc(x + d * Math.cos(a), y - 4 + d * Math.sin(a) * 0.7, 5, 0, 2 * Math.PI); ctx.fill();
    }
    ctx.fillStyle = "#1f2a30";
    ctx.font = "bold 12px system-ui, sans-serif";
    ctx.fillText(String(n), x, y + 16);
  },
  storage(ctx, g, open) {
    const [x, y] = this.centre(g, 0, 0);
    ctx.fillStyle = open ? "#1d6fa5" : "#6d8aa0";
    ctx.font = "bold 11px system-ui, sans-serif";
    ctx.fillText(open ? "UNLOAD" : "storage", x, y - 16);
  },
  // A dashed outline on the cell the agent would move to.
  hint(ctx, g, trial, frame, action) {
    let s = frame.sector, r = frame.ring;
    if (action === 0) s = s + 1; else if (action === 1) s = s - 1;
    else if (action === 2) r = r + 1; else r = r - 1;
    if (r < 0 || r >= trial.n_r) return;
    s = ((s % trial.n_c) + trial.n_c) % trial.n_c;
    const a = g.angle(s);
    ctx.save();
    ctx.setLineDash([6, 4]);
    ctx.strokeStyle = "#1d6fa5";
    ctx.lineWidth = 3;
    ctx.beginPath();
    ctx.arc(g.c, g.c, g.r0 + (r + 1) * g.ring - 3, a - g.step / 2 + 0.03, a + g.step / 2 - 0.03);
    ctx.arc(g.c, g.c, g.r0 + r * g.ring + 3, a + g.step / 2 - 0.03, a - g.step / 2 + 0.03, true);
    ctx.closePath();
    ctx.stroke();
    ctx.restore();
  },
};

function drawBars(canvas, values) {
  const ctx = canvas.getContext("2d");
  const w = canvas.width, h = canvas.height, mid = h / 2;
  ctx.clearRect(0, 0, w, h);
  ctx.strokeStyle = "#ccc";
  ctx.beginPath(); ctx.moveTo(0, mid); ctx.lineTo(w, mid); ctx.stroke();
  if (values.length === 0) {
    ctx.fillStyle = "#999";
    ctx.font = "12px system-ui, sans-serif";
    ctx.textAlign = "center";
    ctx.fillText("no z1 (the encoder speaks in shared trials)", w / 2, mid - 8);
    return;
  }
  const n = Math.max(values.length, 5), bw = w / n;
  ctx.font = "10px system-ui, sans-serif";
  ctx.textAlign = "center";
  for (let i = 0; i < values.length; i++) {
    const v = Math.max(-3, Math.min(3, values[i]));
    const bh = (v / 3) * (mid - 10);
    ctx.fillStyle = v >= 0 ? "#1d6fa5" : "#b86b2f";
    ctx.fillRect(i * bw + 8, mid - Math.max(bh, 0), bw - 16, Math.abs(bh));
    ctx.fillStyle = "#555";
    ctx.fillText(values[i].toFixed(2), i * bw + bw / 2, v >= 0 ? h - 2 : 9);
  }
}

function drawCurve(canvas, points, colour) {
  canvas.dataset.points = points.length;
  const ctx = canvas.getContext("2d");
  const w = canvas.width, h = canvas.height, pad = 46;
  const label = (v) => Math.abs(v) >= 1e4 ? (v / 1000).toFixed(0) + "k" : Math.abs(v) >= 1000 ? (v / 1000).toFixed(1) + "k" : v.toFixed(1);
  ctx.clearRect(0, 0, w, h);
  ctx.strokeStyle = "#ddd";
  ctx.strokeRect(pad, 8, w - pad - 8, h - pad);
  if (points.length === 0) return;
  const xs = points.map((p) => p[0]), ys = points.map((p) => p[1]);
  const x0 = Math.min(...xs), x1 = Math.max(...xs, x0 + 1);
  let y0 = Math.min(...ys), y1 = Math.max(...ys);
  if (y1 - y0 < 1e-9) { y0 -= 1; y1 += 1; }
  const X = (x) => pad + ((x - x0) / (x1 - x0)) * (w - pad - 8);
  const Y = (y) => 8 + (1 - (y - y0) / (y1 - y0)) * (h - pad);
  ctx.strokeStyle = colour;
  ctx.lineWidth = 2;
  ctx.beginPath();
  points.forEach(([x, y], i) => (i ? ctx.lineTo(X(x), Y(y)) : ctx.moveTo(X(x), Y(y))));
  ctx.stroke();
  ctx.fillStyle = "#666";
  ctx.font = "10px system-ui, sans-serif";
  ctx.textAlign = "right";
  ctx.fillText(label(y1), pad - 4, 12);
  ctx.fillText(label(y0), pad - 4, h - pad + 8);
  ctx.textAlign = "center";
  ctx.fillText(String(x0), pad, h - 12);
  ctx.fillText(String(x1), w - 20, h - 12);
}

// ---------------------------------------------------------------- play / watch

// Keypress-to-frame latencies (ms): from the key event to the end of drawing
// the frame of the step it caused, and where the time went (the key event
// to its handler, the handler to the step's message, drawing). The
// benchmark reads them.
window.tandemLatencies = [];
window.tandemBreakdown = [];

const Play = {
  socket: null, trial: null, frame: null, role: null, timing: null,
  waiting: null, acted: null, ended: false, held: null, pressed: null, streamDone: false, seen: 0,
  replay: { queue: [], timer: null, paused: false, shown: 0 },
  countdown: null, deadline: null, retries: 0, id: null, watchOnly: false,

  open(id, watchOnly) {
    this.close();
    Object.assign(this, { id, watchOnly, ended: false, streamDone: false, seen: 0, waiting: null, acted: null, held: null, pressed: null, retries: 0 });
    this.replay = { queue: [], timer: null, paused: false, shown: 0 };
    $("summary").hidden = true;
    $("log").innerHTML = "";
    $("panel-replay").hidden = !watchOnly;
    $("panel-keys").hidden = watchOnly;
    $("rp-play").textContent = "Pause";
    // Keys belong to the grid, not to the lobby button that led here.
    if (document.activeElement instanceof HTMLElement) document.activeElement.blur();
    this.clearStep();
    this.connect();
  },
  close() {
    if (this.socket) { this.socket.onclose = null; this.socket.close(); this.socket = null; }
    this.setConn("closed", "");
    clearInterval(this.countdown);
    clearTimeout(this.replay.timer);
    this.id = null;
  },
  connect() {
    const url = `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/api/v1/ws`;
    const ws = new WebSocket(url);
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

  onMessage(m, received) {
    switch (m.type) {
      case "welcome": return this.welcome(m);
      case "observation": return this.observation(m);
      case "step":
        if (this.role === "watcher") {
          // A rejoined watch starts from the first step again: skip what is here.
          if (m.step < this.seen) return;
          this.seen = m.step + 1;
          this.replay.queue.push(m); this.pump(); return;
        }
        return this.step(m, received);
      case "assist": this.showAssist(m); this.log(`autonomy now c1 ${m.c1}, c2 ${m.c2}, override ${m.override_enabled ? "on" : "off"}`); return;
      case "ended":
        this.streamDone = true;
        if (this.role === "watcher") { this.replay.queue.push(m); this.pump(); return; }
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
    this.setConn(m.role === "operator" ? "playing" : "watching", "ok");
    $("st-mode").textContent = m.trial.mode + (m.timing && m.timing.mode === "realtime" ? " · real time" : "");
    $("st-trial").textContent = shortId(m.trial.id);
    $("st-trial").dataset.trialId = m.trial.id;
    $("st-max").textContent = m.trial.mode === "manual" ? 2 * m.trial.max_steps : m.trial.max_steps;
    $("st-step").textContent = m.trial.steps;
    this.showAssist(m.trial.assist);
    if (m.role === "operator" || this.seen === 0) this.render(null);
    $("panel-assist").hidden = m.trial.mode === "manual";
  },
  observation(m) {
    this.waiting = m.step;
    this.frame = m.frame;
    $("st-step").textContent = m.step;
    $("agent-now").textContent = this.trial.mode === "manual" ? "—" : actionName(m.agent_action);
    if (m.z1 && m.z1.length) drawBars($("z1"), m.z1);
    this.render(this.trial.mode === "shared" ? m.agent_action : null);
    this.startTimer(m.timeout_ms);
    window.dispatchEvent(new Event("tandem:observation"));
  },
  step(m, received) {
    this.frame = m.frame;
    this.waiting = null;
    this.stopTimer();
    this.render(null);
    this.showStep(m);
    if (this.pressed && this.pressed.step === m.step) {
      const drawn = performance.now(), p = this.pressed;
      window.tandemLatencies.push(drawn - p.at);
      window.tandemBreakdown.push({ input: p.sent - p.at, network: received - p.sent, draw: drawn - received });
      this.pressed = null;
    }
    window.dispatchEvent(new Event("tandem:step"));
  },
  showStep(m) {
    $("st-step").textContent = m.step + 1;
    $("ls-human").textContent = actionName(m.human_action);
    $("ls-agent").textContent = this.trial.mode === "manual" ? `(suggests) ${actionName(m.agent_action)}` : actionName(m.agent_action);
    $("ls-exec").textContent = m.executed_action === null ? "nothing moved" : actionName(m.executed_action) + (m.overridden ? " (override)" : "");
    $("ls-followed").textContent = m.human_action === null || this.trial.mode === "manual" ? "—" : (m.followed ? "yes" : "no");
    $("ls-reward").textContent = `${fmt(m.reward)} · R1 ${m.r1} · R2 ${fmt(m.r2, 2)}`;
    $("ls-event").textContent = m.event.replace(/_/g, " ");
    if (m.z1 && m.z1.length) drawBars($("z1"), m.z1);
    const bad = ["collision", "out_of_bounds", "trapped"].includes(m.event);
    this.log(`${m.step}: ${actionName(m.executed_action)} → ${m.event.replace(/_/g, " ")} (${fmt(m.reward)})`, bad ? "bad" : (m.event === "goal" ? "good" : ""));
  },
  render(hint) {
    Grid.draw($("grid"), this.trial, this.frame, hint);
    const boxes = $("payload-boxes");
    if (boxes.childElementCount !== this.trial.p_max) boxes.innerHTML = "<i></i>".repeat(this.trial.p_max);
    [...boxes.children].forEach((b, i) => b.classList.toggle("on", i < this.frame.payload));
    boxes.classList.toggle("full", this.frame.payload >= this.trial.p_max);
    $("payload-text").textContent = `${this.frame.payload} / ${this.trial.p_max}`;
    $("grid").dataset.ee = `${this.frame.sector},${this.frame.ring}`;
  },
  clearStep() {
    for (const id of ["ls-human", "ls-agent", "ls-exec", "ls-followed", "ls-reward", "ls-event", "agent-now"]) $(id).textContent = "—";
    drawBars($("z1"), []);
    $("st-timer").textContent = "";
  },
  log(text, cls) {
    const li = document.createElement("li");
    li.textContent = text;
    if (cls) li.className = cls;
    const log = $("log");
    log.appendChild(li);
    while (log.childElementCount > 200) log.removeChild(log.firstChild);
    log.scrollTop = log.scrollHeight;
  },
  error(m) {
    if (m.code === "already_acted" || m.code === "wrong_step") return; // a late or repeated key
    // Joining did not work (another operator's trial, an ended one), or
    // another page of ours took the trial over: follow it instead.
    const refused = this.role === null && ["not_your_trial", "occupied", "not_allowed"].includes(m.code);
    if (m.code === "replaced") {
      this.streamDone = true; // the gateway closes this socket; do not rejoin
      this.stopTimer();
      this.setConn("opened elsewhere", "bad");
      toast(m.message);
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
    $("sum-aa").textContent = `${m.aa_followed} (${(100 * m.follow_rate).toFixed(1)} %)`;
    $("sum-return").textContent = fmt(m.return);
    $("sum-success").textContent = m.success ? "yes" : "no";
    $("summary").hidden = false;
    $("summary").dataset.trialId = trial.id;
    this.setConn("ended", "");
  },

  // Watchers: steps arrive at once; show them one at a time.
  pump() {
    const r = this.replay;
    if (r.timer || r.paused || r.queue.length === 0) return;
    r.timer = setTimeout(() => { r.timer = null; this.advance(); this.pump(); }, Number($("rp-speed").value));
  },
  advance() {
    const m = this.replay.queue.shift();
    if (!m) return;
    if (m.type === "ended") { this.finish(m.trial); return; }
    this.frame = m.frame;
    this.render(null);
    this.showStep(m);
    this.replay.shown++;
    $("rp-pos").textContent = `${this.replay.shown} shown, ${this.replay.queue.length} queued`;
  },

  startTimer(ms) {
    this.stopTimer();
    if (!ms || (this.timing && this.timing.mode === "realtime")) return;
    this.deadline = performance.now() + ms;
    const tick = () => { $("st-timer").textContent = Math.max(0, (this.deadline - performance.now()) / 1000).toFixed(1) + " s"; };
    tick();
    this.countdown = setInterval(tick, 100);
  },
  stopTimer() { clearInterval(this.countdown); this.countdown = null; $("st-timer").textContent = ""; },

  // One action per observed step; auto-repeat never reaches here.
  act(action, at) {
    if (this.role !== "operator" || this.ended) return;
    if (this.timing && this.timing.mode === "realtime") return this.hold(action);
    if (this.waiting === null || this.acted === this.waiting) return;
    this.acted = this.waiting;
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
  showAssist(a) {
    $("as-c1").value = a.c1; $("as-c1-v").textContent = fmt(a.c1);
    $("as-c2").value = a.c2; $("as-c2-v").textContent = fmt(a.c2);
    $("as-ov").checked = a.override_enabled;
    $("as-p").textContent = a.override_enabled ? fmt(a.override_probability || 0.8, 2) : "—";
    const adjustable = this.trial && this.trial.assist.adjustable && this.role === "operator";
    for (const id of ["as-c1", "as-c2", "as-ov", "as-apply"]) $(id).disabled = !adjustable;
    $("assist-note").textContent = adjustable ? "you may change it" : "fixed for this trial";
  },
};

document.addEventListener("keydown", (e) => {
  if (!(e.key in KEYS) || route().name !== "play") return;
  if (e.target instanceof HTMLInputElement || e.target instanceof HTMLSelectElement) return;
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
$("as-apply").addEventListener("click", () => {
  Play.send({
    type: "assist", c1: Number($("as-c1").value), c2: Number($("as-c2").value),
    override_enabled: $("as-ov").checked, override_probability: 0,
  });
});
$("rp-play").addEventListener("click", () => {
  const r = Play.replay;
  r.paused = !r.paused;
  $("rp-play").textContent = r.paused ? "Play" : "Pause";
  Play.pump();
});
$("rp-step").addEventListener("click", () => { Play.advance(); });
$("sum-lobby").addEventListener("click", () => { location.hash = "#/lobby"; });
$("sum-again").addEventListener("click", () => { startTrial(Lobby.lastMode || "manual"); });

// ---------------------------------------------------------------- lobby

const Lobby = {
  lastMode: null,
  async refresh() {
    try {
      const { trials } = await api("/api/v1/trials");
      const body = $("trial-table").tBodies[0];
      body.innerHTML = "";
      for (const t of trials.slice(0, 200)) {
        const tr = body.insertRow();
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
        act.appendChild(button("Watch", () => { location.hash = `#/watch/${t.id}`; }, "secondary"));
      }
    } catch (e) { toast("trials: " + e.message); }
  },
};

function button(text, onclick, cls) {
  const b = document.createElement("button");
  b.className = "small " + (cls || "");
  b.textContent = text;
  b.addEventListener("click", onclick);
  return b;
}

function operatorName() {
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
    if ($("opt-timing").value === "realtime") body.timing = { mode: "realtime", tick_ms: Number($("opt-tick").value) };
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
    const started = await api("/api/v1/trials", options(mode));
    if (started.token) {
      store.setToken(started.trial.id, started.token);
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
$("refresh").addEventListener("click", () => Lobby.refresh());
$("operator").addEventListener("change", operatorName);

// ---------------------------------------------------------------- research

const Research = {
  source: null,
  async refresh() {
    this.trials();
    try {
      const { jobs } = await api("/api/v1/jobs");
      const body = $("job-table").tBodies[0];
      body.innerHTML = "";
      for (const j of jobs) {
        const tr = body.insertRow();
        tr.insertCell().innerHTML = `<span class="mono">${shortId(j.id)}</span>`;
        tr.insertCell().textContent = j.stage;
        tr.insertCell().textContent = j.state + (j.error ? `: ${j.error}` : "");
        tr.insertCell().textContent = j.model_version || "—";
        const act = tr.insertCell();
        act.appendChild(button("Curves", () => this.follow(j.id), "secondary"));
        if (j.state === "running" || j.state === "queued") act.appendChild(button("Cancel", () => api(`/api/v1/jobs/${j.id}/cancel`, {}).then(() => this.refresh(), (e) => toast(e.message))));
      }
      if (!this.source && jobs.length) this.follow(jobs[0].id);
    } catch (e) { toast("jobs: " + e.message); }
  },
  async trials() {
    try {
      const { trials } = await api("/api/v1/trials");
      const body = $("research-trials").tBodies[0];
      body.innerHTML = "";
      for (const t of trials.slice(0, 300)) {
        const tr = body.insertRow();
        const cells = [shortId(t.id), t.mode, t.operator || t.human || "—", t.agent || "—", t.outcome || t.state,
          t.metrics.steps, t.metrics.ha_interactions, t.metrics.aa_followed, fmt(t.metrics.return)];
        cells.forEach((c, i) => { const td = tr.insertCell(); td.textContent = c; if (i >= 5) td.className = "num"; });
        tr.insertCell().appendChild(button("Watch", () => { location.hash = `#/watch/${t.id}`; }, "secondary"));
      }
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

// ---------------------------------------------------------------- routing

function route() {
  const [, name, id] = location.hash.split("/");
  if (name === "play" && id) return { name: "play", id, watch: false };
  if (name === "watch" && id) return { name: "play", id, watch: true };
  if (name === "research") return { name: "research" };
  return { name: "lobby" };
}

function show() {
  const r = route();
  for (const v of ["lobby", "play", "research"]) $("view-" + v).hidden = v !== r.name;
  $("nav-lobby").classList.toggle("active", r.name === "lobby");
  $("nav-research").classList.toggle("active", r.name === "research");
  if (r.name !== "play") Play.close();
  if (r.name === "play" && Play.id !== r.id) Play.open(r.id, r.watch || !store.token(r.id));
  if (r.name === "lobby") Lobby.refresh();
  if (r.name === "research") Research.refresh();
}

window.addEventListener("hashchange", show);
$("operator").value = store.operator();
operatorName();
show();
