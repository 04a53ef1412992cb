// The tetflow dashboard: the tenant's jobs (polled from /api/jobs) and, for the selected job, its
// per-step charts fed by the job's Server-Sent Events (/api/jobs/ID/stream). The token is asked
// once and kept for this tab (sessionStorage); it goes in the Authorization header of every call,
// so the event stream is read with fetch() rather than EventSource (which cannot send headers),
// resuming after a drop with Last-Event-ID = the last sequence seen.
"use strict";

const TOKEN_KEY = "tetflow-token";
const page = {
  token: sessionStorage.getItem(TOKEN_KEY) || "",
  jobs: new Map(),          // job_id -> Job (proto3 JSON)
  selected: null,           // job_id
  stream: null,             // AbortController of the selected job's stream
  lastSequence: 0,          // of the selected job's events
  steps: [],                // the selected job's step events, in order
  timer: null,
};
window.tetflowPage = page;  // for people (and tests) poking at the page

const SERIES = [
  { key: "min_dihedral", title: "min dihedral (°)", value: (s) => num(s.stats.dihedral_min) },
  { key: "max_dihedral", title: "max dihedral (°)", value: (s) => num(s.stats.dihedral_max) },
  { key: "min_q", title: "min Q", value: (s) => num(s.stats.q_min) },
  { key: "bad_tets", title: "tets with Q < 0.2", value: (s) => num((s.stats.q_bins || [0])[0]) },
  { key: "max_volume_drift", title: "max volume drift (%)", value: (s) => 100 * num(s.max_volume_drift) },
];

const FIGURES = [
  ["dihedral_min", "min dihedral (°)", (st) => num(st.dihedral_min), 2],
  ["dihedral_max", "max dihedral (°)", (st) => num(st.dihedral_max), 2],
  ["q_min", "min Q", (st) => num(st.q_min), 4],
  ["q_avg", "mean Q", (st) => num(st.q_avg), 4],
  ["q_lt_0.2", "tets with Q < 0.2", (st) => num((st.q_bins || [0])[0]), 0],
  ["inverted", "inverted tets", (st) => num(st.inverted), 0],
  ["tets", "tets", (st) => num(st.tets), 0],
];

const $ = (sel) => document.querySelector(sel);
function num(v) { return v === undefined || v === null ? NaN : Number(v); }
function fmt(v, digits) { return Number.isFinite(v) ? v.toFixed(digits) : "–"; }
function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "class") e.className = v; else if (k === "text") e.textContent = v; else e.setAttribute(k, v);
  }
  for (const c of children) e.append(c);
  return e;
}
function duration(seconds) {
  if (!Number.isFinite(seconds) || seconds < 0) return "–";
  const t = Math.round(seconds);
  if (t >= 3600) return `${Math.floor(t / 3600)}h${String(Math.floor(t / 60) % 60).padStart(2, "0")}m`;
  if (t >= 60) return `${Math.floor(t / 60)}m${String(t % 60).padStart(2, "0")}s`;
  return `${t}s`;
}
function status(text, error = false) {
  const s = $("#status");
  s.textContent = text;
  s.className = error ? "error" : "";
}

class Unauthenticated extends Error {}

async function api(path, options = {}) {
  const headers = Object.assign({}, options.headers || {});
  if (page.token) headers["Authorization"] = "Bearer " + page.token;
  const r = await fetch(path, Object.assign({}, options, { headers }));
  if (r.status === 401) throw new Unauthenticated(await errorText(r));
  if (!r.ok) throw new Error(await errorText(r));
  return r;
}
async function errorText(r) {
  try { const j = await r.json(); return `${j.error.code}: ${j.error.message}`; } catch { return `HTTP ${r.status}`; }
}

