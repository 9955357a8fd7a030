// Small helpers shared by every page: DOM building, JSON calls, number formatting.

/** An element: el("td", {class: "num"}, "3.14", otherNode). */
export function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === null || v === undefined || v === false) continue;
    if (k.startsWith("on")) node.addEventListener(k.slice(2), v);
    else node.setAttribute(k, v === true ? "" : String(v));
  }
  for (const c of children.flat()) {
    if (c !== null && c !== undefined) node.append(c instanceof Node ? c : String(c));
  }
  return node;
}

/** An SVG element with attributes. */
export function svg(tag, attrs = {}) {
  const node = document.createElementNS("http://www.w3.org/2000/svg", tag);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, String(v));
  return node;
}

/** GET or POST JSON; a server error throws an Error whose message is its one line. */
export async function api(path, body = undefined) {
  const init = body === undefined ? {} : {
    method: "POST", headers: {"Content-Type": "application/json"}, body: JSON.stringify(body),
  };
  const response = await fetch(path, init);
  const data = await response.json().catch(() => ({error: `ens3: error: HTTP ${response.status}`}));
  if (!response.ok || data.error) throw new Error(data.error || `HTTP ${response.status}`);
  return data;
}

export function fmt(x, digits = 2) {
  if (x === null || x === undefined || Number.isNaN(x)) return "—";
  return typeof x === "number" ? x.toFixed(digits) : String(x);
}

/** Integers from the page's path: /runs/DB/RUN[/individuals/N | /traces/JOB]. */
export function pathIds() {
  const [, db, run, kind, id] = location.pathname.split("/").filter(Boolean);
  return {db: Number(db), run: Number(run),
          number: kind === "individuals" ? Number(id) : undefined,
          job: kind === "traces" ? Number(id) : undefined};
}

export function showError(where, err) {
  where.replaceChildren(el("p", {class: "error"}, err.message || String(err)));
}

/** A table from column titles and rows of cells (strings, numbers or nodes). */
export function table(columns, rows, attrs = {}) {
  return el("table", attrs,
    el("thead", {}, el("tr", {}, columns.map((c) => el("th", {}, c)))),
    el("tbody", {}, rows.map((r) => el("tr", {}, r.map((c) =>
      el("td", typeof c === "number" ? {class: "num"} : {}, c))))));
}
