// The operator page: one WebSocket, state pushed by the server (live) or asked for at the
// slider's time (a recorded log). window.ards exposes what the page shows, for tests.
"use strict";

const MODE = document.body.dataset.mode;
const PHASE_COLOURS = {
  IDLE: "#9aa3b5", BASELINE: "#5bb3c9", DRILLING: "#2f7bd8", PALPATION: "#8a4fd0",
  REPEAT_DRILLING: "#1b4f9c", DONE: "#2d9a4e", EXCEPTION: "#c8352e", ABORTED: "#7a1d19",
  PAUSED: "#d08a1f",
};
const ards = (window.ards = {
  connected: false, mode: MODE, phase: null, stateMessages: 0, forceUpdates: 0,
  forcePoints: 0, frameLoads: 0, frameVersion: null, lastAck: null, t: 0,
});

let limits = {};
let windowS = 60;
const force = { t: [], v: [] };
const dd = { t: [], v: [] };

function limitLines(lines) {
  // Horizontal dashed lines at each limit, drawn over the plot.
  return (u) => {
    const ctx = u.ctx;
    ctx.save();
    ctx.setLineDash([6, 4]);
    ctx.lineWidth = 1.5;
    for (const [value, colour] of lines()) {
      const y = u.valToPos(value, "y", true);
      if (y < u.bbox.top || y > u.bbox.top + u.bbox.height) continue;
      ctx.strokeStyle = colour;
      ctx.beginPath();
      ctx.moveTo(u.bbox.left, y);
      ctx.lineTo(u.bbox.left + u.bbox.width, y);
      ctx.stroke();
    }
    ctx.restore();
  };
}

function makePlot(el, label, colour, lines, yRange) {
  const opts = {
    width: el.clientWidth || 700, height: 190,
    scales: { x: { time: false }, y: { range: yRange } },
    axes: [{ label: "t, s" }, {}],
    series: [{}, { label, stroke: colour, width: 1.5, spanGaps: false }],
    legend: { show: false },
    hooks: { draw: [limitLines(lines)] },
  };
  return new uPlot(opts, [[], []], el);
}

const forcePlot = makePlot(document.getElementById("force-plot"), "Fz", "#1d2330",
  () => [[limits.force_limit_n, "#d08a1f"], [-limits.force_limit_n, "#d08a1f"],
         [limits.hard_force_limit_n, "#c8352e"], [-limits.hard_force_limit_n, "#c8352e"]],
  (u, lo, hi) => [Math.min(lo, -0.5), Math.max(hi, (limits.force_limit_n || 0.4) * 1.25)]);
const ddPlot = makePlot(document.getElementById("dd-plot"), "dD", "#8a4fd0",
  () => [[limits.depth_threshold_mm, "#d08a1f"], [-limits.depth_threshold_mm, "#d08a1f"]],
  (u, lo, hi) => {
    const m = (limits.depth_threshold_mm || 0.12) * 1.6;
    return [Math.min(lo ?? -m, -m), Math.max(hi ?? m, m)];
  });

function trim(series, tNow) {
  let i = 0;
  while (i < series.t.length && series.t[i] < tNow - windowS) i++;
  if (i) { series.t.splice(0, i); series.v.splice(0, i); }
}

function updateTraces(msg) {
  for (const [series, incoming] of [[force, msg.force], [dd, msg.dd]]) {
    if (!incoming) continue;
    if (msg.full) { series.t = incoming.t.slice(); series.v = incoming.v.slice(); }
    else { series.t.push(...incoming.t); series.v.push(...incoming.v); }
    trim(series, msg.t);
  }
  const xr = { min: Math.max(0, msg.t - windowS), max: Math.max(msg.t, 1) };
  forcePlot.setData([force.t, force.v], false);
  forcePlot.setScale("x", xr);
  ddPlot.setData([dd.t, dd.v], false);
  ddPlot.setScale("x", xr);
  if (msg.force && msg.force.t.length) ards.forceUpdates++;
  ards.forcePoints = force.t.length;
}

function fmt(x, digits) { return x === null || x === undefined ? "-" : Number(x).toFixed(digits); }

