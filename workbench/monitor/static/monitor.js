// workbench monitor: the pages' script. Figures are Plotly figures built by the server;
// this script draws them (Plotly.react), extends the live traces as samples are pushed
// (server-sent events), and fills the tables and panels. Text from the run folders is
// only ever set as textContent, never as HTML.
"use strict";

const PLOTLY_CONFIG = {
  responsive: true,
  displaylogo: false,
  displayModeBar: "hover",
  modeBarButtonsToRemove: ["select2d", "lasso2d", "autoScale2d"],
};

function el(tag, attrs, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (k === "class") node.className = v;
    else if (k === "text") node.textContent = v;
    else if (v !== null && v !== undefined) node.setAttribute(k, v);
  }
  for (const c of children) node.append(c);
  return node;
}

function encodePath(rel) {
  return rel.split("/").map(encodeURIComponent).join("/");
}

function relFromLocation(prefix) {
  const tail = window.location.pathname.slice(prefix.length);
  return tail.split("/").map(decodeURIComponent).join("/");
}

function fmt(value, digits) {
  if (value === null || value === undefined || Number.isNaN(value)) return "-";
  if (typeof value !== "number") return String(value);
  if (Number.isInteger(value) && Math.abs(value) < 1e6) return String(value);
  const d = digits || 4;
  const a = Math.abs(value);
  if (a !== 0 && (a < 1e-3 || a >= 1e5)) return value.toExponential(d - 1);
  return value.toPrecision(d);
}

function duration(seconds) {
  if (seconds === null || seconds === undefined || !Number.isFinite(seconds)) return "?";
  const s = Math.round(seconds);
  if (s >= 3600) return `${Math.floor(s / 3600)}h${String(Math.floor((s % 3600) / 60)).padStart(2, "0")}m`;
  if (s >= 60) return `${Math.floor(s / 60)}m${String(s % 60).padStart(2, "0")}s`;
  return `${s}s`;
}

function setState(node, state) {
  node.textContent = state || "?";
  node.className = "state state-" + String(state || "none").replace(/[^a-z]/g, "");
}

function setBar(node, fraction) {
  const f = Math.max(0, Math.min(1, Number.isFinite(fraction) ? fraction : 0));
  node.style.width = (100 * f).toFixed(1) + "%";
}

function connection(text, ok) {
  const c = document.getElementById("conn");
  if (!c) return;
  c.textContent = text;
  c.className = "conn " + (ok ? "conn-ok" : "conn-bad");
}

function stream(url, handlers) {
  const es = new EventSource(url);
  es.onopen = () => connection("live", true);
  es.onerror = () => connection("reconnecting", false);
  for (const [name, fn] of Object.entries(handlers)) {
    es.addEventListener(name, (e) => fn(JSON.parse(e.data)));
  }
  return es;
}

// -- the index ------------------------------------------------------------------------------
function renderIndex(doc) {
  document.getElementById("root").textContent = doc.root;
  const body = document.querySelector("#index-table tbody");
  const rows = [];
  for (const f of doc.folders) {
    const link = el("a", { href: "/" + f.kind + "/" + encodePath(f.path), text: f.path });
    const state = el("span");
    setState(state, f.state);
    let trials, rms, plant, law, channels;
    if (f.kind === "run") {
      trials = `${f.trials_done} of ${f.trials_total ?? "?"}` +
        (f.trial_in_progress ? ` (trial ${f.trial_in_progress} running)` : "");
      rms = f.last_rms ? `${fmt(f.last_rms.value)} ${f.last_rms.unit} (${f.last_rms.name})` : "-";
      plant = f.plant ?? "-";
      law = f.law ?? "-";
      channels = String(f.channels ?? "-");
    } else {
      trials = `${f.tasks_done + f.tasks_failed} of ${f.tasks_total ?? "?"} tasks` +
        (f.tasks_failed ? ` (${f.tasks_failed} failed)` : "");
      rms = plant = law = channels = "-";
    }
    rows.push(el("tr", { "data-path": f.path, "data-state": f.state },
      el("td", {}, link), el("td", { text: f.kind }), el("td", {}, state),
      el("td", { text: plant }), el("td", { text: law }), el("td", { text: channels }),
      el("td", { text: trials }), el("td", { text: rms }),
      el("td", { text: f.started ?? "-" })));
  }
  body.replaceChildren(...rows);
  document.getElementById("index-note").textContent = doc.folders.length
    ? `${doc.folders.length} folders` : "No run or study folder under the root yet.";
}

