// BRAHMA External Mode dashboard: one WebSocket to the host, scopes drawn on <canvas>.
"use strict";

const WINDOW_S = 5;          // time shown by each scope
const MAX_POINTS = 5000;     // samples kept per signal
const COLORS = ["#2563eb", "#f97316", "#16a34a", "#dc2626", "#9333ea", "#0891b2"];
const $ = (id) => document.getElementById(id);

const state = {              // exposed as window.dashboard (tests read it)
  series: {},                // name -> {k: [], t: [], v: []}
  points: 0, updates: 0, replies: [], lastReply: null, report: null, init: null,
  scopes: [], extra: "", dirty: false,
};
window.dashboard = state;

// ---- token: from ?token= once (then dropped from the address bar), or typed in
(function takeToken() {
  const url = new URL(location.href);
  const t = url.searchParams.get("token");
  if (t) {
    sessionStorage.setItem("brahma-token", t);
    url.searchParams.delete("token");
    history.replaceState(null, "", url.pathname + url.search + url.hash);
  }
  $("token").value = sessionStorage.getItem("brahma-token") || "";
  $("token").addEventListener("change", () =>
    sessionStorage.setItem("brahma-token", $("token").value));
})();
const token = () => $("token").value;

// ---- socket
let ws = null, nextId = 1;
function connect() {
  ws = new WebSocket(`${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws`);
  ws.onopen = () => { $("conn").textContent = "connected"; $("conn").className = "pill on"; };
  ws.onclose = () => {
    $("conn").textContent = "disconnected"; $("conn").className = "pill off";
    setTimeout(connect, 1000);
  };
  ws.onmessage = (ev) => {
    const m = JSON.parse(ev.data);
    if (m.type === "init") onInit(m);
    else if (m.type === "data") onData(m);
    else if (m.type === "params") renderParams(m.params);
    else if (m.type === "reply") onReply(m);
  };
}
function send(msg) {
  msg.id = nextId++;
  if (ws && ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify(msg));
  return msg.id;
}
function write(msg) { msg.token = token(); return send(msg); }

// ---- messages
function onInit(m) {
  state.init = m;
  buildScopes(m.scopes, m.signals);
  renderParams(m.params);
  const box = $("eigs-box");
  box.hidden = !m.eigs.enabled;
  $("eigs-param").textContent = m.eigs.param;
  $("eigs-model").textContent = m.eigs.model || "";
  if (!m.writable) log("read-only dashboard: started without a token", "err");
}

function onData(m) {
  state.updates++;
  for (const [name, s] of Object.entries(m.samples)) {
    const ser = state.series[name] || (state.series[name] = { k: [], t: [], v: [] });
    for (let i = 0; i < s.k.length; i++) {
      ser.k.push(s.k[i]); ser.t.push(s.t[i]); ser.v.push(s.v[i]);
    }
    const extra = ser.k.length - MAX_POINTS;
    if (extra > 0) { ser.k.splice(0, extra); ser.t.splice(0, extra); ser.v.splice(0, extra); }
    state.points += s.k.length;
  }
  $("points").textContent = state.points;
  if (m.report) renderReport(m.report);
  state.dirty = true;
}

function onReply(m) {
  state.replies.push(m);
  state.lastReply = m;
  log((m.ok ? "" : "refused: ") + m.text + (m.ok && m.tick >= 0 ? ` (tick ${m.tick})` : ""),
      m.ok ? "ok" : "err");
}

function log(text, cls) {
  const li = document.createElement("li");
  li.textContent = `${new Date().toLocaleTimeString()} ${text}`;
  if (cls) li.className = cls;
  $("log").prepend(li);
  while ($("log").children.length > 100) $("log").lastChild.remove();
}

// ---- run status and timing
function renderReport(r) {
  state.report = r;
  $("runstate").textContent = r.state;
  $("runstate").className = `pill ${r.state}`;
  $("tick").textContent = r.tick;
  const body = $("timing").tBodies[0];
  body.replaceChildren(...r.tasks.map((t) => {
    const tr = document.createElement("tr");
    const exec = [t.exec_mean_us, t.exec_p99_us, t.exec_max_us].map((x) => x.toFixed(x < 100 ? 1 : 0));
    for (const v of [t.name, t.rate_hz, t.runs, exec.join("/"), t.overruns, t.skipped]) {
      const td = document.createElement("td"); td.textContent = v; tr.append(td);
    }
    if (t.overruns > 0) tr.cells[4].className = "bad";
    return tr;
  }));
  const c = r.counters;
  $("counters").textContent = `requests ${c.requests}, writes applied ${c.writes_applied}, ` +
    `rejected ${c.writes_rejected}, auth refused ${c.auth_rejected}, malformed ${c.malformed}` +
    (r.text ? ` · ${r.text}` : "");
}

