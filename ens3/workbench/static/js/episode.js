// One episode, animated: the arena with the robot, its IR rays, the lamps and the wheel paths
// (the paper's fig. 4b) above; under it, scrubbable with the animation, every input, every
// neuron's activity and the two motor outputs over time (the paper's activity view), and the
// fitness so far. The data are an `ens3.trace/1` trace (ens3/worker/robot/tracejson.py), fresh from
// the server's episode loop or stored in the database.
import {el} from "./util.js";

const LEFT = "#1f77b4", RIGHT = "#d62728", WALL = "#333", STATIC = "#8c8c8c", MOVABLE = "#d9a441";
const ROW = 11, LABEL = 64;

export class EpisodeView {
  constructor(container, data) {
    this.data = data;
    this.container = container;
    this.trace = data.trace;
    this.T = this.trace.steps;
    this.t = 0;
    this.playing = false;
    this.speed = 50;  // steps per second
    this.wheels = this.trace.pose ? wheelPaths(this.trace.pose, data.robot.wheel_base) : null;
    this.arena = el("canvas", {id: "arena", width: 560, height: 560, role: "img",
                               "aria-label": "the arena: robot, sensor rays and wheel paths"});
    this.activity = el("canvas", {id: "activity", width: 900, height: 10, role: "img",
                                  "aria-label": "inputs, neuron activities and motor outputs over time"});
    this.slider = el("input", {type: "range", min: 0, max: Math.max(0, this.T - 1), value: 0,
                               id: "scrub", "aria-label": "step",
                               oninput: (e) => this.seek(Number(e.target.value))});
    this.playButton = el("button", {id: "play", onclick: () => this.toggle()}, "▶ play");
    const speed = el("select", {id: "speed", "aria-label": "speed",
                                onchange: (e) => { this.speed = Number(e.target.value); }},
      [10, 50, 200, 1000].map((v) => el("option", {value: v, selected: v === 50}, `${v} steps/s`)));
    this.readout = el("span", {id: "step-readout", class: "big"});
    this.values = el("div", {id: "values", class: "muted"});
    const ending = data.bumped ? "bumped" : "survived";
    const final = data.fitness === null || data.fitness === undefined ? "—" : data.fitness.toFixed(2);
    this.summary = el("p", {}, `${this.T} steps, ${ending}, fitness `,
      el("b", {id: "episode-fitness", "data-fitness": data.fitness ?? ""}, final),
      data.trace.pose ? "" : " — no pose in this trace (a real robot is not tracked): the arena shows the world only");
    container.replaceChildren(el("div", {class: "thinking"},
      el("div", {}, this.arena, this.summary),
      el("div", {}, el("div", {class: "controls"}, this.playButton, speed, this.readout),
        el("div", {class: "controls"}, this.slider), this.activity, this.values)));
    this.activity.addEventListener("click", (e) => {
      const box = this.activity.getBoundingClientRect();
      const x = (e.clientX - box.left) / box.width * this.activity.width - LABEL;
      this.seek(Math.round(x / (this.activity.width - LABEL) * (this.T - 1)));
    });
    this.heat = this.heatmap();
    this.seek(this.T - 1);
  }

  toggle() {
    this.playing = !this.playing;
    this.playButton.textContent = this.playing ? "❚❚ pause" : "▶ play";
    if (!this.playing) return;
    if (this.t >= this.T - 1) this.seek(0);
    let last = performance.now(), carry = 0;
    const tick = (now) => {
      if (!this.playing) return;
      carry += (now - last) / 1000 * this.speed;
      last = now;
      const steps = Math.floor(carry);
      carry -= steps;
      if (steps) this.seek(Math.min(this.T - 1, this.t + steps));
      if (this.t >= this.T - 1) {
        this.toggle();
        this.container.dataset.played = String(Number(this.container.dataset.played || 0) + 1);
        return;
      }
      requestAnimationFrame(tick);
    };
    requestAnimationFrame(tick);
  }

  seek(t) {
    this.t = Math.max(0, Math.min(this.T - 1, t));
    this.slider.value = this.t;
    this.drawArena();
    this.drawActivity();
    const so = this.data.fitness_so_far;
    const now = so ? so[this.t] : null;
    this.readout.replaceChildren(`step ${this.t + 1} of ${this.T}`,
      so ? el("span", {id: "fitness-now"}, ` · fitness so far ${now.toFixed(2)}`) : "");
    this.showValues();
  }

