// Slurry's job dashboard: the jobs with their live status and progress (each running job's
// event stream), a submission form for the bundled scenarios with `--set`-style overrides,
// cancelling, a finished job's files and viewer links, and sweeps with their plot and table.
// Everything it reads comes from this service's own API (/v1); it fetches nothing else.

const $ = (sel) => document.querySelector(sel);
const FINAL = new Set(["successful", "failed", "dismissed"]);
const TOKEN_KEY = "slurry-token";
const SWEEPS_KEY = "slurry-sweeps";

// ---- the token -------------------------------------------------------------------------------

// A token given in the page's fragment (`/#token=…`, never sent to the server) is kept for the
// browser tab's session, then removed from the address bar.
function takeTokenFromFragment() {
  const m = /(?:^#|&)token=([^&]+)/.exec(location.hash);
  if (m) {
    sessionStorage.setItem(TOKEN_KEY, decodeURIComponent(m[1]));
    history.replaceState(null, "", location.pathname + location.search);
  }
}

function authHeaders() {
  const t = sessionStorage.getItem(TOKEN_KEY);
  return t ? { Authorization: `Bearer ${t}` } : {};
}

async function api(path, opts = {}) {
  const headers = { ...authHeaders(), ...(opts.headers || {}) };
  return fetch(path, { ...opts, headers });
}

// The JSON of a response, or an Error carrying the RFC 9457 problem the API answered with.
async function json(resp) {
  const text = await resp.text();
  let body = null;
  try { body = text ? JSON.parse(text) : null; } catch { body = null; }
  if (!resp.ok) {
    const e = new Error(body?.detail || body?.title || `${resp.status} ${resp.statusText}`);
    e.problem = body;
    e.status = resp.status;
    throw e;
  }
  return body;
}

function setConnection(text, bad) {
  const c = $("#connection");
  c.textContent = text;
  c.className = bad ? "error" : "hint";
}

// ---- overrides, as the command line's --set and --vary read them ------------------------------

// A value as `--set` reads it: JSON, else the text as a string.
function parseValue(raw) {
  try { return JSON.parse(raw); } catch { return raw; }
}

// Applies `KEY=VALUE` to a scenario object: dotted keys, array indices, missing objects made;
// setting one of time.dt and time.tau removes the other (as `slurry run --set` does).
function applyOverride(doc, line) {
  const eq = line.indexOf("=");
  const key = eq < 0 ? "" : line.slice(0, eq).trim();
  if (!key) throw new Error(`override "${line}" is not of the form KEY=VALUE`);
  const value = parseValue(line.slice(eq + 1));
  const segs = key.split(".");
  let cur = doc;
  segs.forEach((seg, k) => {
    const last = k === segs.length - 1;
    if (Array.isArray(cur)) {
      const i = Number(seg);
      if (!Number.isInteger(i) || i < 0 || i >= cur.length) {
        throw new Error(`override "${key}": bad array index "${seg}" (length ${cur.length})`);
      }
      if (last) cur[i] = value; else cur = cur[i];
    } else if (cur !== null && typeof cur === "object") {
      if (last) {
        if (segs[k - 1] === "time" && (seg === "dt" || seg === "tau")) {
          delete cur[seg === "dt" ? "tau" : "dt"];
        }
        cur[seg] = value;
      } else {
        if (!(seg in cur)) cur[seg] = {};
        cur = cur[seg];
      }
    } else {
      throw new Error(`override "${key}": "${seg}" is not an object or array in the scenario`);
    }
  });
}

function lines(text) {
  return text.split("\n").map((l) => l.trim()).filter((l) => l && !l.startsWith("#"));
}

// `KEY=V1,V2,…` split at commas outside brackets, braces and quotes (as `--vary`).
function parseAxis(line) {
  const eq = line.indexOf("=");
  const key = eq < 0 ? "" : line.slice(0, eq).trim();
  if (!key) throw new Error(`"${line}" is not of the form KEY=V1,V2,…`);
  const values = [];
  let depth = 0, quoted = false, start = eq + 1;
  const raw = line + ",";
  for (let i = eq + 1; i < raw.length; i++) {
    const c = raw[i];
    if (quoted) { if (c === "\\") i++; else if (c === '"') quoted = false; continue; }
    if (c === '"') quoted = true;
    else if (c === "[" || c === "{") depth++;
    else if (c === "]" || c === "}") depth--;
    else if (c === "," && depth === 0) {
      const v = raw.slice(start, i).trim();
      if (v) values.push(parseValue(v));
      start = i + 1;
    }
  }
  if (!values.length) throw new Error(`"${key}" has no values`);
  return { key, values };
}

// ---- small DOM helpers -----------------------------------------------------------------------

function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === undefined || v === null) continue;
    if (k === "class") e.className = v; else if (k === "text") e.textContent = v; else e.setAttribute(k, v);
  }
  for (const c of children) if (c !== null && c !== undefined) e.append(c);
  return e;
}