// ---- parameters
const fmt = (x) => (typeof x === "number" ? +x.toPrecision(6) : x);
function renderParams(params) {
  const body = $("params").tBodies[0];
  for (const p of params) {
    let tr = body.querySelector(`tr[data-name="${CSS.escape(p.name)}"]`);
    if (!tr) {
      tr = document.createElement("tr");
      tr.dataset.name = p.name;
      tr.innerHTML = "<td></td><td></td><td></td><td class='small'></td><td class='num'></td>";
      tr.cells[0].textContent = p.name;
      tr.cells[0].title = p.doc;
      tr.cells[1].append(editor(p));
      body.append(tr);
    }
    const ed = tr.cells[1].firstChild;
    if (p.shape.length === 0 && document.activeElement !== ed) {
      if (ed.type === "checkbox") ed.checked = p.value; else ed.value = fmt(p.value);
    } else if (p.shape.length > 0) {
      ed.textContent = `${p.shape.join("×")} · ‖·‖ ${fmt(p.norm)}`;
      ed.title = p.value ? JSON.stringify(p.value) : "";
    }
    tr.cells[2].textContent = p.unit;
    tr.cells[3].textContent = p.range ? `[${fmt(p.range[0])}, ${fmt(p.range[1])}]` : "";
    tr.cells[4].textContent = p.version;
  }
}

function editor(p) {
  if (p.shape.length > 0) {
    const s = document.createElement("span"); s.className = "arr"; return s;
  }
  let ed;
  if (p.kind === "enum") {
    ed = document.createElement("select");
    for (const c of p.choices) ed.append(new Option(c, c));
    ed.addEventListener("change", () => write({ op: "set", name: p.name, value: ed.value }));
  } else if (p.kind === "bool") {
    ed = document.createElement("input"); ed.type = "checkbox";
    ed.addEventListener("change", () => write({ op: "set", name: p.name, value: ed.checked }));
  } else {
    ed = document.createElement("input");
    ed.inputMode = "decimal";
    ed.addEventListener("keydown", (ev) => {
      if (ev.key !== "Enter") return;
      const v = Number(ed.value);
      if (ed.value.trim() === "" || !Number.isFinite(v)) { log(`${p.name}: not a number`, "err"); return; }
      write({ op: "set", name: p.name, value: p.kind === "int" ? Math.round(v) : v });
      ed.blur();
    });
  }
  ed.name = p.name;
  return ed;
}

// ---- scopes
function buildScopes(scopes, signals) {
  const known = new Set(signals.map((s) => s.name));
  const root = $("scopes");
  root.replaceChildren();
  state.scopes = scopes.map((sc) => makeScope(root, sc.title, sc.signals.filter((n) => known.has(n)), sc.unit));
  const extra = makeScope(root, "selected signal", [], "");
  const sel = document.createElement("select");
  sel.id = "extra";
  sel.append(new Option("—", ""));
  for (const s of signals) sel.append(new Option(`${s.name} (${s.rate_hz} Hz)`, s.name));
  sel.addEventListener("change", () => {
    extra.signals = sel.value ? [sel.value] : [];
    drawLegend(extra);
    send({ op: "select", signals: extra.signals });
  });
  extra.head.append(sel);
  state.scopes.push(extra);
}

function makeScope(root, title, signals, unit) {
  const div = document.createElement("div"); div.className = "scope";
  const head = document.createElement("header");
  const h = document.createElement("h3"); h.textContent = title + (unit ? ` [${unit}]` : "");
  const legend = document.createElement("div"); legend.className = "legend";
  head.append(h, legend);
  const canvas = document.createElement("canvas");
  div.append(head, canvas);
  root.append(div);
  const sc = { title, signals, unit, canvas, legend, head };
  drawLegend(sc);
  return sc;
}

// the lines of a scope: one per scalar signal, one per component of a vector signal
function lines(sc) {
  const shapes = new Map((state.init ? state.init.signals : []).map((s) => [s.name, s.shape]));
  const out = [];
  for (const n of sc.signals) {
    const shape = shapes.get(n) || [];
    if (!shape.length) out.push({ name: n, comp: null, label: n });
    else for (let i = 0; i < shape[0]; i++) out.push({ name: n, comp: i, label: `${n}[${i}]` });
  }
  return out;
}

function drawLegend(sc) {
  sc.legend.replaceChildren(...lines(sc).map((l, i) => {
    const s = document.createElement("span");
    s.innerHTML = `<i style="background:${COLORS[i % COLORS.length]}"></i>`;
    s.append(l.label);
    return s;
  }));
  if (!sc.signals.length) sc.legend.textContent = sc.title === "selected signal" ? "" : "no such signals on this target";
}

