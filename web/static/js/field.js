// Top view of the penalty field on a 2D canvas, drawn from the server's state.
//
// Field frame (docs/protocol.md): x towards the goal the striker attacks
// (goal line at geometry.goal_line_x), y to the striker's left, theta CCW.
// `orientation` says which way x points on screen: "up" for a human striker
// (the robot starts facing up, so W/forward and A/left match the screen),
// "down" for a human keeper (the keeper faces up), "right" for spectators.
//
// Interpolation: frames are buffered with the time they arrived; the picture
// shows the world INTERP_DELAY_S behind the newest frame, blended between the
// two frames around that instant. Nothing is predicted or simulated: past the
// newest frame the picture holds it.

export const INTERP_DELAY_S = 0.06;
const BUFFER_S = 1.0;

const COLORS = {
  grass: "#2e7d3c",
  grassDark: "#2a7337",
  line: "#f4f4f4",
  striker: "#2f6fe0",
  keeper: "#e24a2a",
  ball: "#ff8c00",
  blocking: "#ffd600",
  post: "#ffffff",
  net: "rgba(255,255,255,0.35)",
};

function lerp(a, b, u) {
  return a + (b - a) * u;
}

function lerpAngle(a, b, u) {
  let d = b - a;
  while (d > Math.PI) d -= 2 * Math.PI;
  while (d < -Math.PI) d += 2 * Math.PI;
  return a + d * u;
}

function lerpPose(p, q, u) {
  return { x: lerp(p.x, q.x, u), y: lerp(p.y, q.y, u), theta: lerpAngle(p.theta, q.theta, u) };
}

/** Frames of one trial, for drawing between ticks. */
export class FrameBuffer {
  constructor() {
    this.frames = []; // {t, arrival, state}
    this.offset = null; // arrival - t, smallest seen recently: the least-delayed frame's clock
    this.trial = null;
  }

  push(trial, t, state, arrival = performance.now() / 1000) {
    if (trial !== this.trial || (this.frames.length && t < this.frames[this.frames.length - 1].t)) {
      this.frames = [];
      this.offset = null;
      this.trial = trial;
    }
    const off = arrival - t;
    // Follow the lowest delay quickly, drift upwards slowly (network jitter).
    this.offset = this.offset === null || off < this.offset ? off : this.offset + 0.02 * (off - this.offset);
    this.frames.push({ t, arrival, state });
    while (this.frames.length > 2 && this.frames[0].t < t - BUFFER_S) this.frames.shift();
  }

  latest() {
    return this.frames.length ? this.frames[this.frames.length - 1] : null;
  }

  /** The state to draw now: interpolated between buffered frames, never extrapolated. */
  sample(now = performance.now() / 1000) {
    const n = this.frames.length;
    if (!n) return null;
    const target = now - this.offset - INTERP_DELAY_S;
    if (target >= this.frames[n - 1].t || n === 1) return this.frames[n - 1].state;
    if (target <= this.frames[0].t) return this.frames[0].state;
    let i = n - 1;
    while (i > 0 && this.frames[i - 1].t > target) i--;
    const a = this.frames[i - 1];
    const b = this.frames[i];
    const u = (target - a.t) / Math.max(b.t - a.t, 1e-6);
    const sa = a.state;
    const sb = b.state;
    return {
      ...sb,
      striker: lerpPose(sa.striker, sb.striker, u),
      keeper: lerpPose(sa.keeper, sb.keeper, u),
      ball: { x: lerp(sa.ball.x, sb.ball.x, u), y: lerp(sa.ball.y, sb.ball.y, u) },
      d_star: sb.d_star,
    };
  }
}

/** Where the striker's heading meets the keeper's line (figure 8(a)); null if it never does. */
export function blockingPoint(striker, keeperLineX) {
  const c = Math.cos(striker.theta);
  if (c <= 1e-6) return null;
  return { x: keeperLineX, y: striker.y + Math.tan(striker.theta) * (keeperLineX - striker.x) };
}

export class FieldView {
  constructor(canvas, geometry, orientation = "right") {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d");
    this.g = geometry;
    this.orientation = orientation;
    this.showBlocking = true;
    this.resize();
  }

  /** Field region on screen: the penalty half around the goal. */
  bounds() {
    const g = this.g;
    return {
      xmin: g.goal_line_x - g.penalty_mark_distance - 1.3,
      xmax: g.goal_line_x + g.goal_depth + 0.35,
      ymin: -g.penalty_area_width / 2 - 0.7,
      ymax: g.penalty_area_width / 2 + 0.7,
    };
  }

  resize() {
    const dpr = window.devicePixelRatio || 1;
    // The stage (the field's grid cell) gives the room; on a narrow screen the page
    // scrolls, so the height is bounded by the window instead.
    const stage = this.canvas.closest(".stage") || this.canvas.parentElement;
    const narrow = window.matchMedia("(max-width: 860px)").matches;
    const availW = stage ? stage.clientWidth : this.canvas.getBoundingClientRect().width;
    const availH = narrow || !stage ? window.innerHeight * 0.8 : stage.clientHeight;
    const b = this.bounds();
    const along = b.xmax - b.xmin;
    const across = b.ymax - b.ymin;
    const aspect = this.orientation === "right" ? across / along : along / across;
    // Fit the width and the height of the room, whichever is tighter.
    const w = Math.max(200, Math.min(availW, Math.max(200, availH) / aspect));
    const h = Math.round(w * aspect);
    this.canvas.style.width = `${Math.round(w)}px`;
    this.canvas.style.height = `${h}px`;
    this.canvas.width = Math.round(w * dpr);
    this.canvas.height = Math.round(h * dpr);
    this.scale = (this.orientation === "right" ? w / along : w / across) * dpr;
  }