function updateHeader(msg) {
  const wf = msg.workflow;
  const phase = wf ? wf.phase : "NO WORKFLOW YET";
  const el = document.getElementById("phase");
  el.textContent = phase.replace("_", " ");
  el.className = "phase " + phase;
  ards.phase = wf ? wf.phase : null;
  document.getElementById("message").textContent = wf ? wf.message : "waiting for the supervisor";
  document.getElementById("cycle").textContent = wf ? wf.cycle : "-";
  document.getElementById("average").textContent = wf ? fmt(100 * wf.average_completion, 1) + " %" : "-";
  document.getElementById("round").textContent = wf ? wf.palpation_round : "-";
  document.getElementById("repeat").textContent = wf ? wf.repeat_round : "-";
  document.getElementById("clock").textContent = fmt(msg.t, 1);
}

function updateTimeline(msg) {
  const el = document.getElementById("timeline");
  const end = Math.max(msg.t, 1e-6);
  const items = msg.timeline;
  el.replaceChildren(...items.map((seg, i) => {
    const next = i + 1 < items.length ? items[i + 1].t : end;
    const d = document.createElement("div");
    d.style.left = (100 * seg.t / end) + "%";
    d.style.width = (100 * Math.max(0, next - seg.t) / end) + "%";
    d.style.background = PHASE_COLOURS[seg.phase] || "#999";
    d.title = `${seg.phase} from ${seg.t.toFixed(1)} s`;
    return d;
  }));
  const seen = [...new Set(items.map((s) => s.phase))];
  document.getElementById("timeline-legend").innerHTML = seen
    .map((p) => `<span><i style="background:${PHASE_COLOURS[p] || "#999"}"></i>${p}</span>`).join("");
}

function levelColour(level) {
  // red (0) -> amber -> green (>= 0.8, the palpation gate)
  const x = Math.max(0, Math.min(1, level / 0.8));
  const hue = 120 * x;
  return `hsl(${hue}, 70%, ${level >= 0.8 ? 38 : 48}%)`;
}

function updateRing(msg) {
  const svg = document.getElementById("ring");
  const c = msg.completion;
  const n = c ? c.level.length : 32;
  let out = `<circle r="80" fill="none" stroke="#d7dbe2" stroke-width="2"/>`;
  for (let i = 0; i < n; i++) {
    const a = (2 * Math.PI * i) / n;
    const x = 80 * Math.cos(a), y = -80 * Math.sin(a);
    const level = c ? c.level[i] : 0;
    const fill = c ? levelColour(level) : "#c9ced8";
    out += `<circle cx="${x.toFixed(1)}" cy="${y.toFixed(1)}" r="7" fill="${fill}"><title>point ${i}: ${fmt(100 * level, 0)} %</title></circle>`;
  }
  const avg = c ? fmt(100 * c.average, 1) + " %" : "-";
  out += `<text text-anchor="middle" y="-4" font-size="22" font-weight="700">${avg}</text>`;
  out += `<text text-anchor="middle" y="18" font-size="12" fill="#55607a">cycle ${c ? c.cycle : "-"}</text>`;
  svg.innerHTML = out;
}

function updatePalpation(msg) {
  const body = document.querySelector("#palpation tbody");
  if (!msg.palpation.length) { body.innerHTML = "<tr><td>none yet</td></tr>"; return; }
  body.innerHTML = msg.palpation.map((r) => {
    const cells = r.results.map((x) => `<td class="res-${x}">${x.replace("_", "-")}</td>`).join("");
    const done = r.results.filter((x) => x === "detachable").length;
    return `<tr><th>round ${r.round}</th>${cells}<td class="num">${done}/${r.results.length}</td></tr>`;
  }).join("");
}

function updateHealth(msg) {
  const h = msg.health;
  const body = document.querySelector("#health tbody");
  body.innerHTML = h.streams.map((s) => `<tr class="${s.late ? "late" : ""}">
    <td>${s.channel}</td><td class="num">${fmt(s.rate_hz, 1)}</td>
    <td class="num">${s.nominal_hz ? s.nominal_hz : "event"}</td><td class="num">${fmt(s.age_s, 2)}</td>
    <td class="num">${s.watchdog_s === null ? "-" : fmt(s.watchdog_s, 3)}</td>
    <td class="num">${s.count}</td></tr>`).join("");
  const parts = [];
  const sp = h.sampler;
  parts.push(sp ? `sampler <b>${sp.state}</b> (${sp.source}, ${fmt(sp.rate_measured_hz, 1)} Hz, drops ${sp.drops_total}, errors ${sp.errors_total})${sp.message ? ": " + sp.message : ""}`
                : "sampler: no status yet");
  parts.push(h.vision ? `vision <b>${h.vision.state}</b> (valid ${fmt(100 * h.vision.valid_fraction, 0)} %, ${fmt(h.vision.processing_ms, 0)} ms/frame)` : "vision: no result yet");
  parts.push(h.arm_fault ? `arm <b>FAULT ${h.arm_fault[0]}</b>: ${h.arm_fault[1]}` : "arm: no fault");
  document.getElementById("devices").innerHTML = parts.join("<br>");
}