function drawScope(sc) {
  const c = sc.canvas, dpr = window.devicePixelRatio || 1;
  const W = c.clientWidth, H = c.clientHeight;
  if (c.width !== W * dpr || c.height !== H * dpr) { c.width = W * dpr; c.height = H * dpr; }
  const g = c.getContext("2d");
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.clearRect(0, 0, W, H);
  const series = sc.signals.map((n) => state.series[n]).filter((s) => s && s.t.length);
  const pad = { l: 48, r: 8, t: 6, b: 20 };
  const pw = W - pad.l - pad.r, ph = H - pad.t - pad.b;
  let tEnd = -Infinity;
  for (const s of series) tEnd = Math.max(tEnd, s.t[s.t.length - 1]);
  if (!Number.isFinite(tEnd)) tEnd = WINDOW_S;
  const t0 = tEnd - WINDOW_S;
  let lo = Infinity, hi = -Infinity;
  for (const s of series) for (let i = firstIndex(s.t, t0); i < s.t.length; i++) {
    for (const x of [].concat(s.v[i])) if (x !== null) { lo = Math.min(lo, x); hi = Math.max(hi, x); }
  }
  if (!Number.isFinite(lo)) { lo = -1; hi = 1; }
  if (hi - lo < 1e-9) { lo -= 1; hi += 1; }
  const m = 0.08 * (hi - lo); lo -= m; hi += m;
  const X = (t) => pad.l + ((t - t0) / WINDOW_S) * pw;
  const Y = (v) => pad.t + (1 - (v - lo) / (hi - lo)) * ph;
  // grid and labels
  g.strokeStyle = "#e5e7eb"; g.fillStyle = "#6b7280"; g.lineWidth = 1;
  g.font = "11px system-ui, sans-serif"; g.textAlign = "right"; g.textBaseline = "middle";
  for (const v of ticks(lo, hi, 5)) {
    const y = Math.round(Y(v)) + 0.5;
    g.beginPath(); g.moveTo(pad.l, y); g.lineTo(W - pad.r, y); g.stroke();
    g.fillText(+v.toPrecision(4), pad.l - 4, y);
  }
  g.textAlign = "center"; g.textBaseline = "top";
  for (let t = Math.ceil(t0); t <= tEnd; t++) {
    const x = Math.round(X(t)) + 0.5;
    g.beginPath(); g.moveTo(x, pad.t); g.lineTo(x, pad.t + ph); g.stroke();
    g.fillText(`${t} s`, x, pad.t + ph + 4);
  }
  // lines
  g.save();
  g.beginPath(); g.rect(pad.l, pad.t, pw, ph); g.clip();
  g.lineWidth = 1.5;
  lines(sc).forEach((l, j) => {
    const s = state.series[l.name];
    if (!s || !s.t.length) return;
    g.strokeStyle = COLORS[j % COLORS.length];
    g.beginPath();
    let pen = false;
    for (let i = firstIndex(s.t, t0); i < s.t.length; i++) {
      const v = l.comp === null ? s.v[i] : s.v[i][l.comp];
      if (v === null || v === undefined) { pen = false; continue; }
      if (pen) g.lineTo(X(s.t[i]), Y(v)); else { g.moveTo(X(s.t[i]), Y(v)); pen = true; }
    }
    g.stroke();
  });
  g.restore();
  g.strokeStyle = "#9ca3af"; g.strokeRect(pad.l + 0.5, pad.t + 0.5, pw, ph);
}

function firstIndex(t, t0) {          // first i with t[i] >= t0 (t is sorted)
  let a = 0, b = t.length;
  while (a < b) { const mid = (a + b) >> 1; if (t[mid] < t0) a = mid + 1; else b = mid; }
  return Math.max(0, a - 1);
}

function ticks(lo, hi, n) {
  const step0 = (hi - lo) / n, mag = Math.pow(10, Math.floor(Math.log10(step0)));
  const step = [1, 2, 5, 10].map((f) => f * mag).find((s) => s >= step0);
  const out = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi; v += step) out.push(v);
  return out;
}

function frame() {
  if (state.dirty) { state.dirty = false; state.scopes.forEach(drawScope); }
  requestAnimationFrame(frame);
}

// ---- controls
document.querySelectorAll("button[data-cmd]").forEach((b) =>
  b.addEventListener("click", () => write({ op: "command", command: b.dataset.cmd })));
$("eigs-go").addEventListener("click", () => write({ op: "eigs", eigs: $("eigs").value }));
let lastUpdates = 0;
setInterval(() => { $("fps").textContent = state.updates - lastUpdates; lastUpdates = state.updates; }, 1000);
window.addEventListener("resize", () => { state.dirty = true; });

connect();
requestAnimationFrame(frame);