// --- token -----------------------------------------------------------------------------------
function askToken(message) {
  $("#app").hidden = true;
  $("#login").hidden = false;
  $("#login-error").textContent = message || "";
  $("#token").focus();
}
$("#login").addEventListener("submit", (ev) => {
  ev.preventDefault();
  page.token = $("#token").value.trim();
  sessionStorage.setItem(TOKEN_KEY, page.token);
  start();
});
$("#forget").addEventListener("click", () => {
  sessionStorage.removeItem(TOKEN_KEY);
  page.token = "";
  location.reload();
});

async function start() {
  try {
    const info = await (await api("/api/info")).json();
    $("#server").textContent = `server ${info.version}` + (info.auth_required ? ", token auth" : "");
    $("#forget").hidden = !info.auth_required;
    $("#login").hidden = true;
    $("#app").hidden = false;
    await refreshJobs();
    if (!page.timer) page.timer = setInterval(() => refreshJobs().catch(onError), 1000);
  } catch (e) {
    onError(e);
  }
}
function onError(e) {
  if (e instanceof Unauthenticated) {
    clearInterval(page.timer);
    page.timer = null;
    askToken(page.token ? "That token was refused: " + e.message : "");
  } else {
    status(String(e.message || e), true);
  }
}

// --- jobs table --------------------------------------------------------------------------------
async function refreshJobs() {
  const jobs = [];
  let token = "";
  do {
    const q = new URLSearchParams({ page_size: "1000" });
    if (token) q.set("page_token", token);
    const r = await (await api("/api/jobs?" + q)).json();
    jobs.push(...(r.jobs || []));
    token = r.next_page_token || "";
  } while (token);
  page.jobs = new Map(jobs.map((j) => [j.job_id, j]));
  renderJobs(jobs);
  if (page.selected && page.jobs.has(page.selected)) renderDetailHeader(page.jobs.get(page.selected));
  status(`updated ${new Date().toLocaleTimeString()}`);
}

function seconds(a, b) { return (Date.parse(b) - Date.parse(a)) / 1000; }
function isTerminal(state) { return state === "SUCCEEDED" || state === "FAILED" || state === "CANCELLED"; }

function renderJobs(jobs) {
  const body = $("#jobs tbody");
  body.replaceChildren();
  $("#no-jobs").hidden = jobs.length > 0;
  for (const j of jobs.slice().reverse()) {  // newest first
    const now = j.current_stats || j.final_stats, input = j.initial_stats;
    const running = j.state === "RUNNING";
    const elapsed = j.start_time ? seconds(j.start_time, j.end_time || new Date().toISOString()) : NaN;
    const p = Math.max(0, Math.min(1, num(j.progress)));
    const bar = el("span", { class: "bar", title: `${(100 * p).toFixed(1)} %` }, el("div", { style: `width:${100 * p}%` }));
    const pair = (get, d) => now && input ? `${fmt(get(now), d)} (${fmt(get(input), d)})` : input ? `(${fmt(get(input), d)})` : "–";
    const result = el("td");
    if (j.state === "SUCCEEDED") {
      const b = el("button", { class: "download", text: "download .mesh", "data-job": j.job_id });
      b.addEventListener("click", (ev) => { ev.stopPropagation(); download(j, "mesh"); });
      result.append(b);
    }
    const tr = el("tr", { "data-job": j.job_id, "data-state": j.state, "data-progress": String(p) },
      el("td", { text: j.name || j.job_id }),
      el("td", { class: "state-" + j.state, text: j.state }),
      el("td", {}, bar, ` ${Math.round(100 * p)}%`),
      el("td", { text: duration(elapsed) }),
      el("td", { text: running ? duration(num(j.remaining_seconds)) : j.state === "SUCCEEDED" ? "done" : "–" }),
      el("td", { text: pair((s) => num(s.dihedral_min), 2) }),
      el("td", { text: pair((s) => num(s.q_min), 4) }),
      result);
    if (j.job_id === page.selected) tr.classList.add("selected");
    tr.addEventListener("click", () => select(j.job_id));
    body.append(tr);
  }
}

