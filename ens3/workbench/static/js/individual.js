// The individual page: the network editor, the robot thinking, ancestry and lesions.
import {EpisodeView} from "./episode.js";
import {NetEditor} from "./netsvg.js";
import {api, el, fmt, pathIds, showError, table} from "./util.js";

const {db, run, number} = pathIds();
const $ = (id) => document.getElementById(id);
let editor, data, edited = false, savedPath = null, worldFile = null, lastEpisode = null;

function markEdited() {
  edited = JSON.stringify(editor.genome) !== JSON.stringify(data.view.genome);
  $("edit-state").className = edited ? "" : "muted";
  $("edit-state").textContent = edited ? "edited (not saved)" : "unchanged (as stored)";
}

function numberFrom(input, what) {
  const v = Number(input.value);
  if (input.value.trim() === "" || !Number.isFinite(v)) throw new Error(`ens3: error: ${what}: ${JSON.stringify(input.value)} is not a number`);
  return v;
}

function panelError(err) {
  $("selection").append(el("p", {class: "error"}, err.message));
}

function announce(text) { $("announce").textContent = text; }

/** Enter in a field presses its button; Escape goes back to the synapse or neuron. */
function fieldKeys(input, button, sel) {
  input.addEventListener("keydown", (e) => {
    if (e.key === "Enter") { e.preventDefault(); button.click(); }
    else if (e.key === "Escape") { e.preventDefault(); editor.focus(sel); }
  });
}

function showSelection(sel, byKeyboard = false) {
  const panel = $("selection");
  panel.className = "";
  if (!sel) { panel.replaceChildren("nothing selected"); return; }
  let input;
  if (sel.kind === "synapse") {
    const s = editor.synapse(sel.edge);
    input = el("input", {type: "number", step: "0.01", id: "weight", value: s.weight});
    const set = el("button", {id: "set-weight", onclick: () => {
      try {
        editor.setWeight(sel.edge, numberFrom(input, "weight")); markEdited(); showSelection(sel);
        announce(`synapse ${s.source} to ${s.target}: weight ${s.weight}`);
        editor.focus(sel);
      } catch (err) { panelError(err); } }}, "set weight");
    fieldKeys(input, set, sel);
    panel.replaceChildren(el("b", {}, `synapse ${s.source}->${s.target}`),
      el("label", {}, "weight ", input),
      el("div", {class: "controls"}, set,
        el("button", {id: "delete-synapse", onclick: () => {
          editor.deleteSynapse(sel.edge); deleted(sel.edge); editor.focus(sel); }}, "delete synapse")));
  } else {
    const n = editor.genome.neurons.find((x) => x.id === sel.id);
    input = el("input", {type: "number", step: "0.01", id: "bias", value: n.bias ?? 0});
    const set = el("button", {id: "set-bias", onclick: () => {
      try {
        editor.setBias(sel.id, numberFrom(input, "bias")); markEdited(); showSelection(sel);
        announce(`neuron ${n.id}: bias ${n.bias}`);
        editor.focus(sel);
      } catch (err) { panelError(err); } }}, "set bias");
    fieldKeys(input, set, sel);
    const kind = data.view.places[String(n.id)]?.kind;
    panel.replaceChildren(el("b", {}, `neuron ${n.id}`), el("label", {}, "bias ", input), set,
      kind === "hidden" ? el("button", {id: "delete-neuron", onclick: () => {
        editor.deleteNeuron(sel.id); deleted(null, sel.id); editor.focus(sel); }}, "delete neuron") : "");
  }
  if (byKeyboard) { input.focus(); input.select(); }
}

function deleted(edge, neuron = null) {
  markEdited();
  showSelection(null);
  announce(edge ? `synapse ${edge[0]} to ${edge[1]} deleted`
                : `neuron ${neuron} and its synapses deleted`);
}

function setupAdd(genome) {
  const ids = Object.keys(data.view.places).map(Number).sort((a, b) => a - b);
  $("add-source").replaceChildren(...ids.map((i) => el("option", {value: i}, String(i))));
  $("add-target").replaceChildren(...ids.filter((i) => i >= genome.inputs)
    .map((i) => el("option", {value: i}, String(i))));
  $("add").addEventListener("click", () => {
    try {
      editor.addSynapse(Number($("add-source").value), Number($("add-target").value),
                        numberFrom($("add-weight"), "weight"));
      markEdited();
      showSelection(editor.selected);
    } catch (err) { showSelection(null); panelError(err); }
  });
}

function setupSave() {
  $("save-name").value = `run${run}-${number}-edited.json`;
  $("save").addEventListener("click", async () => {
    const out = $("save-result");
    try {
      const reply = await api("/api/networks", {genome: editor.genome, name: $("save-name").value});
      out.replaceChildren(el("p", {class: "ok", id: "saved-path", role: "status"}, `saved: ${reply.path}`));
      savedPath = reply.path;
      showHint();
    } catch (err) { out.replaceChildren(el("p", {class: "error"}, err.message)); }
  });
  $("download").addEventListener("click", async () => {
    try {
      const reply = await api("/api/networks/validate", {genome: editor.genome, name: "x"});
      const blob = new Blob([JSON.stringify(reply.genome, null, 1) + "\n"], {type: "application/json"});
      const a = el("a", {href: URL.createObjectURL(blob), download: $("save-name").value});
      a.click();
      URL.revokeObjectURL(a.href);
    } catch (err) { $("save-result").replaceChildren(el("p", {class: "error"}, err.message)); }
  });
  $("reset").addEventListener("click", () => { editor.reset(); markEdited(); showSelection(null); });
}