function indexPage() {
  stream("/api/events/index", { index: renderIndex });
}

// -- a run ----------------------------------------------------------------------------------
const run = {
  rel: "", version: -1, trial: null, n: 0, ready: false, loading: false, again: false,
  pending: [], meta: {}, total: null, perTrial: null,
};

function drawFigure(id, fig) {
  const div = document.getElementById(id);
  Plotly.react(div, fig.data, fig.layout, PLOTLY_CONFIG);
}

function renderTable(table) {
  const head = document.querySelector("#rms-table thead");
  const body = document.querySelector("#rms-table tbody");
  const cols = table.columns;
  // a table of many columns (one per channel and more) takes the whole width, under the plot
  head.closest("section").classList.toggle("wide", cols.length > 4);
  head.replaceChildren(el("tr", {}, el("th", { text: "trial" }),
    ...cols.map((c) => el("th", { text: c.unit && c.unit !== "1" ? `${c.name} (${c.unit})` : c.name }))));
  body.replaceChildren(...table.rows.map((r) => el("tr", { "data-trial": r.trial },
    el("td", { text: String(r.trial) }),
    ...cols.map((c) => {
      const v = r.values[c.name];
      return el("td", { "data-name": c.name, "data-value": v === null ? "" : String(v), text: fmt(v, 5) });
    }))));
}

function renderFacts(meta) {
  const facts = document.getElementById("facts");
  const items = [
    ["plant", meta.plant], ["law", meta.law], ["design", meta.design],
    ["channels", (meta.channels || []).join(", ") || "-"],
    ["heat flows", (meta.heat || []).join(", ") || "-"],
    ["T_s", meta.sample_time !== undefined ? `${meta.sample_time} s` : null],
    ["time scale", meta.time_scale ? `${meta.time_scale}x` : "1x"],
    ["started (UTC)", meta.started], ["command", meta.command],
  ];
  facts.replaceChildren(...items.filter(([, v]) => v !== null && v !== undefined).map(
    ([k, v]) => el("span", { class: "fact" }, el("b", { text: k + " " }), String(v))));
}

function renderPanels(p) {
  setState(document.getElementById("run-state"), p.state);
  const msg = document.getElementById("message");
  const text = [p.message, p.error].filter((x) => x).join(" | ");
  msg.hidden = !text;
  msg.textContent = text;
  const per = p.samples_per_trial;
  const trial = p.current_trial;
  document.getElementById("trial-progress").textContent = trial === null ? "-"
    : `trial ${trial}: ${p.current_samples} of ${per ?? "?"} samples`;
  setBar(document.getElementById("trial-bar"), per ? p.current_samples / per : 0);
  document.getElementById("run-progress").textContent =
    `${p.trials_done} of ${p.trials_total ?? "?"} trials done`;
  setBar(document.getElementById("run-bar"), p.trials_total ? p.trials_done / p.trials_total : 0);
  document.getElementById("time-left").textContent = p.time_left.text;
  document.getElementById("time-left-note").textContent = p.time_left.at_least
    ? "a settle cool-down lasts until the rod is back at ambient" : "";
  const late = p.late;
  document.getElementById("late").textContent = late
    ? `${late.late} of ${late.samples} (trial ${late.trial})` : "not recorded";
  document.getElementById("late-note").textContent = late
    ? `longest run ${late.longest_run}` +
      (late.largest_delay_wall_s !== undefined
        ? `; latest reading ${fmt(1000 * late.largest_delay_wall_s, 3)} ms after its deadline` : "") +
      (Object.keys(late.per_trial).length
        ? "; per trial " + Object.entries(late.per_trial).map(([k, v]) => `${k}: ${v}`).join(", ") : "")
    : "a simulated plant has no deadlines";
  renderCooldown(p.cooldown);
  renderMargins(p.margins);
}