// One image request at a time: on a slow link (or a loaded host) a new src every push would
// cancel the previous load before it finished, and the image would never change.
let frameLoading = false;
let frameWanted = null;
function updateFrame(msg) {
  if (!msg.frame || msg.frame.version === ards.frameVersion) return;
  ards.frameVersion = msg.frame.version;
  const q = MODE === "view" ? `t=${msg.t}&v=${msg.frame.version}` : `v=${msg.frame.version}`;
  frameWanted = `/frame?${q}`;
  if (!frameLoading) loadFrame();
}
function loadFrame() {
  if (frameWanted === null) { frameLoading = false; return; }
  frameLoading = true;
  document.getElementById("stereo").src = frameWanted;
  frameWanted = null;
}
const stereo = document.getElementById("stereo");
stereo.addEventListener("load", () => { ards.frameLoads++; loadFrame(); });
stereo.addEventListener("error", () => loadFrame());

// Redraw a panel only when what it shows changed (the page gets 5 messages a second).
const shown = {};
function changed(key, value) {
  const text = JSON.stringify(value);
  if (shown[key] === text) return false;
  shown[key] = text;
  return true;
}

function onState(msg) {
  ards.stateMessages++;
  ards.t = msg.t;
  updateHeader(msg);
  updateTraces(msg);
  if (changed("timeline", [msg.timeline, Math.round(msg.t)])) updateTimeline(msg);
  if (changed("ring", msg.completion)) updateRing(msg);
  if (changed("palpation", msg.palpation)) updatePalpation(msg);
  if (changed("health", msg.health)) updateHealth(msg);
  updateFrame(msg);
}

function notice(text) {
  const el = document.getElementById("notice");
  el.hidden = !text;
  el.textContent = text || "";
}

let ws;
function connect() {
  const proto = location.protocol === "https:" ? "wss" : "ws";
  ws = new WebSocket(`${proto}://${location.host}/ws`);
  ws.onopen = () => { ards.connected = true; notice(""); };
  ws.onclose = () => {
    ards.connected = false;
    notice("connection to the rig lost: reconnecting…");
    setTimeout(connect, 1000);
  };
  ws.onmessage = (ev) => {
    const msg = JSON.parse(ev.data);
    if (msg.type === "hello") {
      limits = msg.limits; windowS = msg.window_s;
      if (MODE === "view") setupSlider(msg.range);
    } else if (msg.type === "state") {
      onState(msg);
      send({ type: "ready" }); // the server sends the next state only after this
    }
    else if (msg.type === "ack") {
      ards.lastAck = msg;
      notice(msg.ok ? `${msg.command} sent` : `${msg.command} not sent: ${msg.error}`);
    } else if (msg.type === "error") notice(msg.error);
  };
}

function send(obj) { if (ws && ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify(obj)); }

for (const b of document.querySelectorAll("#buttons button")) {
  if (MODE === "view") { b.disabled = true; b.title = "a recorded run"; continue; }
  b.addEventListener("click", () => {
    const command = b.dataset.command;
    if (command === "stop") document.getElementById("confirm-stop").showModal();
    else send({ type: "command", command });
  });
}
document.getElementById("confirm-yes").addEventListener("click", () => {
  document.getElementById("confirm-stop").close();
  send({ type: "command", command: "stop", confirm: true });
});
document.getElementById("confirm-no").addEventListener("click", () => document.getElementById("confirm-stop").close());

function setupSlider(range) {
  document.getElementById("seekbar").hidden = false;
  const s = document.getElementById("slider");
  s.max = range[1];
  s.value = range[1];
  let pending = null;
  s.addEventListener("input", () => {
    document.getElementById("slider-label").textContent = `${Number(s.value).toFixed(1)} s`;
    clearTimeout(pending);
    pending = setTimeout(() => send({ type: "seek", t: Number(s.value) }), 60);
  });
  document.getElementById("slider-label").textContent = `${Number(range[1]).toFixed(1)} s`;
}

window.addEventListener("resize", () => {
  for (const [p, id] of [[forcePlot, "force-plot"], [ddPlot, "dd-plot"]]) {
    p.setSize({ width: document.getElementById(id).clientWidth, height: 190 });
  }
});
connect();
