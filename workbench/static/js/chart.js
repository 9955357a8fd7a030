// Line charts in plain SVG, in the manner of the paper's fig. 3: one generation axis, several
// series, vertical markers for stage changes and live parameter changes. Points arrive in
// batches (the run page's event stream) and the chart redraws whole: 10,000 points are one
// polyline per series, cheap to rebuild.
import {svg} from "./util.js";

const W = 640, H = 220, M = {left: 54, right: 12, top: 26, bottom: 30};

function niceTicks(lo, hi, count = 5) {
  if (!(hi > lo)) { hi = lo + 1; }
  const raw = (hi - lo) / count, mag = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 5, 10].map((m) => m * mag).find((s) => s >= raw);
  const ticks = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) ticks.push(v);
  return ticks;
}

export class Chart {
  /** series: [{label, color, index (column of a point row), dash?}] */
  constructor(container, {title, series, ylabel = ""}) {
    this.series = series;
    this.points = [];
    this.marks = [];
    this.title = title;
    this.ylabel = ylabel;
    this.root = svg("svg", {viewBox: `0 0 ${W} ${H}`, class: "chart", role: "img",
                            "aria-label": title, "data-points": 0});
    container.append(this.root);
  }

  add(points) { this.points.push(...points); this.draw(); }

  /** markers: [{x, label, color, dash}] */
  setMarkers(markers) { this.marks = markers; this.draw(); }

  draw() {
    const root = this.root, pts = this.points;
    root.replaceChildren();
    root.setAttribute("data-points", pts.length);
    root.append(text(M.left, 16, this.title, {class: "chart-title"}));
    const xs = pts.map((p) => p[0]);
    const ys = pts.flatMap((p) => this.series.map((s) => p[s.index])).filter(Number.isFinite);
    const x0 = xs.length ? Math.min(...xs) : 0, x1 = xs.length ? Math.max(...xs, x0 + 1) : 1;
    let y0 = ys.length ? Math.min(0, ...ys) : 0, y1 = ys.length ? Math.max(...ys) : 1;
    if (y1 <= y0) y1 = y0 + 1;
    const sx = (x) => M.left + (x - x0) / (x1 - x0) * (W - M.left - M.right);
    const sy = (y) => H - M.bottom - (y - y0) / (y1 - y0) * (H - M.top - M.bottom);
    this.axes(sx, sy, x0, x1, y0, y1);
    const stacked = new Map();  // markers at one generation: labels one under the other
    for (const m of this.marks) {
      if (m.x < x0 || m.x > x1) continue;
      const k = stacked.get(m.x) || 0;
      stacked.set(m.x, k + 1);
      root.append(svg("line", {x1: sx(m.x), x2: sx(m.x), y1: M.top, y2: H - M.bottom,
                               stroke: m.color, "stroke-dasharray": m.dash, "stroke-width": 1.2}));
      root.append(text(sx(m.x) + 3, M.top + 10 + 11 * k, m.label,
                       {fill: m.color, class: "chart-mark"}));
    }
    this.series.forEach((s, k) => {
      const line = pts.filter((p) => Number.isFinite(p[s.index]))
        .map((p) => `${sx(p[0]).toFixed(1)},${sy(p[s.index]).toFixed(1)}`).join(" ");
      root.append(svg("polyline", {points: line, fill: "none", stroke: s.color,
                                   "stroke-width": 1.6, "stroke-dasharray": s.dash || "",
                                   class: "series"}));
      const lx = W - M.right - 150, ly = M.top + 4 + 14 * k;
      root.append(svg("line", {x1: lx, x2: lx + 18, y1: ly, y2: ly, stroke: s.color,
                               "stroke-width": 2, "stroke-dasharray": s.dash || ""}));
      root.append(text(lx + 22, ly + 4, s.label, {class: "chart-legend"}));
    });
  }

  axes(sx, sy, x0, x1, y0, y1) {
    const root = this.root, bottom = H - M.bottom;
    root.append(svg("line", {x1: M.left, x2: W - M.right, y1: bottom, y2: bottom, class: "axis"}));
    root.append(svg("line", {x1: M.left, x2: M.left, y1: M.top, y2: bottom, class: "axis"}));
    for (const t of niceTicks(x0, x1, 6).filter((t) => Number.isInteger(t))) {
      root.append(svg("line", {x1: sx(t), x2: sx(t), y1: bottom, y2: bottom + 4, class: "axis"}));
      root.append(text(sx(t), bottom + 16, String(t), {"text-anchor": "middle", class: "tick"}));
    }
    for (const t of niceTicks(y0, y1, 4)) {
      root.append(svg("line", {x1: M.left, x2: W - M.right, y1: sy(t), y2: sy(t), class: "grid"}));
      root.append(text(M.left - 5, sy(t) + 4, String(+t.toPrecision(6)),
                       {"text-anchor": "end", class: "tick"}));
    }
    root.append(text(W / 2, H - 2, "generation", {"text-anchor": "middle", class: "tick"}));
  }
}

function text(x, y, content, attrs = {}) {
  const node = svg("text", {x, y, ...attrs});
  node.textContent = content;
  return node;
}
