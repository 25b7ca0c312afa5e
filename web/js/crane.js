// The crane, drawn from its joint angles [slew, boom, stick] and the
// geometry the gateway sends (no kinematics is decided here: poses and
// motions come from π_MA on the server). Top view on the grid: the boom
// and the stick projected onto the ground, the head at their end; a side
// view beside it: the boom and the stick in their vertical plane.

// Ground radius (m) → pixels on the grid: key points land on their cells'
// centres (ring r's at ring0_m + r · ring_width_m), linear inside ring 0.
function radiusPx(g, crane, metres) {
  const inner = crane.ring0_m - crane.ring_width_m / 2;
  if (metres >= inner) return g.r0 + ((metres - inner) / crane.ring_width_m) * g.ring;
  return (Math.max(metres, 0) / inner) * g.r0;
}

// The horizontal reach of the stick pin and of the head for a pose.
function reach(crane, pose) {
  const [, boom, stick] = pose;
  const pin = crane.boom_foot_offset + crane.boom * Math.cos(boom);
  const head = pin + crane.stick * Math.cos(boom + stick);
  return { pin, head };
}

export const Crane = {
  // Sector s's key point is at slew s · sweep / n_c; on screen sector s is
  // at -90° - s · 360° / n_c.
  screenAngle(crane, slew) {
    return -Math.PI / 2 - slew * ((2 * Math.PI) / crane.sweep);
  },

  // Draws the crane in top view; returns the head's pixel position.
  top(ctx, g, crane, pose) {
    const a = this.screenAngle(crane, pose[0]);
    const { pin, head } = reach(crane, pose);
    const at = (metres) => {
      const r = radiusPx(g, crane, metres);
      return [g.c + r * Math.cos(a), g.c + r * Math.sin(a)];
    };
    const [fx, fy] = at(crane.boom_foot_offset), [px, py] = at(pin), [hx, hy] = at(head);
    ctx.lineCap = "round";
    ctx.strokeStyle = "#34444c";
    ctx.lineWidth = 9;
    ctx.beginPath(); ctx.moveTo(fx, fy); ctx.lineTo(px, py); ctx.stroke();
    ctx.strokeStyle = "#55656d";
    ctx.lineWidth = 6;
    ctx.beginPath(); ctx.moveTo(px, py); ctx.lineTo(hx, hy); ctx.stroke();
    ctx.fillStyle = "#f0b429";
    ctx.beginPath(); ctx.arc(px, py, 4, 0, 2 * Math.PI); ctx.fill();
    return [hx, hy];
  },

  // The side view: ground, cab, boom, stick and head, metres to pixels.
  side(canvas, crane, pose, payload, pMax) {
    const ctx = canvas.getContext("2d");
    const w = canvas.width, h = canvas.height;
    ctx.clearRect(0, 0, w, h);
    const span = crane.boom_foot_offset + crane.boom + crane.stick + 0.5;
    const scale = Math.min((w - 20) / span, (h - 20) / (crane.boom_foot_height + crane.boom + 0.5));
    const X = (m) => 10 + m * scale, Y = (m) => h - 10 - m * scale;
    ctx.strokeStyle = "#b9b2a0"; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.moveTo(0, Y(0)); ctx.lineTo(w, Y(0)); ctx.stroke();
    ctx.fillStyle = "#34444c";
    ctx.fillRect(X(-0.2), Y(crane.boom_foot_height), X(crane.boom_foot_offset + 0.2) - X(-0.2), Y(0) - Y(crane.boom_foot_height));
    const [, boom, stick] = pose;
    const foot = [crane.boom_foot_offset, crane.boom_foot_height];
    const pin = [foot[0] + crane.boom * Math.cos(boom), foot[1] + crane.boom * Math.sin(boom)];
    const head = [pin[0] + crane.stick * Math.cos(boom + stick), pin[1] + crane.stick * Math.sin(boom + stick)];
    ctx.lineCap = "round";
    ctx.strokeStyle = "#34444c"; ctx.lineWidth = 7;
    ctx.beginPath(); ctx.moveTo(X(foot[0]), Y(foot[1])); ctx.lineTo(X(pin[0]), Y(pin[1])); ctx.stroke();
    ctx.strokeStyle = "#55656d"; ctx.lineWidth = 5;
    ctx.beginPath(); ctx.moveTo(X(pin[0]), Y(pin[1])); ctx.lineTo(X(head[0]), Y(head[1])); ctx.stroke();
    ctx.fillStyle = payload >= pMax ? "#c0501f" : "#f0b429";
    ctx.beginPath(); ctx.arc(X(head[0]), Y(head[1]), 7, 0, 2 * Math.PI); ctx.fill();
    ctx.fillStyle = "#666"; ctx.font = "10px system-ui, sans-serif"; ctx.textAlign = "left";
    ctx.fillText(`reach ${head[0].toFixed(1)} m · boom ${(boom * 180 / Math.PI).toFixed(0)}° · stick ${(stick * 180 / Math.PI).toFixed(0)}°`, 6, 12);
  },

  // The pose at machine time t of a step's motion samples [t, slew, boom, stick].
  at(motion, t) {
    if (t <= motion[0][0]) return motion[0].slice(1);
    const last = motion[motion.length - 1];
    if (t >= last[0]) return last.slice(1);
    let i = 1;
    while (motion[i][0] < t) i++;
    const a = motion[i - 1], b = motion[i], u = (t - a[0]) / (b[0] - a[0] || 1);
    return [1, 2, 3].map((k) => a[k] + u * (b[k] - a[k]));
  },
};