async function download(job, format) {
  try {
    const r = await api(`/api/jobs/${encodeURIComponent(job.job_id)}/result?format=${encodeURIComponent(format)}`);
    const blob = await r.blob();
    const m = /filename="([^"]+)"/.exec(r.headers.get("Content-Disposition") || "");
    const a = el("a", { href: URL.createObjectURL(blob), download: m ? m[1] : `${job.job_id}.${format}` });
    document.body.append(a);
    a.click();
    setTimeout(() => { URL.revokeObjectURL(a.href); a.remove(); }, 1000);
  } catch (e) {
    onError(e);
  }
}

// --- the selected job: live charts ---------------------------------------------------------------
function select(id) {
  if (page.selected === id) return;
  if (page.stream) page.stream.abort();
  page.selected = id;
  page.lastSequence = 0;
  page.steps = [];
  $("#detail").hidden = false;
  for (const tr of document.querySelectorAll("#jobs tbody tr")) tr.classList.toggle("selected", tr.dataset.job === id);
  renderDetailHeader(page.jobs.get(id));
  renderCharts();
  follow(id);
}

function renderDetailHeader(j) {
  if (!j) return;
  $("#detail-name").textContent = j.name || "";
  $("#detail-id").textContent = j.job_id;
  $("#detail-state").textContent = j.state;
  $("#detail-state").className = "state-" + j.state;
  $("#detail-step").textContent = j.state === "RUNNING" ? `${j.current_step} (round ${j.current_iteration})` : (j.error && j.error.message) || "";
  $("#detail-download").hidden = j.state !== "SUCCEEDED";
}
$("#detail-fetch").addEventListener("click", () => {
  const j = page.jobs.get(page.selected);
  if (j) download(j, $("#detail-format").value);
});

// Reads the job's event stream to its end, reconnecting (Last-Event-ID) when it drops.
async function follow(id) {
  const ctl = new AbortController();
  page.stream = ctl;
  for (let attempt = 0; page.selected === id && !ctl.signal.aborted; attempt++) {
    try {
      const headers = {};
      if (page.lastSequence > 0) headers["Last-Event-ID"] = String(page.lastSequence);
      const r = await api(`/api/jobs/${encodeURIComponent(id)}/stream`, { headers, signal: ctl.signal });
      if (r.status === 204) return;  // nothing more will come
      const reader = r.body.getReader();
      const decoder = new TextDecoder();
      let buffer = "", ended = false;
      for (;;) {
        const { value, done } = await reader.read();
        if (done) break;
        buffer += decoder.decode(value, { stream: true });
        let cut;
        while ((cut = buffer.indexOf("\n\n")) >= 0) {
          const block = buffer.slice(0, cut);
          buffer = buffer.slice(cut + 2);
          if (onSse(id, block)) ended = true;
        }
      }
      if (ended) return;
    } catch (e) {
      if (ctl.signal.aborted) return;
      if (e instanceof Unauthenticated) return onError(e);
      status(`event stream: ${e.message || e}; reconnecting`, true);
    }
    await new Promise((ok) => setTimeout(ok, Math.min(5000, 500 * (attempt + 1))));
  }
}

// One SSE block; returns true after the job's terminal event.
function onSse(id, block) {
  let seq = 0, kind = "message", data = "";
  for (const line of block.split("\n")) {
    if (line.startsWith(":")) continue;
    const colon = line.indexOf(":");
    const field = colon < 0 ? line : line.slice(0, colon);
    const value = colon < 0 ? "" : line.slice(colon + 1).replace(/^ /, "");
    if (field === "id") seq = Number(value);
    else if (field === "event") kind = value;
    else if (field === "data") data += (data ? "\n" : "") + value;
  }
  if (!data || page.selected !== id) return false;
  if (kind === "error") { status("event stream: " + data, true); return false; }
  if (seq <= page.lastSequence) return false;  // seen already
  page.lastSequence = seq;
  const ev = JSON.parse(data);
  if (ev.step) {
    page.steps.push(ev.step);
    renderCharts();
  } else if (ev.state_change) {
    const j = page.jobs.get(id);
    if (j) { j.state = ev.state_change.state; renderDetailHeader(j); }
    if (isTerminal(ev.state_change.state)) { refreshJobs().catch(onError); return true; }
  }
  return false;
}

