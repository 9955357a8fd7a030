// Line charts in plain SVG, in the manner of the paper's fig. 3: one generation axis, several
// series, vertical markers for stage changes and live parameter changes. Points arrive in
// batches (the run page's event stream) and the chart redraws whole: 10,000 points are one
// polyline per series, cheap to rebuild. Hovering shows the generation under the pointer and
// every series' value there.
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

  add(points) { this.points = this.points.concat(points); this.draw(); }

  /** markers: [{x, label, color, dash}] */
  setMarkers(markers) { this.marks = markers; this.draw(); }

  draw() {
    const root = this.root, pts = this.points;
    root.replaceChildren();
    root.setAttribute("data-points", pts.length);
    root.append(text(M.left, 16, this.title, {class: "chart-title"}));
    // loops, not Math.min(...array): a million generations would overflow the call stack
    let x0 = Infinity, x1 = -Infinity, y0 = 0, y1 = -Infinity;
    for (const p of pts) {
      x0 = Math.min(x0, p[0]);
      x1 = Math.max(x1, p[0]);
      for (const s of this.series) {
        const y = p[s.index];
        if (Number.isFinite(y)) { y0 = Math.min(y0, y); y1 = Math.max(y1, y); }
      }
    }
    if (!pts.length) { x0 = 0; x1 = 1; }
    if (x1 <= x0) x1 = x0 + 1;
    if (!(y1 > y0)) y1 = y0 + 1;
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
    for (const s of this.series) {
      const line = thin(pts.filter((p) => Number.isFinite(p[s.index]))
        .map((p) => [sx(p[0]), sy(p[s.index])]))
        .map(([x, y]) => `${x.toFixed(1)},${y.toFixed(1)}`).join(" ");
      root.append(svg("polyline", {points: line, fill: "none", stroke: s.color,
                                   "stroke-width": 1.6, "stroke-dasharray": s.dash || "",
                                   class: "series"}));
    }
    this.legend();
    this.hover(sx, x0, x1);
  }

  /** A transparent layer over the plot: the pointer's generation and its values. */
  hover(sx, x0, x1) {
    const pw = W - M.left - M.right, ph = H - M.top - M.bottom;
    const area = svg("rect", {x: M.left, y: M.top, width: pw, height: ph, fill: "transparent",
                              class: "hover-area"});
    const line = svg("line", {y1: M.top, y2: H - M.bottom, class: "hover-line", visibility: "hidden"});
    const label = svg("text", {y: M.top + 10, class: "hover-text", visibility: "hidden"});
    area.addEventListener("mousemove", (e) => {
      if (!this.points.length) return;
      const at = new DOMPoint(e.clientX, e.clientY).matrixTransform(this.root.getScreenCTM().inverse());
      const p = nearest(this.points, x0 + (at.x - M.left) / pw * (x1 - x0));
      const x = sx(p[0]);
      const values = this.series.map((s) => `${s.label} ${Number.isFinite(p[s.index]) ? +p[s.index].toPrecision(5) : "—"}`);
      label.textContent = `generation ${p[0]}: ${values.join(", ")}`;
      label.setAttribute("x", x < M.left + pw / 2 ? x + 4 : x - 4);
      label.setAttribute("text-anchor", x < M.left + pw / 2 ? "start" : "end");
      line.setAttribute("x1", x);
      line.setAttribute("x2", x);
      line.setAttribute("visibility", "visible");
      label.setAttribute("visibility", "visible");
      this.root.dataset.hover = label.textContent;
    });
    area.addEventListener("mouseleave", () => {
      line.setAttribute("visibility", "hidden");
      label.setAttribute("visibility", "hidden");
    });
    this.root.append(line, label, area);
  }

  /** In the top margin, beside the title: it never hides a curve. */
  legend() {
    let x = M.left + 7 * this.title.length + 16;
    for (const s of this.series) {
      this.root.append(svg("line", {x1: x, x2: x + 18, y1: 12, y2: 12, stroke: s.color,
                                    "stroke-width": 2, "stroke-dasharray": s.dash || ""}));
      this.root.append(text(x + 22, 16, s.label, {class: "chart-legend"}));
      x += 30 + 5.6 * s.label.length;
    }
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

/** Screen points of a line, at most first, lowest, highest and last per pixel column: the
 * same picture as every point, with a few thousand vertices however long the run. */
function thin(xy) {
  if (xy.length < 2000) return xy;
  const out = [];
  let column = null, bucket = [];
  const flush = () => {
    if (!bucket.length) return;
    const lo = bucket.reduce((a, b) => (b[1] < a[1] ? b : a));
    const hi = bucket.reduce((a, b) => (b[1] > a[1] ? b : a));
    const keep = [bucket[0], lo, hi, bucket[bucket.length - 1]].sort((a, b) => a[0] - b[0]);
    out.push(...keep.filter((p, i) => i === 0 || p !== keep[i - 1]));
  };
  for (const p of xy) {
    const c = Math.floor(p[0]);
    if (c !== column) { flush(); column = c; bucket = []; }
    bucket.push(p);
  }
  flush();
  return out;
}

/** The point whose generation is nearest ``g`` (points are in generation order). */
function nearest(points, g) {
  let lo = 0, hi = points.length - 1;
  while (lo < hi) {
    const mid = (lo + hi) >> 1;
    if (points[mid][0] < g) lo = mid + 1; else hi = mid;
  }
  return lo > 0 && g - points[lo - 1][0] < points[lo][0] - g ? points[lo - 1] : points[lo];
}

function text(x, y, content, attrs = {}) {
  const node = svg("text", {x, y, ...attrs});
  node.textContent = content;
  return node;
}