// A problem's text, with each invalid field's JSON pointer, value and allowed range.
function showProblem(target, err) {
  target.replaceChildren(el("p", { class: "error", text: err.message }));
  const errors = err.problem?.errors;
  if (Array.isArray(errors) && errors.length) {
    const ul = el("ul", { class: "problems error" });
    for (const i of errors) {
      const parts = [i.pointer || "(document)", i.detail];
      if (i.value !== undefined && i.value !== null) parts.push(`value ${JSON.stringify(i.value)}`);
      if (i.allowed) parts.push(`allowed: ${i.allowed}`);
      ul.append(el("li", { text: parts.join(" — ") }));
    }
    target.append(ul);
  }
}

function seconds(s) {
  if (s === null || s === undefined || !Number.isFinite(s)) return "";
  if (s < 90) return `${s.toFixed(s < 10 ? 1 : 0)} s`;
  if (s < 5400) return `${(s / 60).toFixed(1)} min`;
  return `${(s / 3600).toFixed(1)} h`;
}

function when(rfc3339) {
  const d = new Date(rfc3339);
  return Number.isNaN(d.getTime()) ? rfc3339 : d.toLocaleString();
}

// ---- the jobs --------------------------------------------------------------------------------

const jobs = new Map(); // id → { info, row, stream (AbortController), last (event id), results }

function jobRow(id) {
  const cells = {
    id: el("td", { class: "id", title: id, text: id.slice(0, 8) }),
    name: el("td"),
    status: el("td"),
    progress: el("td", { class: "num" }),
    speed: el("td", { class: "num" }),
    created: el("td", { class: "num" }),
    files: el("td"),
    actions: el("td"),
  };
  const bar = el("progress", { max: "100", value: "0" });
  const label = el("span", { class: "hint" });
  cells.progress.append(bar, " ", label);
  const cancel = el("button", { class: "secondary cancel", type: "button", text: "Cancel" });
  cancel.addEventListener("click", () => cancelJob(id, cancel));
  cells.actions.append(cancel);
  const row = el("tr", { class: "job", "data-id": id }, ...Object.values(cells));
  return { row, cells, bar, label, cancel };
}

function renderJob(id) {
  const j = jobs.get(id);
  const { info, view } = j;
  view.cells.name.textContent = info.name || "";
  view.cells.status.textContent = info.status;
  view.cells.status.className = `status-${info.status}`;
  view.cells.status.title = info.message || "";
  if (info.message) {
    view.cells.status.append(el("div", { class: "hint", text: info.message }));
  }
  const pct = info.status === "successful" ? 100 : info.progress ?? 0;
  view.bar.value = pct;
  view.row.dataset.progress = String(pct);
  view.row.dataset.status = info.status;
  const p = j.live;
  const step = p ? `step ${p.step} of ${p.steps}` : "";
  const eta = p && !FINAL.has(info.status) && p.eta_s !== null && p.eta_s !== undefined
    ? ` · ${seconds(p.eta_s)} left` : "";
  view.label.textContent = `${pct} %${step ? " · " + step : ""}${eta}`;
  view.cells.speed.textContent = p?.mlups ? `${p.mlups.toFixed(0)} MLUPS` : "";
  view.cells.created.textContent = when(info.created);
  view.cancel.hidden = FINAL.has(info.status);
}

function renderFiles(id) {
  const j = jobs.get(id);
  const r = j.results;
  const cell = j.view.cells.files;
  cell.replaceChildren();
  if (!r) return;
  const v = r.viewer || {};
  if (v.url) {
    cell.append(el("a", { class: "download", href: v.url, download: `slurry-${id.slice(0, 8)}.mcap`, text: "run.mcap" }));
  }
  if (v.layout) {
    cell.append(el("a", { class: "layout", href: v.layout, download: `slurry-${id.slice(0, 8)}.layout.json`, text: "layout.json" }));
  }
  if (v.lichtblick) {
    cell.append(el("a", { class: "viewer", href: v.lichtblick, target: "_blank", rel: "noopener", text: "open in Lichtblick" }));
  }
  const s = r.summary;
  if (s && s.wall_time !== undefined) {
    cell.append(el("div", { class: "hint", text: `${s.steps} steps in ${seconds(s.wall_time)}, ${Math.round(s.mlups)} MLUPS` }));
  }
  if (!cell.childElementCount) cell.append(el("span", { class: "hint", text: "no files" }));
}