function worldOptions(select, worlds) {
  select.replaceChildren(...worlds.options.map((w) =>
    el("option", {value: w.value, selected: w.value === worlds.default}, w.label)));
}

/** The command that gives the fitness shown: the saved file (or NET) in the world file
 * (a stored world, written out on request) or the built-in. */
function showHint() {
  const cli = $("think-cli"), e = lastEpisode;
  if (!e) return;
  const stored = e.world.startsWith("stage:");
  const world = stored ? (worldFile && worldFile.stage === e.world ? worldFile.path : "WORLD.toml") : e.world;
  cli.textContent = `ens3 evaluate ${savedPath ?? "NET"} --world ${world} --seed ${e.seed}` +
    (e.steps ? ` --steps ${e.steps}` : "") + (e.episode ? ` (episode ${e.episode})` : "");
  $("world-file").hidden = !stored || (worldFile && worldFile.stage === e.world);
}

async function writeWorld() {
  try {
    const stage = lastEpisode.world;
    const reply = await api(`/api/runs/${db}/${run}/worlds`, {stage: Number(stage.slice(6))});
    worldFile = {stage, path: reply.path};
    showHint();
  } catch (err) { $("think-result").className = "error"; $("think-result").textContent = err.message; }
}

async function think(event) {
  event.preventDefault();
  const out = $("think-result");
  out.className = "muted";
  out.textContent = "running…";
  const genome = $("think-net").value === "edited" ? editor.genome : data.view.genome;
  const steps = $("think-steps").value.trim();
  try {
    const body = {genome, world: $("think-world").value, db, run,
                  seed: numberFrom($("think-seed"), "seed"),
                  episode: numberFrom($("think-episode"), "episode")};
    if (steps) body.steps = numberFrom($("think-steps"), "steps");
    const episode = await api("/api/episode", body);
    new EpisodeView($("episode"), episode);
    out.className = "";
    out.textContent = `fitness ${episode.fitness.toFixed(2)}`;
    lastEpisode = body;
    showHint();
    document.body.dataset.episodes = String(Number(document.body.dataset.episodes || 0) + 1);
  } catch (err) { out.className = "error"; out.textContent = err.message; }
}

async function lesion(event) {
  event.preventDefault();
  const out = $("lesions");
  out.replaceChildren(el("p", {class: "muted"}, "running every lesion…"));
  try {
    const which = $("lesion-net").value;
    const genome = which === "edited" ? editor.genome : data.view.genome;
    const body = {genome, world: $("lesion-world").value, db, run,
      seed: numberFrom($("lesion-seed"), "seed"),
      episodes: numberFrom($("lesion-episodes"), "episodes")};
    if ($("lesion-steps").value.trim()) body.steps = numberFrom($("lesion-steps"), "steps");
    const reply = await api("/api/lesion", body);
    const n = reply.episodes;
    out.replaceChildren(el("p", {}, `the network ${which === "edited" ? "as edited" : "as stored"}, intact: fitness ${fmt(reply.intact.fitness)}, bumped ${reply.intact.bumped}/${n}`),
      table(["lesion", "weight", "new", "fitness", "Δ", "bumped"], reply.rows.map((r) =>
        [r.lesion, Number(r.weight.toFixed(3)), r.new_weight === null ? "removed" : Number(r.new_weight.toFixed(3)),
         Number(r.fitness.toFixed(2)), Number(r.delta.toFixed(2)), `${r.bumped}/${n}`]), {id: "lesion-table"}));
  } catch (err) { showError(out, err); }
}

function showAncestry(line, more) {
  $("ancestry").replaceChildren(more ? el("p", {class: "muted"},
    `the nearest ${line.length} individuals of the line; \`ens3 lineage DB ${number}\` shows all`) : "",
  table(["individual", "parent", "born", "lived", "best", "hidden",
    "synapses", "mutations"], line.map((s) => [
      el("a", {href: `/runs/${db}/${run}/individuals/${s.number}`}, String(s.number)),
      s.parent_number ?? "—", s.birth_generation,
      s.first_generation === null ? "—" : `${s.first_generation}–${s.last_generation}`,
      s.best_fitness === null ? "—" : Number(s.best_fitness.toFixed(2)), s.hidden, s.synapses,
      s.mutations.join(", ") || "—"]), {id: "ancestry-table"}));
}

try {
  data = await api(`/api/runs/${db}/${run}/individuals/${number}`);
  $("title").textContent = `individual ${number} of ${data.run.name} (run ${run})`;
  $("run-link").href = `/runs/${db}/${run}`;
  document.title = `ens3 — individual ${number}`;
  $("net").classList.remove("muted");
  editor = new NetEditor($("net"), data.view, showSelection, deleted);
  setupAdd(data.view.genome);
  setupSave();
  worldOptions($("think-world"), data.worlds);
  worldOptions($("lesion-world"), data.worlds);
  $("world-file").addEventListener("click", writeWorld);
  $("think-form").addEventListener("submit", think);
  $("lesion-form").addEventListener("submit", lesion);
  showAncestry(data.ancestry, data.ancestry_more);
  $("traces").replaceChildren(data.traces.length ? table(["job", "steps", "fitness"],
    data.traces.map((t) => [el("a", {href: `/runs/${db}/${run}/traces/${t.job_id}`}, String(t.job_id)),
      t.steps ?? "—", fmt(t.fitness)])) : el("p", {class: "muted"}, "none stored"));
  document.body.dataset.ready = "1";
} catch (err) { showError($("net"), err); }
