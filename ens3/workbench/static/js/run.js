// The run page: fig. 3-style curves growing live (server-sent events), the population, the
// history of stages and parameter changes, the coordinator's live status and the steering form.
import {Chart} from "./chart.js";
import {api, el, events, fmt, pathIds, showError, table} from "./util.js";

const {db, run} = pathIds();
const base = `/api/runs/${db}/${run}`;
const $ = (id) => document.getElementById(id);
let fields = [];
const col = (name) => fields.indexOf(name);

const charts = {};

function makeCharts() {
  charts.fitness = new Chart($("fitness-chart"), {title: "fitness", series: [
    {label: "best", color: "#c0392b", index: col("best")},
    {label: "mean", color: "#555555", index: col("mean")}]});
  charts.size = new Chart($("size-chart"), {title: "network size", series: [
    {label: "synapses (best)", color: "#1f5fa8", index: col("best_synapses")},
    {label: "synapses (mean)", color: "#1f5fa8", index: col("mean_synapses"), dash: "4 3"},
    {label: "hidden (best)", color: "#e67e22", index: col("best_hidden")},
    {label: "hidden (mean)", color: "#e67e22", index: col("mean_hidden"), dash: "4 3"}]});
  charts.fitness.root.id = "fitness-svg";
  charts.size.root.id = "size-svg";
}

function showRun(r) {
  $("title").textContent = `${r.name} (run ${r.id})`;
  document.title = `ens3 — ${r.name} run ${r.id}`;
  $("summary").classList.remove("muted");
  $("summary").replaceChildren(grid({},
    "status", el("b", {id: "run-status"}, r.status),
    "generation", el("span", {id: "run-generation"}, progress(r)),
    "world", r.world ?? "—", "seed", String(r.seed),
    "stages", (r.stages || []).join(" → ") || "—",
    "zenoh key", r.key ?? "—"));
  showKeys(r.params || {});
}

/** Where the run is, in words: "generation 12 of 40" while it runs, "finished after 40
 * generations" when it is done (generations count from 0). */
function progress(r) {
  const of = r.params?.generations ?? "?";
  if (r.generation === null || r.generation === undefined) return `none yet of ${of}`;
  if (r.status === "finished") return `finished after ${r.generation + 1} generations`;
  if (r.status === "running") return `generation ${r.generation} of ${of}`;
  return `${r.status} at generation ${r.generation} of ${of}`;
}

/** A two-column grid of label, value, label, value…: each cell its own element (bare text
 * nodes would merge into one grid cell). */
function grid(attrs, ...cells) {
  return el("div", {class: "status-grid", ...attrs},
    cells.map((c) => (c instanceof Node ? c : el("span", {}, c))));
}

function showPopulation(p) {
  $("population-title").textContent = `Population of generation ${p.generation}`;
  $("population").replaceChildren(table(
    ["#", "individual", "fitness", "hidden", "synapses", "parent", "born", "role"],
    p.members.map((m, k) => [k + 1,
      el("a", {href: `/runs/${db}/${run}/individuals/${m.number}`}, String(m.number)),
      m.fitness === null ? "—" : Number(m.fitness.toFixed(2)), m.hidden, m.synapses,
      m.parent_number ?? "—", m.birth_generation, m.role]), {id: "population-table"}));
}

function showHistory(stages, changes) {
  $("changes").replaceChildren(changes.length ? table(["from generation", "key", "old", "new", "at"],
    changes.map((c) => [c.generation, c.key, JSON.stringify(c.old), JSON.stringify(c.new),
      new Date(c.changed_at * 1000).toLocaleTimeString()]), {id: "changes-table"}) :
    el("p", {class: "muted", id: "changes-table"}, "none"));
  $("stages").replaceChildren(table(["from generation", "stage", "world"],
    stages.map((s) => [s.generation, s.stage, s.world])));
  const marks = stages.slice(1).map((s) => ({x: s.generation, label: s.world,
                                             color: "#2c7a3f", dash: "5 3"}))
    .concat(changes.map((c) => ({x: c.generation, label: c.key, color: "#8e44ad", dash: "2 2"})));
  charts.fitness.setMarkers(marks);
  charts.size.setMarkers(marks);
}

function showTraces(traces) {
  $("traces").replaceChildren(traces.length ? table(["job", "individual", "steps", "fitness", "on"],
    traces.map((t) => [el("a", {href: `/runs/${db}/${run}/traces/${t.job_id}`}, String(t.job_id)),
      t.number, t.steps ?? "—", t.fitness === null ? "—" : Number(t.fitness.toFixed(2)),
      t.target ?? "—"])) : el("p", {class: "muted"}, "none stored"));
}

