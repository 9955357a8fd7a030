// A robot episode stored in the database (the traces table), replayed like a fresh one.
import {EpisodeView} from "./episode.js";
import {api, pathIds, showError} from "./util.js";

const {db, run, job} = pathIds();
const where = document.getElementById("episode");
try {
  const data = await api(`/api/runs/${db}/${run}/traces/${job}`);
  document.getElementById("run-link").href = `/runs/${db}/${run}`;
  document.getElementById("title").textContent = `job ${job}, individual ${data.number}`;
  document.getElementById("heading").textContent =
    `Stored episode: job ${job}, individual ${data.number} (${data.target ?? "?"})`;
  where.classList.remove("muted");
  new EpisodeView(where, data);
  document.body.dataset.ready = "1";
} catch (err) { showError(where, err); }
