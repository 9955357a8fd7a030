// The network as an interactive SVG, drawn like `ens3 plot net` (ens3/analysis/netdraw.py): inputs
// as squares in a row at the bottom, motor neurons on top, hidden neurons between; excitatory
// synapses red with an arrow, inhibitory blue with a bar, width by |w|, self-loops as loops.
// Positions come from the server (the same layout function as the PNGs). Clicking a synapse
// or a neuron selects it; the page's panel edits the selection through the methods below.
// Keyboard: every synapse and neuron is a focusable button (Tab, with a visible focus ring);
// Enter selects it and moves to its weight or bias field; Delete removes a focused synapse, or
// a hidden neuron with its synapses (inputs and motor neurons stay: the task needs them).
import {svg} from "./util.js";

const S = 64;            // pixels per layout unit (inputs are one unit apart)
const EXC = "#c0392b", INH = "#1f5fa8";
const FILL = {input: "#f4f4f4", hidden: "#ffffff", output: "#fff4d6"};

export class NetEditor {
  constructor(container, view, onSelect, onDelete = () => {}) {
    this.view = view;
    this.genome = structuredClone(view.genome);
    this.onSelect = onSelect;
    this.onDelete = onDelete;
    this.selected = null;  // {kind: "synapse", edge: [s, t]} | {kind: "neuron", id}
    const xs = Object.values(view.places).map((p) => p.x);
    const ys = Object.values(view.places).map((p) => p.y);
    this.box = {x0: Math.min(...xs) - 1.2, x1: Math.max(...xs) + 1.2,
                y0: Math.min(...ys) - 0.9, y1: Math.max(...ys) + 1.3};
    this.root = svg("svg", {viewBox: `0 0 ${(this.box.x1 - this.box.x0) * S} ${(this.box.y1 - this.box.y0) * S}`,
                            id: "net-svg", role: "group",
                            "aria-label": "network editor: Tab to a synapse or neuron, Enter to edit, Delete to remove a synapse"});
    container.replaceChildren(this.root);
    this.draw();
  }

  px(p) { return [(p.x - this.box.x0) * S, (this.box.y1 - p.y) * S]; }

  synapse(edge) {
    return this.genome.synapses.find((s) => s.source === edge[0] && s.target === edge[1]);
  }

  setWeight(edge, w) { this.synapse(edge).weight = w; this.draw(); }

  deleteSynapse(edge) {
    this.genome.synapses = this.genome.synapses.filter((s) => s !== this.synapse(edge));
    this.selected = null;
    this.draw();
  }

  addSynapse(source, target, weight) {
    for (const id of [source, target]) if (!this.has(id)) throw new Error(`ens3: error: neuron ${id} was removed`);
    if (this.synapse([source, target])) throw new Error(`synapse ${source}->${target} exists; select it to change its weight`);
    this.genome.synapses.push({source, target, weight});
    this.selected = {kind: "synapse", edge: [source, target]};
    this.draw();
  }

  /** Remove hidden neuron ``id`` and every synapse to or from it. */
  deleteNeuron(id) {
    this.genome.neurons = this.genome.neurons.filter((n) => n.id !== id);
    this.genome.synapses = this.genome.synapses.filter((s) => s.source !== id && s.target !== id);
    this.selected = null;
    this.draw();
  }

  has(id) { return id < this.genome.inputs || this.genome.neurons.some((n) => n.id === id); }

  setBias(id, bias) { this.genome.neurons.find((n) => n.id === id).bias = bias; this.draw(); }

  reset() { this.genome = structuredClone(this.view.genome); this.selected = null; this.draw(); }

  select(sel, byKeyboard = false) { this.selected = sel; this.draw(); this.onSelect(sel, byKeyboard); }