async function loadResults(id) {
  const j = jobs.get(id);
  if (!j || j.results || j.loadingResults) return;
  j.loadingResults = true;
  try {
    j.results = await json(await api(`/v1/jobs/${id}/results`));
  } catch (e) {
    j.results = { viewer: {}, summary: null };
    j.view.cells.files.replaceChildren(el("span", { class: "error", text: e.message }));
    return;
  } finally {
    j.loadingResults = false;
  }
  renderFiles(id);
}

// Follows a job's event stream (server-sent events, read with fetch so that the token goes in
// a header), from the last event seen; on a broken connection it resumes after a second.
async function follow(id) {
  const j = jobs.get(id);
  if (!j || j.stream) return;
  const ctl = new AbortController();
  j.stream = ctl;
  try {
    const headers = j.last ? { "Last-Event-ID": String(j.last) } : {};
    const resp = await api(`/v1/jobs/${id}/events`, { headers, signal: ctl.signal });
    if (!resp.ok || !resp.body) throw new Error(`events: ${resp.status}`);
    const reader = resp.body.pipeThrough(new TextDecoderStream()).getReader();
    let buf = "";
    for (;;) {
      const { value, done } = await reader.read();
      if (done) break;
      buf += value.replace(/\r\n?/g, "\n");
      let cut;
      while ((cut = buf.indexOf("\n\n")) >= 0) {
        const block = buf.slice(0, cut);
        buf = buf.slice(cut + 2);
        const ev = { event: "message", data: [] };
        for (const line of block.split("\n")) {
          const colon = line.indexOf(":");
          if (colon === 0) continue; // a comment (keep-alive)
          const field = colon < 0 ? line : line.slice(0, colon);
          const val = colon < 0 ? "" : line.slice(colon + 1).replace(/^ /, "");
          if (field === "data") ev.data.push(val);
          else if (field === "event") ev.event = val;
          else if (field === "id") ev.id = val;
        }
        if (ev.data.length) onEvent(id, ev);
      }
    }
    j.stream = null;
  } catch (e) {
    j.stream = null;
    if (ctl.signal.aborted) return;
  }
  if (!FINAL.has(jobs.get(id)?.info.status)) setTimeout(() => follow(id), 1000);
}

function onEvent(id, ev) {
  const j = jobs.get(id);
  if (!j) return;
  if (ev.id) j.last = Number(ev.id);
  let d;
  try { d = JSON.parse(ev.data.join("\n")); } catch { return; }
  if (ev.event === "progress") {
    j.live = d;
    if (!FINAL.has(j.info.status)) {
      j.info.status = "running";
      j.info.progress = d.progress;
    }
  } else if (ev.event === "status" || ev.event === "done") {
    j.info.status = d.status || j.info.status;
    if (d.message !== undefined) j.info.message = d.message;
  }
  renderJob(id);
  if (ev.event === "done") {
    j.stream?.abort();
    j.stream = null;
    loadResults(id);
  }
}

function upsert(info) {
  let j = jobs.get(info.jobID);
  if (!j) {
    j = { info, view: jobRow(info.jobID), last: 0 };
    jobs.set(info.jobID, j);
  } else {
    // A stream's news is fresher than a listing that crossed it.
    const streamed = FINAL.has(j.info.status) && !FINAL.has(info.status);
    if (!streamed) j.info = { ...j.info, ...info };
  }
  renderJob(info.jobID);
  if (FINAL.has(j.info.status)) loadResults(info.jobID); else follow(info.jobID);
  return j;
}

async function refreshJobs() {
  try {
    const list = await json(await api("/v1/jobs?limit=100"));
    setConnection(sessionStorage.getItem(TOKEN_KEY) ? "signed in" : "connected", false);
    const body = $("#jobs tbody");
    const rows = list.jobs.map((info) => upsert(info).view.row);
    // Newest first, as listed.
    body.replaceChildren(...rows);
    $("#jobs-empty").hidden = list.jobs.length > 0;
    $("#jobs-total").textContent = list.total > list.jobs.length
      ? `(the newest ${list.jobs.length} of ${list.total})` : `(${list.total})`;
    return true;
  } catch (e) {
    setConnection(e.status === 401 ? "a token is needed: paste one above" : e.message, true);
    return false;
  }
}