function renderCooldown(cd) {
  const box = document.getElementById("cooldown-box");
  if (!cd) { box.hidden = true; return; }
  box.hidden = false;
  const settle = cd.mode === "settle";
  const rule = settle
    ? `settle: every sensor within ${cd.tolerance} K of the ambient for ${cd.hold} s ` +
      `(averaged over ${cd.average} s), at most ${cd.timeout} s`
    : `pause of ${cd.pause} s`;
  const text = document.getElementById("cooldown-text");
  const bar = document.getElementById("cooldown-bar");
  const mark = document.getElementById("cooldown-mark");
  const limit = cd.limit || 1;
  if (cd.active) {
    text.textContent = `cooling down after trial ${cd.after_trial}: ${duration(cd.elapsed)} ` +
      `(plant time) of ${settle ? "at least " + duration(cd.shortest) + ", at most " : ""}` +
      `${duration(cd.limit)}; ${rule}`;
    setBar(bar, cd.elapsed / limit);
  } else {
    text.textContent = `not cooling down now; between trials: ${rule}`;
    setBar(bar, 0);
  }
  mark.style.left = (100 * Math.min(1, cd.shortest / limit)).toFixed(1) + "%";
  mark.hidden = !settle;
  const dev = cd.deviation_at_end || {};
  const seen = cd.observed || [];
  document.getElementById("cooldown-note").textContent =
    (Object.keys(dev).length ? "at the end of the trial: " + Object.entries(dev)
      .map(([k, v]) => `|${k} - theta_a| = ${fmt(v, 3)} K`).join(", ") + ". " : "") +
    (seen.length ? `cool-downs so far: ${seen.map(duration).join(", ")}.` : "");
}

function renderMargins(rows) {
  const body = document.querySelector("#margins tbody");
  if (!rows.length) {
    body.replaceChildren(el("tr", {}, el("td", { colspan: 7, text: "no limits recorded for this run" })));
    return;
  }
  const note = run.meta.interlocks === false
    ? [el("tr", {}, el("td", { colspan: 7, class: "note",
        text: "this run's config.json records no interlock settings: only its actuator limits are shown" }))]
    : [];
  body.replaceChildren(...note, ...rows.map((r) => {
    const used = r.used === null ? null : Math.max(0, r.used);
    const bar = el("div", { class: "bar small-bar" }, el("div"));
    setBar(bar.firstChild, used ?? 0);
    bar.firstChild.className = used !== null && used >= 0.8 ? "hot" : (used !== null && used >= 0.5 ? "warm" : "");
    const unit = r.unit ? " " + r.unit : "";
    return el("tr", { "data-check": r.check },
      el("td", { text: r.check }),
      el("td", { text: r.limit === null ? "-" : fmt(r.limit) + unit }),
      el("td", { text: fmt(r.worst) + unit }), el("td", { text: fmt(r.now) + unit }),
      el("td", { text: r.margin === null ? "-" : fmt(r.margin) + unit }),
      el("td", {}, bar, el("span", { text: used === null ? "" : ` ${(100 * used).toFixed(0)} %` })),
      el("td", { text: r.where || "" }));
  }));
}

async function loadRun() {
  if (run.loading) { run.again = true; return; }
  run.loading = true;
  try {
    do {
      run.again = false;
      const r = await fetch("/api/run/" + encodePath(run.rel), { cache: "no-store" });
      if (!r.ok) throw new Error(await r.text());
      const snap = await r.json();
      run.version = snap.version;
      run.trial = snap.cursor.trial;
      run.n = snap.cursor.n;
      run.meta = snap.meta;
      document.getElementById("run-name").textContent = snap.path;
      document.title = `${snap.meta.name} - workbench monitor`;
      renderFacts(snap.meta);
      drawFigure("fig-output", snap.figures.output);
      drawFigure("fig-heat", snap.figures.heat);
      drawFigure("fig-rms", snap.figures.rms);
      renderTable(snap.table);
      renderPanels(snap.panels);
      run.ready = true;
      document.body.dataset.version = String(run.version);
    } while (run.again);
  } catch (e) {
    const msg = document.getElementById("message");
    msg.hidden = false;
    msg.textContent = "cannot load the run: " + e.message;
  } finally {
    run.loading = false;
  }
  const waiting = run.pending;
  run.pending = [];
  for (const ev of waiting) applySamples(ev);
}

function extend(id, ev, offset) {
  const div = document.getElementById(id);
  if (!div || !div.data) return;
  const idx = [], xs = [], ys = [];
  div.data.forEach((t, i) => {
    const m = t.meta || {};
    const values = ev.series[m.series];
    if (!m.extend || !values) return;
    idx.push(i);
    xs.push(ev.x.slice(offset));
    ys.push(values.slice(offset));
  });
  if (idx.length) Plotly.extendTraces(div, { x: xs, y: ys }, idx);
}