  showValues() {
    const tr = this.trace, t = this.t, f = (v) => (v === null ? "—" : v.toFixed(3));
    const acts = tr.neuron_ids.map((id, k) => `${id}: ${f(tr.activity[t][k])}`).join("  ");
    this.values.replaceChildren(
      el("div", {}, "inputs ", tr.inputs[t].map(f).join(" ")),
      el("div", {}, "activities ", acts),
      el("div", {}, `motors left ${f(tr.outputs[t][0])}  right ${f(tr.outputs[t][1])}`));
  }

  drawArena() {
    const c = this.arena, g = c.getContext("2d"), w = this.data.world;
    const aw = w ? w.arena.width : 1000, ah = w ? w.arena.height : 1000;
    const s = Math.min((c.width - 20) / aw, (c.height - 20) / ah);
    const X = (x) => 10 + x * s, Y = (y) => c.height - 10 - y * s;
    g.setTransform(1, 0, 0, 1, 0, 0);
    g.fillStyle = "white";
    g.fillRect(0, 0, c.width, c.height);
    if (w) drawWorld(g, w, X, Y, s, this.data.robot.light_range);
    if (!this.trace.pose) return;
    for (const [path, color] of [[this.wheels.left, LEFT], [this.wheels.right, RIGHT]]) {
      g.strokeStyle = color;
      g.lineWidth = 1.2;
      g.beginPath();
      for (let k = 0; k <= this.t; k++) {
        const [x, y] = path[k];
        k ? g.lineTo(X(x), Y(y)) : g.moveTo(X(x), Y(y));
      }
      g.stroke();
      g.fillStyle = color;
      g.beginPath();
      g.arc(X(path[0][0]), Y(path[0][1]), 3, 0, 2 * Math.PI);
      g.fill();
    }
    this.drawRobot(g, X, Y, s);
  }

  drawRobot(g, X, Y, s) {
    const [x, y, th] = this.trace.pose[this.t], r = this.data.robot;
    const prox = this.trace.proximity[this.t];
    r.ir_layout.forEach(([sx, sy, heading], i) => {
      const px = x + sx * Math.cos(th) - sy * Math.sin(th);
      const py = y + sx * Math.sin(th) + sy * Math.cos(th);
      const level = Math.max(0, Math.min(1, (prox[i] ?? 0) / r.ir_max));
      g.strokeStyle = `rgba(230, 81, 0, ${0.25 + 0.75 * level})`;
      g.lineWidth = 1 + 2 * level;
      for (const off of r.ir_rays) {
        const a = th + (heading + off) * Math.PI / 180;
        g.beginPath();
        g.moveTo(X(px), Y(py));
        g.lineTo(X(px + r.ir_range * Math.cos(a)), Y(py + r.ir_range * Math.sin(a)));
        g.stroke();
      }
    });
    g.fillStyle = "rgba(38, 50, 56, 0.85)";
    g.beginPath();
    g.arc(X(x), Y(y), r.radius * s, 0, 2 * Math.PI);
    g.fill();
    g.strokeStyle = "white";
    g.lineWidth = 2;
    g.beginPath();
    g.moveTo(X(x), Y(y));
    g.lineTo(X(x + r.radius * Math.cos(th)), Y(y + r.radius * Math.sin(th)));
    g.stroke();
  }

  /** Rows of the activity view: [label, value at step k in [-1, 1]]. */
  rows() {
    const tr = this.trace, rows = [];
    for (let i = 0; i < tr.n_inputs; i++) rows.push([`in ${i}`, (k) => tr.inputs[k][i]]);
    tr.neuron_ids.forEach((id, j) => rows.push([`a ${id}`, (k) => Math.tanh(tr.activity[k][j])]));
    rows.push(["out L", (k) => tr.outputs[k][0]], ["out R", (k) => tr.outputs[k][1]]);
    return rows;
  }

  heatmap() {
    const rows = this.rows(), c = this.activity, width = c.width - LABEL;
    const fit = this.data.fitness_so_far;
    c.height = rows.length * ROW + (fit ? 40 : 0) + 4;
    const img = document.createElement("canvas");
    img.width = c.width;
    img.height = c.height;
    const g = img.getContext("2d");
    g.fillStyle = "white";
    g.fillRect(0, 0, img.width, img.height);
    g.font = "10px sans-serif";
    rows.forEach(([label, value], r) => {
      g.fillStyle = "#333";
      g.fillText(label, 2, r * ROW + 9);
      for (let px = 0; px < width; px++) {
        const k = Math.min(this.T - 1, Math.floor(px / width * this.T));
        g.fillStyle = colour(value(k));
        g.fillRect(LABEL + px, r * ROW, 1, ROW - 1);
      }
    });
    if (fit) {
      const top = rows.length * ROW + 4, h = 34, hi = fit.reduce((m, v) => Math.max(m, Math.abs(v)), 1e-9);
      g.fillStyle = "#333";
      g.fillText("fitness", 2, top + 20);
      g.strokeStyle = "#2c7a3f";
      g.beginPath();
      for (let px = 0; px < width; px++) {
        const k = Math.min(this.T - 1, Math.floor(px / width * this.T));
        const y = top + h - fit[k] / hi * h;
        px ? g.lineTo(LABEL + px, y) : g.moveTo(LABEL + px, y);
      }
      g.stroke();
    }
    return img;
  }