async function cancelJob(id, button) {
  button.disabled = true;
  try {
    const resp = await api(`/v1/jobs/${id}`, { method: "DELETE" });
    if (resp.status !== 204) {
      const info = await json(resp);
      if (info) upsert(info);
    }
  } catch (e) {
    alert(`Cancelling ${id}: ${e.message}`);
  } finally {
    button.disabled = false;
    refreshJobs();
  }
}

// ---- the scenarios and the submission ----------------------------------------------------------

const scenarios = new Map(); // name → description

async function loadScenarios() {
  const list = await json(await api("/v1/scenarios"));
  for (const sel of [$("#scenario"), $("#sweep-scenario")]) {
    sel.replaceChildren(...list.scenarios.map((s) => el("option", { value: s.name, text: s.name })));
  }
  for (const s of list.scenarios) scenarios.set(s.name, s.description || "");
  const pick = list.scenarios.find((s) => s.name === "settling-disk");
  if (pick) $("#scenario").value = pick.name;
  const pipe = list.scenarios.find((s) => s.name === "poiseuille-channel");
  if (pipe) $("#sweep-scenario").value = pipe.name;
  describe();
}

function describe() {
  $("#scenario-description").textContent = scenarios.get($("#scenario").value) || "";
}

async function scenarioWith(name, overrideText) {
  const doc = await json(await api(`/v1/scenarios/${encodeURIComponent(name)}`));
  for (const line of lines(overrideText)) applyOverride(doc, line);
  return doc;
}

// Runs a form's submission: its button off meanwhile, `work` posting and returning the line
// to show, or the problem the API answered with shown in the form's result box.
async function submission(ev, outSel, buttonSel, work) {
  ev.preventDefault();
  const out = $(outSel);
  const button = $(buttonSel);
  button.disabled = true;
  out.replaceChildren(el("span", { class: "hint", text: "submitting…" }));
  try {
    out.replaceChildren(el("span", { class: "hint", text: await work() }));
  } catch (e) {
    showProblem(out, e);
  } finally {
    button.disabled = false;
  }
}

// POSTs `body` as JSON with a fresh Idempotency-Key (a retried click makes one job, not two).
async function post(path, body) {
  return json(await api(path, {
    method: "POST",
    headers: { "Content-Type": "application/json", "Idempotency-Key": crypto.randomUUID() },
    body: JSON.stringify(body),
  }));
}

function submitJob(ev) {
  return submission(ev, "#submit-result", "#submit", async () => {
    const doc = await scenarioWith($("#scenario").value, $("#overrides").value);
    const info = await post("/v1/jobs", doc);
    upsert(info);
    await refreshJobs();
    const est = info.estimate?.expected_wall_time_s;
    return `queued ${info.jobID}${est ? `; estimated ${seconds(est)}` : ""}`;
  });
}

// ---- sweeps ----------------------------------------------------------------------------------

const sweeps = new Map(); // id → { box, timer }

function rememberedSweeps() {
  try { return JSON.parse(localStorage.getItem(SWEEPS_KEY) || "[]"); } catch { return []; }
}

function remember(id) {
  const ids = rememberedSweeps().filter((s) => s !== id);
  ids.unshift(id);
  localStorage.setItem(SWEEPS_KEY, JSON.stringify(ids.slice(0, 10)));
}

function submitSweep(ev) {
  return submission(ev, "#sweep-result", "#sweep-submit", async () => {
    const name = $("#sweep-scenario").value;
    const overrides = lines($("#sweep-overrides").value);
    const scenario = overrides.length ? await scenarioWith(name, overrides.join("\n")) : name;
    const vary = lines($("#sweep-vary").value).map(parseAxis);
    const status = await post("/v1/sweeps", { scenario, vary, reference: $("#sweep-reference").value });
    remember(status.sweepID);
    showSweep(status.sweepID);
    refreshJobs();
    return `sweep ${status.sweepID}: ${status.points.length} points`;
  });
}

// A setting as the sweep stores it (JSON text), a string without its quotes.
function plain(text) {
  if (text === undefined || text === null) return "";
  try {
    const v = JSON.parse(text);
    return typeof v === "string" ? v : text;
  } catch {
    return text;
  }
}