function chart(series, steps) {
  const W = 330, H = 170, L = 52, R = 10, T = 10, B = 24;
  const values = steps.map(series.value);
  const svgNS = "http://www.w3.org/2000/svg";
  const svg = document.createElementNS(svgNS, "svg");
  svg.setAttribute("class", "chart");
  svg.setAttribute("width", W);
  svg.setAttribute("height", H);
  svg.setAttribute("data-series", series.key);
  svg.setAttribute("data-points", String(values.length));
  svg.setAttribute("data-values", JSON.stringify(values));
  const add = (tag, attrs, text) => {
    const e = document.createElementNS(svgNS, tag);
    for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
    if (text !== undefined) e.textContent = text;
    svg.append(e);
    return e;
  };
  const finite = values.filter(Number.isFinite);
  let lo = Math.min(...finite), hi = Math.max(...finite);
  if (!finite.length) { lo = 0; hi = 1; }
  if (hi - lo < 1e-12) { lo -= 0.5 * (Math.abs(lo) || 1) * 0.1; hi += 0.5 * (Math.abs(hi) || 1) * 0.1; }
  const x = (i) => L + (values.length > 1 ? (i * (W - L - R)) / (values.length - 1) : (W - L - R) / 2);
  const y = (v) => T + (H - T - B) * (1 - (v - lo) / (hi - lo));
  add("text", { x: 4, y: T + 8 }, hi.toPrecision(4));
  add("text", { x: 4, y: H - B }, lo.toPrecision(4));
  add("text", { x: L, y: H - 6 }, `${values.length} steps`);
  if (finite.length) add("line", { class: "input", x1: L, x2: W - R, y1: y(values[0]), y2: y(values[0]) });
  const pts = values.map((v, i) => Number.isFinite(v) ? `${x(i).toFixed(1)},${y(v).toFixed(1)}` : null).filter(Boolean);
  add("polyline", { points: pts.join(" ") });
  values.forEach((v, i) => { if (Number.isFinite(v)) add("circle", { cx: x(i).toFixed(1), cy: y(v).toFixed(1), r: 2 }); });
  const fig = el("figure", { class: "chart" }, el("figcaption", { text: series.title }));
  fig.append(svg);
  return fig;
}

function renderCharts() {
  $("#charts").replaceChildren(...SERIES.map((s) => chart(s, page.steps)));
  const body = $("#figures tbody");
  body.replaceChildren();
  const last = page.steps[page.steps.length - 1], first = page.steps[0];
  if (!last) return;
  for (const [key, title, get, d] of FIGURES) {
    const now = get(last.stats), input = get(first.stats);
    body.append(el("tr", {},
      el("th", { text: title }),
      el("td", { class: "num", "data-key": key, "data-value": String(now), text: fmt(now, d) }),
      el("td", { class: "num", text: `(${fmt(input, d)})` })));
  }
  const drift = num(last.max_volume_drift), dist = num(last.max_interface_distance);
  body.append(el("tr", {}, el("th", { text: "max volume drift" }),
    el("td", { class: "num", "data-key": "max_volume_drift", "data-value": String(drift), text: `${(100 * drift).toFixed(4)} %` }), el("td")));
  body.append(el("tr", {}, el("th", { text: "interface distance (h)" }),
    el("td", { class: "num", "data-key": "max_interface_distance", "data-value": String(dist), text: fmt(dist, 3) }), el("td")));
}

start();