function showStatus(data) {
  const live = $("live");
  if (data.error) { live.replaceChildren(el("p", {class: "error"}, data.error)); return; }
  const s = data.status;
  if (!s) { live.replaceChildren(el("p", {class: "muted"}, "no coordinator answers for this run")); return; }
  const counters = Object.entries(s.counters || {}).filter(([, v]) => v)
    .map(([k, v]) => `${k} ${v}`).join(", ") || "—";
  live.classList.remove("muted");
  live.replaceChildren(grid({id: "live-status"},
    "coordinator", `${s.status}, generation ${s.generation}, stage ${s.stage} (${s.world})`,
    "workers alive", el("span", {id: "live-workers"},
      `${Object.keys(s.workers || {}).length}: ${Object.keys(s.workers || {}).join(", ") || "—"}`),
    "jobs", el("span", {id: "live-jobs"},
      Object.entries(s.jobs || {}).map(([k, v]) => `${k} ${v}`).join(", ")),
    "counters", el("span", {id: "live-counters"}, counters)));
}

let shownKeys = "";  // the key table as last drawn: an update that changes nothing leaves it

function showKeys(params) {
  const rows = [];
  for (const section of ["variation", "selection", "task"]) {
    for (const [k, v] of Object.entries(params[section] || {})) {
      if (section === "task" && k === "kind") continue;
      rows.push([`${section}.${k}`, JSON.stringify(v)]);
    }
  }
  rows.push(["generations", JSON.stringify(params.generations)]);
  rows.push(["stage", JSON.stringify(params.stage ?? null)]);
  // every generation's update redraws the run; redrawing the rows would take the keyboard
  // focus from the row being read, so they are redrawn only when a value changed, and the
  // focus then goes back to the row of the same key
  const drawn = JSON.stringify(rows);
  if (drawn === shownKeys) return;
  shownKeys = drawn;
  const focused = document.activeElement?.closest?.(".keys tbody tr")?.dataset.key;
  $("keys").replaceChildren(el("table", {class: "keys"},
    el("thead", {}, el("tr", {}, el("th", {}, "key"), el("th", {}, "value"))),
    el("tbody", {}, rows.map(([k, v]) =>
      el("tr", {tabindex: 0, "data-key": k, "aria-label": `${k} = ${v}: Enter inserts it`,
                onclick: () => insertKey(k, v),
                onkeydown: (e) => { if (e.key === "Enter" || e.key === " ") { e.preventDefault(); insertKey(k, v); } }},
        el("td", {}, k), el("td", {}, v))))));
  if (focused) [...$("keys").querySelectorAll("tbody tr")].find((r) => r.dataset.key === focused)?.focus();
}

function insertKey(key, value) {
  const area = $("assignments");
  area.value = (area.value.trim() ? area.value.trim() + "\n" : "") + `${key}=${value}`;
  area.focus();
}

async function steer(event) {
  event.preventDefault();
  const lines = $("assignments").value.split("\n").map((l) => l.trim()).filter(Boolean);
  const out = $("steer-result");
  out.className = "";
  out.textContent = "sending…";
  try {
    const reply = await api(`${base}/steer`, {assignments: lines});
    out.className = "ok";
    out.textContent = Object.entries(reply.applied)
      .map(([k, v]) => `${k} = ${JSON.stringify(v)}  (from generation ${reply.generation})`)
      .join("\n");
  } catch (err) {
    out.className = "error";
    out.textContent = err.message;
  }
}

function listen(after) {
  let ended = false;
  const source = events(`${base}/events?after=${after}`, {
    update: (data) => {
      const u = JSON.parse(data);
      showRun(u.run);
      if (u.curve.length) {
        charts.fitness.add(u.curve);
        charts.size.add(u.curve);
        after = u.curve[u.curve.length - 1][0];
      }
      showPopulation(u.population);
      showHistory(u.stages, u.changes);
      document.body.dataset.updates = String(Number(document.body.dataset.updates || 0) + 1);
    },
    status: (data) => showStatus(JSON.parse(data)),
    end: () => {  // the run is not running: nothing more will come
      ended = true;
      source.close();
      document.body.dataset.streamEnded = "1";
    },
    fault: (data) => {  // the database failed under the server
      ended = true;
      source.close();
      showError($("summary"), new Error(JSON.parse(data).error));
    },
  }, () => { if (!ended) setTimeout(() => listen(after), 2000); });  // as an EventSource would
}

try {
  const data = await api(base);
  fields = data.fields;
  makeCharts();
  showRun(data.run);
  charts.fitness.add(data.curve);
  charts.size.add(data.curve);
  showPopulation(data.population);
  showHistory(data.stages, data.changes);
  showTraces(data.traces);
  if (!data.live) {
    $("live").textContent = "not connected (start with `ens3 ui DB --connect ENDPOINT`)";
    $("steer-send").disabled = true;
  }
  $("steer").addEventListener("submit", steer);
  const last = data.curve.length ? data.curve[data.curve.length - 1][0] : -1;
  listen(last);
  document.body.dataset.ready = "1";
} catch (err) { showError($("summary"), err); }