// samples are drawn at most every DRAW_EVERY ms: one redraw for all that came meanwhile
const DRAW_EVERY = 250;
let batch = [];
let batchTimer = null;

function queueSamples(ev) {
  batch.push(ev);
  if (batchTimer === null) batchTimer = setTimeout(drawBatch, DRAW_EVERY);
}

function merged(events) {
  // consecutive events of one trial and version as one: x and every series end to end
  const out = [];
  for (const ev of events) {
    const last = out[out.length - 1];
    if (last && last.version === ev.version && last.trial === ev.trial &&
        last.start + last.x.length === ev.start &&
        Object.keys(last.series).join() === Object.keys(ev.series).join()) {
      last.x = last.x.concat(ev.x);
      for (const k of Object.keys(ev.series)) last.series[k] = last.series[k].concat(ev.series[k]);
    } else {
      out.push({ ...ev, x: ev.x.slice(), series: Object.fromEntries(
        Object.entries(ev.series).map(([k, v]) => [k, v.slice()])) });
    }
  }
  return out;
}

function drawBatch() {
  batchTimer = null;
  const events = merged(batch);
  batch = [];
  for (const ev of events) applySamples(ev);
}

function applySamples(ev) {
  if (!run.ready || run.loading) { run.pending.push(ev); return; }
  if (ev.version !== run.version || ev.trial !== run.trial) {
    if (ev.version >= run.version) loadRun();
    return;
  }
  const end = ev.start + ev.x.length;
  if (end <= run.n) return;
  if (ev.start > run.n) { loadRun(); return; }
  const offset = run.n - ev.start;
  extend("fig-output", ev, offset);
  extend("fig-heat", ev, offset);
  run.n = end;
  document.body.dataset.samples = String(run.n);
}

function runPage() {
  run.rel = relFromLocation("/run/");
  stream("/api/events/run/" + encodePath(run.rel), {
    hello: () => loadRun(),
    samples: queueSamples,
    reload: () => loadRun(),
    panels: (p) => { if (run.ready) renderPanels(p); },
    problem: (p) => connection("problem: " + p.error, false),
  });
}

// -- a study --------------------------------------------------------------------------------
const study = { rel: "", done: -1, figures: null, timer: null };

function renderStudy(s) {
  document.getElementById("study-name").textContent = `${study.rel} (${s.name})`;
  document.title = `${s.name} - workbench monitor`;
  setState(document.getElementById("study-state"), s.state);
  document.getElementById("study-description").textContent = s.description || "";
  const msg = document.getElementById("message");
  msg.hidden = !s.error;
  msg.textContent = s.error || "";
  const finished = s.tasks_done + s.tasks_failed;
  document.getElementById("tasks").textContent = `${finished} of ${s.tasks_total ?? "?"} tasks` +
    ` (${s.tasks_done} done, ${s.tasks_failed} failed)`;
  setBar(document.getElementById("tasks-bar"), s.tasks_total ? finished / s.tasks_total : 0);
  const holder = document.getElementById("study-figures");
  if (study.figures === null || study.figures.length !== s.figures.length) {
    study.figures = s.figures;
    holder.replaceChildren(...s.figures.map((f) => el("figure", { class: "box" },
      el("img", { id: `study-fig-${f.n}`, alt: `${f.kind}: ${f.title}` }),
      el("figcaption", { text: `${f.kind}: ${f.title}` }))));
  }
  if (finished !== study.done) {
    study.done = finished;
    for (const f of s.figures) {
      const img = document.getElementById(`study-fig-${f.n}`);
      img.onerror = () => img.classList.add("missing");
      img.onload = () => img.classList.remove("missing");
      img.src = `/api/figure/${encodePath(study.rel)}?n=${f.n}&v=${finished}`;
    }
  }
  document.body.dataset.tasks = String(finished);
}

function studyPage() {
  study.rel = relFromLocation("/study/");
  stream("/api/events/study/" + encodePath(study.rel), { study: renderStudy });
}

document.addEventListener("DOMContentLoaded", () => {
  const page = document.body.dataset.page;
  if (page === "index") indexPage();
  else if (page === "run") runPage();
  else if (page === "study") studyPage();
});
