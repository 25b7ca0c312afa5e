// Drawing: the radial grid of a frame (every cell's kind comes from the
// gateway) with the crane on it, the z1 bars and the training curves.

import { Crane } from "./crane.js";

// Sector s is centred at angle -90° - s·(360°/n_c) on screen: sector 0 (the
// storage) at the top, "left" (sector + 1) counter-clockwise.
export const Grid = {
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
  // The cell kinds a player tells apart (empty, subgoal, shadowed, full)
  // differ in lightness by a contrast of 1.5 or more, with normal colour
  // vision and simulated deuteranopia, protanopia and tritanopia; shadowed
  // cells are hatched and full ones (obstacles) cross-hatched as well, the
  // storage cell is labelled. Text on the grid has a contrast of 4.5 or more
  // against what it is drawn on (the browser test checks all of it).
  colours: { empty: "#fafaf7", storage: "#8fb8e8", subgoal: "#3d8f3d", shadowed: "#ceccc6", full: "#8c3b0c" },
  treeInk: { empty: "#1f2a30", subgoal: "#0f2e10", shadowed: "#5b5b55", full: "#f3d9c4" },
  countInk: { empty: "#1f2a30", subgoal: "#0b0b0b", shadowed: "#1f2a30", full: "#ffffff" },
  patternInk: { shadowed: "#6f6d66", full: "#e8a77a" },
  sectorInk: "#4a5056",
  storageInk: "#06213d",

  // `crane` (the welcome's geometry) and `pose` (the frame's, or one along
  // a motion) draw the crane; without them a straight arm is drawn.
  draw(canvas, trial, frame, hint, crane, pose) {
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
        this.cell(ctx, g, s, r);
        ctx.fillStyle = this.colours[kind] || this.colours.empty;
        ctx.fill();
        ctx.strokeStyle = "#c9c5ba";
        ctx.stroke();
        if (kind === "shadowed") this.hatch(ctx, g, s, r, this.patternInk.shadowed, false);
        if (kind === "full") this.hatch(ctx, g, s, r, this.patternInk.full, true);
        if (kind === "storage") this.storage(ctx, g, frame.payload > 0);
        else if (frame.trees[i] > 0) this.trees(ctx, g, s, r, frame.trees[i], this.treeInk[kind] || this.treeInk.empty, this.countInk[kind] || this.countInk.empty);
      }
    }
    // Sector numbers outside the last ring.
    ctx.fillStyle = this.sectorInk;
    ctx.font = "12px system-ui, sans-serif";
    ctx.textAlign = "center";
    ctx.textBaseline = "middle";
    for (let s = 0; s < trial.n_c; s++) {
      const a = g.angle(s);
      const rad = g.r0 + trial.n_r * g.ring + 14;
      ctx.fillText(String(s), g.c + rad * Math.cos(a), g.c + rad * Math.sin(a));
    }
    if (hint !== null && hint !== undefined && hint >= 0) this.hint(ctx, g, trial, frame, hint);
    // The arm (the crane where there is one), the base and the head.
    let x, y;
    if (crane && pose) {
      [x, y] = Crane.top(ctx, g, crane, pose);
    } else {
      [x, y] = this.centre(g, frame.sector, frame.ring);
      ctx.strokeStyle = "#34444c";
      ctx.lineWidth = 7;
      ctx.lineCap = "round";
      ctx.beginPath(); ctx.moveTo(g.c, g.c); ctx.lineTo(x, y); ctx.stroke();
    }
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
  // The path of cell (s, r): a ring segment.
  cell(ctx, g, s, r) {
    const a = g.angle(s);
    ctx.beginPath();
    ctx.arc(g.c, g.c, g.r0 + (r + 1) * g.ring, a - g.step / 2, a + g.step / 2);
    ctx.arc(g.c, g.c, g.r0 + r * g.ring, a + g.step / 2, a - g.step / 2, true);
    ctx.closePath();
  },
  // Diagonal lines 7 px apart over the whole cell: the cell's path filled
  // with a repeating tile (one fill a cell, however large it is); `cross`
  // adds the other diagonal.
  hatch(ctx, g, s, r, ink, cross) {
    ctx.save();
    this.cell(ctx, g, s, r);
    ctx.fillStyle = this.pattern(ctx, ink, cross);
    ctx.fill();
    ctx.restore();
  },
  // The hatch tiles, made once per ink, kind and pixel ratio.
  patterns: new Map(),
  pattern(ctx, ink, cross) {
    const dpr = window.devicePixelRatio || 1, key = `${ink} ${cross} ${dpr}`;
    if (!this.patterns.has(key)) {
      const size = Math.round(7 * dpr), tile = document.createElement("canvas");
      tile.width = tile.height = size;
      const t = tile.getContext("2d");
      t.strokeStyle = ink;
      t.lineWidth = dpr;
      // Each diagonal drawn with its neighbours' ends, so the tiles join.
      for (const k of [-size, 0, size]) {
        t.beginPath(); t.moveTo(k, size); t.lineTo(k + size, 0); t.stroke();
        if (cross) { t.beginPath(); t.moveTo(k, 0); t.lineTo(k + size, size); t.stroke(); }
      }
      const pattern = ctx.createPattern(tile, "repeat");
      // The grid is drawn in CSS pixels: the tile keeps its device size.
      pattern.setTransform(new DOMMatrix().scale(1 / dpr));
      this.patterns.set(key, pattern);
    }
    return this.patterns.get(key);
  },
  trees(ctx, g, s, r, n, ink, countInk) {
    const [x, y] = this.centre(g, s, r);
    const shown = Math.min(n, 6);
    for (let k = 0; k < shown; k++) {
      const a = (k / shown) * 2 * Math.PI;
      const d = shown === 1 ? 0 : 11;
      ctx.fillStyle = ink;
      ctx.beginPath(); ctx.arc(x + d * Math.cos(a), y - 4 + d * Math.sin(a) * 0.7, 5, 0, 2 * Math.PI); ctx.fill();
    }
    ctx.fillStyle = countInk;
    ctx.font = "bold 12px system-ui, sans-serif";
    ctx.fillText(String(n), x, y + 16);
  },
  storage(ctx, g, open) {
    const [x, y] = this.centre(g, 0, 0);
    ctx.fillStyle = this.storageInk;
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

export function drawBars(canvas, values) {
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

export function drawCurve(canvas, points, colour) {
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