function csvRows(text) {
  // The sweep's CSV quotes no field that holds a comma except as RFC 4180 does.
  const rows = [];
  for (const line of text.split("\n")) {
    if (!line) continue;
    const cells = [];
    let cur = "", quoted = false;
    for (let i = 0; i < line.length; i++) {
      const c = line[i];
      if (quoted) {
        if (c === '"' && line[i + 1] === '"') { cur += '"'; i++; }
        else if (c === '"') quoted = false;
        else cur += c;
      } else if (c === '"') quoted = true;
      else if (c === ",") { cells.push(cur); cur = ""; }
      else cur += c;
    }
    cells.push(cur);
    rows.push(cells);
  }
  return rows;
}

async function showSweep(id) {
  let s = sweeps.get(id);
  if (!s) {
    const box = el("div", { class: "sweep", "data-id": id });
    $("#sweeps").prepend(box);
    s = { box };
    sweeps.set(id, s);
  }
  clearTimeout(s.timer);
  let status;
  try {
    status = await json(await api(`/v1/sweeps/${id}`));
  } catch (e) {
    s.box.replaceChildren(el("p", { class: "error", text: `sweep ${id}: ${e.message}` }));
    return;
  }
  const counts = Object.entries(status.counts || {}).map(([k, n]) => `${n} ${k}`).join(", ");
  const head = el("h3", {}, el("span", { class: "id", text: id }), " ",
    el("span", { class: `status-${status.status}`, text: status.status }),
    el("span", { class: "hint", text: ` · reference ${status.reference} · ${counts}` }));
  const keys = (status.axes || []).map((a) => a[0]);
  const table = el("table", { class: "points" },
    el("thead", {}, el("tr", {}, el("th", { text: "#" }), ...keys.map((k) => el("th", { text: k })), el("th", { text: "status" }))),
    el("tbody", {}, ...status.points.map((p) => el("tr", {},
      el("td", { text: String(p.index) }),
      ...keys.map((k) => el("td", { text: plain(p.settings[k]) })),
      el("td", { class: `status-${p.status}`, text: p.status, title: p.message || "" })))));
  const parts = [head, table];
  const open = status.status === "accepted" || status.status === "running";
  if (!open) {
    try {
      const svg = await api(`/v1/sweeps/${id}/artifacts/tradeoff.svg`);
      if (!svg.ok) throw Object.assign(new Error(`tradeoff.svg: ${svg.status}`), {});
      const url = URL.createObjectURL(await svg.blob());
      parts.push(el("h4", { text: "Cost against error" }), el("img", { class: "tradeoff", src: url, alt: "the sweep's trade-off plot" }));
      const csv = await (await api(`/v1/sweeps/${id}/artifacts/sweep.csv`)).text();
      const [header, ...rows] = csvRows(csv);
      parts.push(el("h4", { text: "Every point" }), el("table", { class: "report" },
        el("thead", {}, el("tr", {}, ...header.map((h) => el("th", { text: h })))),
        el("tbody", {}, ...rows.map((r) => el("tr", {}, ...r.map((c) => el("td", { class: "num", text: c })))))));
    } catch (e) {
      parts.push(el("p", { class: "error", text: e.message }));
    }
  }
  s.box.replaceChildren(...parts);
  if (open) s.timer = setTimeout(() => showSweep(id), 2000);
}

// ---- start -----------------------------------------------------------------------------------

async function start() {
  takeTokenFromFragment();
  const t = sessionStorage.getItem(TOKEN_KEY);
  if (t) $("#token").value = t;
  $("#login").addEventListener("submit", (ev) => {
    ev.preventDefault();
    sessionStorage.setItem(TOKEN_KEY, $("#token").value.trim());
    for (const j of jobs.values()) j.stream?.abort();
    jobs.clear();
    boot();
  });
  $("#scenario").addEventListener("change", describe);
  $("#submit-form").addEventListener("submit", submitJob);
  $("#sweep-form").addEventListener("submit", submitSweep);
  $("#sweep-open").addEventListener("submit", (ev) => {
    ev.preventDefault();
    const id = $("#sweep-id").value.trim();
    if (id) { remember(id); showSweep(id); }
  });
  await boot();
  // Jobs submitted elsewhere (the command line, other tabs) appear within a few seconds.
  setInterval(refreshJobs, 3000);
}

async function boot() {
  if (!(await refreshJobs())) return;
  try { await loadScenarios(); } catch (e) { setConnection(e.message, true); }
  for (const id of rememberedSweeps()) showSweep(id);
}

start();
