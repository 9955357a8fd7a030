// The runs list: every run of every database given to `ens3 ui`.
import {api, el, fmt, showError, table} from "./util.js";

const where = document.getElementById("runs");
try {
  const data = await api("/api/runs");
  const blocks = data.databases.map((db) => el("div", {},
    el("h3", {}, db.path),
    db.runs.length === 0 ? el("p", {class: "muted"}, "no run yet") :
    table(["run", "name", "status", "generation", "completed", "best fitness", "world", "seed"],
      db.runs.map((r) => [
        el("a", {href: `/runs/${db.db}/${r.id}`}, String(r.id)), r.name, r.status,
        r.generation ?? "—", r.completed, r.best === null ? "—" : Number(r.best.toFixed(2)),
        r.world ?? "—", r.seed]), {class: "runs"})));
  where.classList.remove("muted");
  where.replaceChildren(...(blocks.length ? blocks :
    [el("p", {class: "muted"}, "no database: start it as `ens3 ui runs/*.sqlite`")]));
  document.body.dataset.ready = "1";
} catch (err) { showError(where, err); }