  draw() {
    const root = this.root, places = this.view.places;
    const focused = root.contains(document.activeElement) ? document.activeElement.dataset : null;
    root.replaceChildren(this.defs());
    const scale = this.genome.synapses.reduce((m, s) => Math.max(m, Math.abs(s.weight)), 1e-9);
    const pairs = new Set(this.genome.synapses.map((s) => `${s.source}->${s.target}`));
    const centre = (this.genome.inputs - 1) / 2;
    for (const s of this.genome.synapses) {
      const a = places[s.source], b = places[s.target];
      const d = s.source === s.target ? this.loopPath(a, centre)
        : this.arcPath(a, b, pairs.has(`${s.target}->${s.source}`) ? 0.22 : 0.06);
      const exc = s.weight >= 0, width = 0.9 + 3.9 * Math.abs(s.weight) / scale;
      const sel = this.selected?.kind === "synapse" && this.selected.edge[0] === s.source &&
                  this.selected.edge[1] === s.target;
      const g = svg("g", {class: "synapse" + (sel ? " selected" : ""),
                          "data-edge": `${s.source}->${s.target}`, "data-weight": s.weight,
                          tabindex: 0, role: "button", "aria-pressed": sel ? "true" : "false",
                          "aria-label": `synapse ${s.source} to ${s.target}, weight ${s.weight}`});
      g.append(svg("path", {d, fill: "none", stroke: "transparent", "stroke-width": 12}));
      g.append(svg("path", {d, fill: "none", stroke: exc ? EXC : INH, "stroke-width": width,
                            opacity: 0.85, "marker-end": `url(#${exc ? "arrow" : "bar"})`}));
      const title = svg("title");
      title.textContent = `${s.source}->${s.target}  w = ${s.weight}`;
      g.append(title);
      const edge = [s.source, s.target];
      g.addEventListener("click", () => this.select({kind: "synapse", edge}));
      g.addEventListener("keydown", (e) => {
        if (e.key === "Enter" || e.key === " ") { e.preventDefault(); this.select({kind: "synapse", edge}, true); }
        else if (e.key === "Delete" || e.key === "Backspace") { e.preventDefault(); this.deleteSynapse(edge); this.onDelete(edge); }
      });
      root.append(g);
    }
    for (const [id, p] of Object.entries(places)) {
      if (this.has(Number(id))) root.append(this.neuron(Number(id), p));
    }
    this.labels();
    if (focused) this.focus(focused.edge ? {kind: "synapse", edge: focused.edge.split("->").map(Number)}
                                         : {kind: "neuron", id: Number(focused.id)});
  }

  /** Give the keyboard focus to a synapse or neuron (after a redraw, or back from the panel);
   * a deleted synapse passes it to the next one, or to the drawing. */
  focus(sel) {
    const q = sel.kind === "synapse" ? `g.synapse[data-edge="${sel.edge[0]}->${sel.edge[1]}"]`
                                     : `g.neuron[data-id="${sel.id}"]`;
    (this.root.querySelector(q) || this.root.querySelector("g.synapse, g.neuron"))?.focus();
  }

  defs() {
    const defs = svg("defs");
    const arrow = svg("marker", {id: "arrow", viewBox: "0 0 10 10", refX: 9, refY: 5,
                                 markerWidth: 11, markerHeight: 11, orient: "auto-start-reverse",
                                 markerUnits: "userSpaceOnUse"});
    arrow.append(svg("path", {d: "M0,1 L10,5 L0,9 z", fill: EXC}));
    const bar = svg("marker", {id: "bar", viewBox: "0 0 4 12", refX: 3, refY: 6, markerWidth: 4,
                               markerHeight: 13, orient: "auto", markerUnits: "userSpaceOnUse"});
    bar.append(svg("rect", {x: 0, y: 0, width: 4, height: 12, fill: INH}));
    defs.append(arrow, bar);
    return defs;
  }

  /** A synapse a→b: a quadratic arc (as matplotlib's arc3), cut at both neurons' rims. */
  arcPath(a, b, rad) {
    const r = this.view.radius;
    const cx = (a.x + b.x) / 2 + rad * (b.y - a.y), cy = (a.y + b.y) / 2 - rad * (b.x - a.x);
    const start = toward(a, {x: cx, y: cy}, r), end = toward(b, {x: cx, y: cy}, r * 1.15);
    const [x0, y0] = this.px(start), [x1, y1] = this.px({x: cx, y: cy}), [x2, y2] = this.px(end);
    return `M${x0},${y0} Q${x1},${y1} ${x2},${y2}`;
  }

