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

// The tab secret (ens3/workbench/login.py): handed to the tab by the login, kept in this
// origin's sessionStorage (another port is another origin: no other local server reads it) and
// sent with every API call; the HttpOnly cookie alone is no login. A tab opened without it
// asks the workbench's other open tabs (a BroadcastChannel is this origin's only), else logs in.
export const SESSION_KEY = "ens3-session";
export const CHANNEL = "ens3-workbench";
const channel = new BroadcastChannel(CHANNEL);
channel.addEventListener("message", (e) => {
  const mine = sessionStorage.getItem(SESSION_KEY);
  if (e.data?.ask && mine) channel.postMessage({secret: mine});
  else if (e.data?.login) sessionStorage.setItem(SESSION_KEY, e.data.login);  // a newer login
});

function toLogin() {
  location.replace(`/login?next=${encodeURIComponent(location.pathname)}`);
  return new Promise(() => {});  // the page is going away: nothing after this runs
}

async function askOtherTabs(ms = 400) {
  return new Promise((resolve) => {
    const ask = new BroadcastChannel(CHANNEL);
    const done = (secret) => { ask.close(); resolve(secret); };
    ask.addEventListener("message", (e) => { if (e.data?.secret) done(e.data.secret); });
    ask.postMessage({ask: true});
    setTimeout(() => done(null), ms);
  });
}

let asked = null;
async function secret() {
  const mine = sessionStorage.getItem(SESSION_KEY);
  if (mine) return mine;
  asked ??= askOtherTabs();
  const theirs = await asked;
  if (!theirs) return toLogin();
  sessionStorage.setItem(SESSION_KEY, theirs);
  return theirs;
}

/** A fetch of this workbench's API with the tab secret; a 401 goes to the login. */
export async function authFetch(path, init = {}) {
  const headers = {...(init.headers || {}), "X-Ens3-Session": await secret()};
  const response = await fetch(path, {...init, headers});
  if (response.status === 401) {
    sessionStorage.removeItem(SESSION_KEY);
    return toLogin();
  }
  return response;
}

/** GET or POST JSON; a server error throws an Error whose message is its one line. */
export async function api(path, body = undefined) {
  const init = body === undefined ? {} : {
    method: "POST", headers: {"Content-Type": "application/json"}, body: JSON.stringify(body),
  };
  const response = await authFetch(path, init);
  const data = await response.json().catch(() => ({error: `ens3: error: HTTP ${response.status}`}));
  if (!response.ok || data.error) throw new Error(data.error || `HTTP ${response.status}`);
  return data;
}

/** Server-sent events read with fetch (an EventSource cannot send the tab secret):
 * ``on[name](data)`` for each event; returns ``{close()}``. ``onEnd`` is called when the
 * stream ends or fails without being closed. */
export function events(path, on, onEnd = () => {}) {
  const stop = new AbortController();
  (async () => {
    const response = await authFetch(path, {signal: stop.signal});
    const reader = response.body.pipeThrough(new TextDecoderStream()).getReader();
    let buffer = "";
    for (;;) {
      const {value, done} = await reader.read();
      if (done) break;
      buffer += value;
      for (let cut = buffer.indexOf("\n\n"); cut >= 0; cut = buffer.indexOf("\n\n")) {
        const block = buffer.slice(0, cut);
        buffer = buffer.slice(cut + 2);
        let name = "message";
        const data = [];
        for (const line of block.split("\n")) {
          if (line.startsWith("event: ")) name = line.slice(7);
          else if (line.startsWith("data: ")) data.push(line.slice(6));
        }
        if (data.length && on[name]) on[name](data.join("\n"));
        if (stop.signal.aborted) return;
      }
    }
    onEnd();
  })().catch(() => { if (!stop.signal.aborted) onEnd(); });
  return {close: () => stop.abort()};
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