  drawActivity() {
    const c = this.activity, g = c.getContext("2d");
    g.drawImage(this.heat, 0, 0);
    const x = LABEL + (this.t + 0.5) / this.T * (c.width - LABEL);
    g.strokeStyle = "#000";
    g.lineWidth = 1.5;
    g.beginPath();
    g.moveTo(x, 0);
    g.lineTo(x, c.height);
    g.stroke();
  }
}

/** Diverging: blue (−1) through white (0) to red (+1); grey for a missing value. */
function colour(v) {
  if (v === null || Number.isNaN(v)) return "#ccc";
  const a = Math.max(-1, Math.min(1, v));
  const [r, g, b] = a >= 0 ? [192, 57, 43] : [31, 95, 168];
  const m = Math.abs(a);
  return `rgb(${Math.round(255 + (r - 255) * m)},${Math.round(255 + (g - 255) * m)},${Math.round(255 + (b - 255) * m)})`;
}

function wheelPaths(pose, base) {
  const half = base / 2, left = [], right = [];
  for (const [x, y, th] of pose) {
    const dx = -half * Math.sin(th), dy = half * Math.cos(th);
    left.push([x + dx, y + dy]);
    right.push([x - dx, y - dy]);
  }
  return {left, right};
}

function drawWorld(g, w, X, Y, s, lightRange) {
  for (const lamp of w.lights || []) {
    g.fillStyle = "rgba(242, 194, 0, 0.13)";
    g.beginPath();
    g.arc(X(lamp.position[0]), Y(lamp.position[1]), lightRange * s, 0, 2 * Math.PI);
    g.fill();
  }
  g.strokeStyle = WALL;
  g.lineWidth = 3;
  g.strokeRect(X(0), Y(w.arena.height), w.arena.width * s, w.arena.height * s);
  g.lineWidth = Math.max(2, (w.wall_thickness || 10) * s);
  for (const wall of w.walls || []) {
    g.beginPath();
    g.moveTo(X(wall.from[0]), Y(wall.from[1]));
    g.lineTo(X(wall.to[0]), Y(wall.to[1]));
    g.stroke();
  }
  g.lineWidth = 1;
  for (const b of w.boxes || []) {
    const a = (b.angle || 0) * Math.PI / 180, c = Math.cos(a), sn = Math.sin(a);
    const [hw, hh] = [b.size[0] / 2, b.size[1] / 2];
    g.fillStyle = b.movable ? MOVABLE : STATIC;
    g.beginPath();
    [[-hw, -hh], [hw, -hh], [hw, hh], [-hw, hh]].forEach(([x, y], k) => {
      const px = X(b.center[0] + c * x - sn * y), py = Y(b.center[1] + sn * x + c * y);
      k ? g.lineTo(px, py) : g.moveTo(px, py);
    });
    g.closePath();
    g.fill();
    g.stroke();
  }
  for (const cy of w.cylinders || []) {
    g.fillStyle = cy.movable ? MOVABLE : STATIC;
    g.beginPath();
    g.arc(X(cy.center[0]), Y(cy.center[1]), cy.radius * s, 0, 2 * Math.PI);
    g.fill();
    g.stroke();
  }
  for (const lamp of w.lights || []) star(g, X(lamp.position[0]), Y(lamp.position[1]), 9);
}

function star(g, x, y, r) {
  g.fillStyle = "#f2c200";
  g.strokeStyle = "#7a6100";
  g.lineWidth = 1;
  g.beginPath();
  for (let k = 0; k < 10; k++) {
    const a = -Math.PI / 2 + k * Math.PI / 5, rr = k % 2 ? r * 0.45 : r;
    const px = x + rr * Math.cos(a), py = y + rr * Math.sin(a);
    k ? g.lineTo(px, py) : g.moveTo(px, py);
  }
  g.closePath();
  g.fill();
  g.stroke();
}
