// The answer to a login (ens3/workbench/loginpage.py): keep the tab secret in this origin's
// sessionStorage, tell the workbench's other open tabs (their cookie is now this login's), and
// go on to the page asked for, replacing this one (and the login URL) in the History.
import {CHANNEL, SESSION_KEY} from "./util.js";

const meta = (name) => document.querySelector(`meta[name="${name}"]`)?.content;
const secret = meta("ens3-session");
if (secret) {
  sessionStorage.setItem(SESSION_KEY, secret);
  new BroadcastChannel(CHANNEL).postMessage({login: secret});
  location.replace(meta("ens3-next") || "/");
}