  /** Field (x, y) in metres to canvas pixels. */
  toScreen(x, y) {
    const b = this.bounds();
    const s = this.scale;
    if (this.orientation === "up") return [(b.ymax - y) * s, (b.xmax - x) * s];
    if (this.orientation === "down") return [(y - b.ymin) * s, (x - b.xmin) * s];
    return [(x - b.xmin) * s, (b.ymax - y) * s];
  }

  /** Screen angle of a field heading (canvas y grows downwards). */
  screenAngle(theta) {
    const [x0, y0] = this.toScreen(0, 0);
    const [x1, y1] = this.toScreen(Math.cos(theta), Math.sin(theta));
    return Math.atan2(y1 - y0, x1 - x0);
  }

  line(points, color, width) {
    const c = this.ctx;
    c.strokeStyle = color;
    c.lineWidth = width * this.scale;
    c.beginPath();
    points.forEach(([x, y], i) => {
      const [px, py] = this.toScreen(x, y);
      if (i === 0) c.moveTo(px, py);
      else c.lineTo(px, py);
    });
    c.stroke();
  }

  circle(x, y, r, fill, stroke = null, width = 0.02) {
    const c = this.ctx;
    const [px, py] = this.toScreen(x, y);
    c.beginPath();
    c.arc(px, py, r * this.scale, 0, 2 * Math.PI);
    if (fill) {
      c.fillStyle = fill;
      c.fill();
    }
    if (stroke) {
      c.strokeStyle = stroke;
      c.lineWidth = width * this.scale;
      c.stroke();
    }
  }

  drawField() {
    const g = this.g;
    const c = this.ctx;
    c.fillStyle = COLORS.grass;
    c.fillRect(0, 0, this.canvas.width, this.canvas.height);
    const gx = g.goal_line_x;
    const hw = g.field_width / 2;
    const bw = g.penalty_area_width / 2;
    const lw = 0.05;
    this.line([[gx, -hw], [gx, hw]], COLORS.line, lw);
    this.line([[gx, -bw], [g.box_x_min, -bw], [g.box_x_min, bw], [gx, bw]], COLORS.line, lw);
    const mx = g.penalty_mark_x;
    this.line([[mx - 0.05, 0], [mx + 0.05, 0]], COLORS.line, 0.03);
    this.line([[mx, -0.05], [mx, 0.05]], COLORS.line, 0.03);
    // Keeper's line of motion, faint.
    this.line([[g.keeper_line_x, -bw], [g.keeper_line_x, bw]], "rgba(255,255,255,0.18)", 0.015);
    // Goal: net behind the line, posts on it.
    const off = g.goal_width / 2 + g.post_radius;
    const back = gx + g.goal_depth;
    c.fillStyle = "rgba(255,255,255,0.08)";
    const [ax, ay] = this.toScreen(gx, off);
    const [bx, by] = this.toScreen(back, -off);
    c.fillRect(Math.min(ax, bx), Math.min(ay, by), Math.abs(bx - ax), Math.abs(by - ay));
    this.line([[gx, off], [back, off], [back, -off], [gx, -off]], COLORS.net, 0.03);
    for (const y of [off, -off]) this.circle(gx, y, g.post_radius, COLORS.post);
  }

  drawRobot(pose, color, label, dive = 0) {
    const g = this.g;
    const c = this.ctx;
    const r = g.robot_radius;
    this.circle(pose.x, pose.y, r, color, "rgba(0,0,0,0.55)", 0.015);
    // Heading: a wedge from the centre to the front edge.
    const hx = pose.x + Math.cos(pose.theta) * r * 1.5;
    const hy = pose.y + Math.sin(pose.theta) * r * 1.5;
    this.line([[pose.x, pose.y], [hx, hy]], "#ffffff", 0.03);
    if (dive) {
      // The dive leg lies along the keeper's own left (+1) or right (-1).
      const a = pose.theta + (dive > 0 ? Math.PI / 2 : -Math.PI / 2);
      const reach = r + g.dive_reach;
      this.line(
        [[pose.x, pose.y], [pose.x + Math.cos(a) * reach, pose.y + Math.sin(a) * reach]],
        color,
        0.07,
      );
    }
    const [px, py] = this.toScreen(pose.x, pose.y);
    c.fillStyle = "#ffffff";
    c.font = `${Math.round(0.085 * this.scale)}px system-ui, sans-serif`;
    c.textAlign = "center";
    // Below the robot: the ball sits in front of the striker at the start.
    c.textBaseline = "top";
    c.fillText(label, px, py + r * this.scale + 0.03 * this.scale);
  }

  drawBlocking(state) {
    const g = this.g;
    const p = blockingPoint(state.striker, g.keeper_line_x);
    if (!p) return;
    this.line([[state.striker.x, state.striker.y], [p.x, p.y]], "rgba(255,214,0,0.55)", 0.012);
    this.line([[state.keeper.x, state.keeper.y], [p.x, p.y]], COLORS.blocking, 0.02);
    this.circle(p.x, p.y, 0.035, COLORS.blocking);
  }

  /** Draw one state (as in the protocol's `state` message); null draws the empty field. */
  draw(state, labels = { striker: "striker", keeper: "keeper" }) {
    this.drawField();
    if (!state) return;
    if (this.showBlocking) this.drawBlocking(state);
    this.circle(state.ball.x, state.ball.y, Math.max(this.g.ball_radius, 0.04), COLORS.ball, "#000", 0.01);
    this.drawRobot(state.keeper, COLORS.keeper, labels.keeper, state.keeper_dive || 0);
    this.drawRobot(state.striker, COLORS.striker, labels.striker);
  }
}