  /** A self-connection: a loop above a motor neuron, outward beside a hidden one. */
  loopPath(p, centre) {
    const r = this.view.radius;
    const ang = p.kind === "output" ? Math.PI / 2 : (p.x < centre ? Math.PI : 0);
    const at = (rr, a) => this.px({x: p.x + rr * Math.cos(a), y: p.y + rr * Math.sin(a)});
    const [x0, y0] = at(r, ang - 0.45), [x1, y1] = at(4.4 * r, ang - 0.85);
    const [x2, y2] = at(4.4 * r, ang + 0.85), [x3, y3] = at(r * 1.1, ang + 0.45);
    return `M${x0},${y0} C${x1},${y1} ${x2},${y2} ${x3},${y3}`;
  }

  neuron(id, p) {
    const [x, y] = this.px(p), r = this.view.radius * S;
    const sel = this.selected?.kind === "neuron" && this.selected.id === id;
    const bias = this.genome.neurons.find((n) => n.id === id)?.bias;
    const what = p.kind === "input" ? `input ${id} (no bias to edit)`
      : `${p.kind === "output" ? "motor" : "hidden"} neuron ${id}, bias ${bias ?? 0}`;
    const g = svg("g", {class: "neuron" + (sel ? " selected" : ""), "data-id": id,
                        "data-kind": p.kind, tabindex: 0, role: p.kind === "input" ? "img" : "button",
                        "aria-label": what});
    const shape = p.kind === "input"
      ? svg("rect", {x: x - r, y: y - r, width: 2 * r, height: 2 * r})
      : svg("circle", {cx: x, cy: y, r});
    shape.setAttribute("fill", FILL[p.kind]);
    shape.setAttribute("stroke", "#222");
    shape.setAttribute("stroke-width", p.kind === "output" ? 2 : 1.2);
    const label = svg("text", {x, y: y + 4, "text-anchor": "middle", "font-size": 12});
    label.textContent = String(id);
    const title = svg("title");
    title.textContent = p.kind === "input" ? `input ${id}` : `neuron ${id}  bias = ${bias}`;
    g.append(shape, label, title);
    if (p.kind !== "input") {
      g.addEventListener("click", () => this.select({kind: "neuron", id}));
      g.addEventListener("keydown", (e) => {
        if (e.key === "Enter" || e.key === " ") { e.preventDefault(); this.select({kind: "neuron", id}, true); }
        else if ((e.key === "Delete" || e.key === "Backspace") && p.kind === "hidden") {
          e.preventDefault();
          this.deleteNeuron(id);
          this.onDelete(null, id);
        }
      });
    }
    return g;
  }

  labels() {
    for (const [id, name] of Object.entries(this.view.motors)) {
      const p = this.view.places[id], side = name === "left" ? -1 : 1;
      const [x, y] = this.px({x: p.x + side * (this.view.radius + 0.15), y: p.y});
      const t = svg("text", {x, y: y + 4, "text-anchor": side < 0 ? "end" : "start",
                             "font-size": 11, fill: "#555"});
      t.textContent = `${name} motor`;
      this.root.append(t);
    }
    const m = this.genome.inputs, groups = [["proximity", 0, Math.min(m, 8)]];
    if (m >= 16) groups.push(["light", 8, 16]);
    for (const [name, lo, hi] of groups) {
      const [x, y] = this.px({x: (lo + hi - 1) / 2, y: -this.view.radius - 0.35});
      const t = svg("text", {x, y, "text-anchor": "middle", "font-size": 11, fill: "#333"});
      t.textContent = `${name} ${lo}–${hi - 1}`;
      this.root.append(t);
    }
  }
}

function toward(p, q, r) {
  const dx = q.x - p.x, dy = q.y - p.y, d = Math.hypot(dx, dy) || 1;
  return {x: p.x + dx / d * r, y: p.y + dy / d * r};
}
