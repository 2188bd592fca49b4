// The asom dashboard page. It polls /api/state (a snapshot the dashboard process keeps from
// Zenoh) a few times a second and redraws once per snapshot on the next animation frame: the
// page's work does not grow with the frame rate, only with what is on screen.
//
// Everything from the network is written with textContent or drawn on a canvas, never parsed
// as HTML: class and stream names come from peers the browser does not control.
"use strict";

const POLL_MS = 250;
const RETRY_MS = 1000;
const PALETTE = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
  "#bcbd22", "#17becf", "#aec7e8", "#ffbb78", "#98df8a", "#ff9896", "#c5b0d5", "#c49c94", "#f7b6d2",
  "#c7c7c7", "#dbdb8d", "#9edae5"];

const view = {
  selected: null,        // stream key chosen by a click, or null to follow the newest
  snapshot: null,
  updates: 0,
  renders: 0,
  failures: 0,
  drawn: { observed: 0, simulated: 0, history: 0 },
  pending: false,
  errors: [],            // script errors, kept for whoever inspects the page (and its test)
  postures: {},          // model key -> { data } once fetched, { retryAt } while not there
  imagined: { trace: null, startedAt: 0 }, // the trace animated, and when it began
  renderMs: [],          // how long the last redraws took (the page's own cost per update)
};
window.asomDashboard = view;
window.addEventListener("error", (e) => view.errors.push(String(e.message)));

const $ = (id) => document.getElementById(id);

function el(tag, text, className) {
  const e = document.createElement(tag);
  if (text !== undefined && text !== null) e.textContent = String(text);
  if (className) e.className = className;
  return e;
}

function fmt(x, digits) {
  if (typeof x !== "number" || !isFinite(x)) return "–";
  // No "-0.000": a score that rounds to zero is zero.
  return Math.abs(x) < 0.5 * Math.pow(10, -digits) ? (0).toFixed(digits) : x.toFixed(digits);
}

function duration(ms) {
  if (ms < 1000) return `${ms} ms`;
  const s = ms / 1000;
  if (s < 120) return `${s.toFixed(1)} s`;
  const m = s / 60;
  if (m < 120) return `${m.toFixed(1)} min`;
  return `${(m / 60).toFixed(1)} h`;
}

function kindText(kind) {
  return {
    partial: "partial: the rest simulated",
    final_end: "final (sequence ended)",
    final_expired: "final (stream went idle)",
    final_source_stopped: "final (capture stopped)",
    final_length_cap: "final (length cap)",
  }[kind] || String(kind);
}

function className(classes, label) {
  return (label >= 0 && label < classes.length) ? classes[label] : `#${label}`;
}

// Fetches one snapshot and schedules a redraw. In follow mode the page stays on a stream while
// it is live and moves to the newest one when it goes quiet, rather than jumping every poll.
async function fetchState() {
  const url = view.selected !== null ? `/api/state?stream=${encodeURIComponent(view.selected)}` : "/api/state";
  const response = await fetch(url, { cache: "no-store" });
  if (!response.ok) throw new Error(`${response.status} ${await response.text()}`);
  const s = await response.json();
  if ($("follow").checked) {
    const row = s.streams.find((r) => r.stream_key === view.selected);
    if (!row || row.age_ms > 3000) view.selected = s.selected ? s.selected.stream_key : null;
  }
  view.snapshot = s;
  view.updates += 1;
  document.body.dataset.updates = String(view.updates);
  if (!view.pending) {
    view.pending = true;
    requestAnimationFrame(render);
  }
}

async function poll() {
  try {
    await fetchState();
    setConnection("ok", "live");
    setTimeout(poll, POLL_MS);
  } catch (e) {
    view.failures += 1;
    setConnection("lost", `dashboard unreachable (${e.message}); retrying`);
    setTimeout(poll, RETRY_MS);
  }
}

function setConnection(state, text) {
  const c = $("connection");
  c.className = `connection ${state}`;
  c.textContent = text;
}

function render() {
  view.pending = false;
  const s = view.snapshot;
  if (!s) return;
  view.renders += 1;
  const started = performance.now();
  try {
    renderAll(s);
    view.renderMs.push(performance.now() - started);
    if (view.renderMs.length > 600) view.renderMs.shift();
  } catch (e) {
    // One bad snapshot must not stop the page: say so, and draw the next one.
    view.errors.push(String(e && e.stack || e));
    setConnection("lost", `page error: ${e.message}`);
  }
}

function renderAll(s) {
  const classes = (s.selected && s.selected.classes) || [];
  renderStreams(s, classes);
  renderFinals(s, classes);
  renderSelected(s.selected);
  renderHealth(s);
}

// Rows are kept between redraws and only their changed cells are written: with hundreds of
// streams a rebuild per snapshot is what would make the page stutter.
const rowCache = new Map();

function setText(node, text) {
  const t = String(text);
  if (node.textContent !== t) node.textContent = t;
}

function renderStreams(s, classes) {
  const body = document.querySelector("#streams tbody");
  const selectedKey = s.selected ? s.selected.stream_key : null;
  const ordered = [];
  const listed = new Set();
  for (const r of s.streams) {
    let entry = rowCache.get(r.stream_key);
    if (!entry) {
      const tr = el("tr");
      tr.dataset.stream = r.stream_key;
      const cells = [el("td"), el("td"), el("td", null, "num"), el("td", null, "num"), el("td", null, "num"), el("td")];
      tr.append(...cells);
      entry = { tr, cells };
      rowCache.set(r.stream_key, entry);
    }
    const [id, action, score, observed, ahead, truth] = entry.cells;
    setText(id, r.stream_key);
    setText(action, r.state === "no_action" ? "no action" : r.state === "unknown" ? `unknown (${r.action_name}?)` : r.action_name);
    setText(score, fmt(r.score, 3));
    setText(observed, r.frames_observed);
    setText(ahead, r.frames_simulated);
    if (r.true_label >= 0) {
      const ok = r.true_label === r.action;
      setText(truth, ok ? "✓" : `✗ ${className(classes, r.true_label)}`);
      truth.className = ok ? "truth-ok" : "truth-bad";
    } else {
      setText(truth, "");
    }
    entry.tr.classList.toggle("selected", r.stream_key === selectedKey);
    entry.tr.classList.toggle("final", r.kind !== "partial");
    ordered.push(entry.tr);
    listed.add(r.stream_key);
  }
  for (const key of [...rowCache.keys()]) if (!listed.has(key)) rowCache.delete(key);
  const same = body.children.length === ordered.length && ordered.every((tr, i) => body.children[i] === tr);
  if (!same) body.replaceChildren(...ordered);
  setText($("stream-count"), s.stream_count > s.streams.length ? `(${s.streams.length} of ${s.stream_count} shown)` : `(${s.stream_count})`);
  $("no-streams").hidden = s.stream_count > 0;
}

// One listener for every row, present and future.
document.querySelector("#streams tbody").addEventListener("click", (e) => {
  const tr = e.target.closest("tr");
  if (!tr || !tr.dataset.stream) return;
  view.selected = tr.dataset.stream;
  $("follow").checked = false;
  // Show the clicked stream at once, not on the next tick; the regular poll reports failures.
  fetchState().catch(() => {});
});

function renderFinals(s, classes) {
  const items = s.recent_finals.map((f) => {
    const truth = f.correct === true ? " ✓" : f.correct === false ? ` ✗ (was ${className(classes, f.true_label)})` : "";
    const li = el("li", `stream ${f.stream_id}: ${f.action_name} after ${f.frames_observed} frames${truth}`);
    if (f.correct === false) li.className = "truth-bad";
    return li;
  });
  $("finals").replaceChildren(...items);
}

function renderSelected(d) {
  const box = $("prediction");
  if (!d) {
    box.dataset.stream = "";
    $("stream-title").textContent = "no stream selected";
    $("action").textContent = "–";
    $("prediction-meta").textContent = "";
    drawMap(null);
    showImagined(null);
    drawHistory(null);
    drawTimeline(null);
    $("bars").replaceChildren();
    return;
  }
  const p = d.prediction;
  box.dataset.stream = d.stream_key;
  box.dataset.frameSequence = String(p.frame_sequence);
  box.dataset.action = p.action_name;
  $("stream-title").textContent = `stream ${d.stream_key}, body ${p.body_id}`;
  $("action").textContent = p.state === "no_action" ? "no action" : p.state === "unknown" ? `unknown (${p.action_name}?)` : p.action_name;
  const total = p.frames_observed + p.frames_simulated;
  const truth = p.true_label >= 0 ? ` · truth: ${className(d.classes, p.true_label)}` : "";
  $("prediction-meta").textContent =
    `${kindText(p.kind)} · ${p.frames_observed} frames observed, ${p.frames_simulated} simulated ahead ` +
    `(${fmt(100 * p.simulated_fraction, 0)} % simulated)${truth}`;
  const observedShare = total > 0 ? 100 * p.frames_observed / total : 0;
  $("fraction-observed").style.width = `${observedShare}%`;
  $("fraction-simulated").style.width = `${100 - observedShare}%`;
  renderBars(p, d.classes);
  drawMap(d.trace);
  showImagined(d.trace);
  drawHistory(d);
  drawTimeline(d);
}

// The imagined continuation as a moving stick figure. A model's postures (what each neuron
// pictures) are fetched once; the animation runs on its own frames, restarting when a new
// trace comes.
const IMAGINED_FPS = 30;

function showImagined(trace) {
  const im = view.imagined;
  if (!trace || im.trace === null || trace.frame_sequence !== im.trace.frame_sequence || trace.model_key !== im.trace.model_key) {
    im.startedAt = performance.now();
  }
  const wasIdle = im.trace === null;
  im.trace = trace || null;
  if (trace) postures(trace.model_key);
  if (wasIdle && im.trace) requestAnimationFrame(animateImagined);
  if (!im.trace) drawImagined(null, 0);
}

function postures(modelKey) {
  const known = view.postures[modelKey];
  if (known && (known.data || known.loading || performance.now() < known.retryAt)) return known.data;
  view.postures[modelKey] = { loading: true };
  fetch(`/api/postures?model=${encodeURIComponent(modelKey)}`, { cache: "no-store" })
    .then((r) => (r.ok ? r.json() : Promise.reject(new Error(String(r.status)))))
    .then((data) => { view.postures[modelKey] = { data }; })
    .catch(() => { view.postures[modelKey] = { retryAt: performance.now() + 2000 }; });
  return undefined;
}

function animateImagined(now) {
  const im = view.imagined;
  if (!im.trace) return;
  // A frame's timestamp is when the frame began, which can be before a trace that came
  // during it set startedAt: never a negative tick (it would index before the first step).
  drawImagined(im.trace, Math.max(0, Math.floor((now - im.startedAt) * IMAGINED_FPS / 1000)));
  requestAnimationFrame(animateImagined);
}

function drawImagined(trace, tick) {
  const canvas = $("imagined");
  const ctx = canvas.getContext("2d");
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  ctx.fillStyle = "#6b7280";
  ctx.font = "13px sans-serif";
  const known = trace && view.postures[trace.model_key];
  const p = known && known.data;
  const neurons = p ? p.map_rows * p.map_cols : 0;
  const usable = p && trace.observed.length && neurons === trace.map_rows * trace.map_cols &&
    p.positions.length === neurons * p.joints.length;
  canvas.dataset.postures = usable ? "drawn" : (trace ? "waiting" : "none");
  if (!usable) {
    canvas.dataset.steps = "0";
    ctx.fillText(trace ? "fetching the model's postures…" : "no trace yet", 16, 24);
    return;
  }
  const scale = figureScale(p, canvas.height * 0.42);
  const last = trace.observed[trace.observed.length - 1];
  const steps = trace.simulated.length;
  const css = getComputedStyle(document.documentElement);
  stickFigure(ctx, p, last, canvas.width * 0.25, canvas.height * 0.5, scale, css.getPropertyValue("--observed").trim() || "#1f77b4");
  ctx.fillStyle = "#374151";
  ctx.fillText("now", canvas.width * 0.25 - 12, canvas.height - 8);
  // One frame of the continuation per tick, a short pause at its end, then again.
  const step = steps ? tick % (steps + 10) : 0;
  const shown = Math.min(step, steps - 1);
  if (steps) {
    stickFigure(ctx, p, trace.simulated[shown], canvas.width * 0.72, canvas.height * 0.5, scale, css.getPropertyValue("--simulated").trim() || "#ff7f0e");
    ctx.fillStyle = "#374151";
    ctx.fillText(`imagined: ${shown + 1} of ${steps} frames ahead`, canvas.width * 0.5, canvas.height - 8);
  } else {
    ctx.fillText("nothing simulated (the action is complete)", canvas.width * 0.5, canvas.height - 8);
  }
  canvas.dataset.steps = String(steps);
  canvas.dataset.step = String(shown);
}

// Pixels per posture unit so that the model's tallest posture fits half the canvas height.
function figureScale(p, half) {
  if (p.scale === undefined) {
    let extent = 1e-6;
    for (const [x, y, z] of p.positions) extent = Math.max(extent, Math.abs(y), Math.hypot(x, z));
    p.scale = 1 / extent;
  }
  return half * p.scale;
}

// The body frame seen from the front: the person's left (+y) on the viewer's right, up (+z)
// up, each posture first turned about y until its neck is straight above the origin (the
// frame's own "up" wanders for trackers whose body centre lies between the hips).
function uprightHeight(p, base) {
  if (!p.neck.length) return (q) => q[2];
  let nx = 0, nz = 0;
  for (const j of p.neck) { nx += p.positions[base + j][0]; nz += p.positions[base + j][2]; }
  const angle = Math.atan2(nx, nz);
  const s = Math.sin(angle), c = Math.cos(angle);
  return (q) => q[0] * s + q[2] * c;
}

function stickFigure(ctx, p, neuron, cx, cy, scale, colour) {
  const base = neuron * p.joints.length;
  const height = uprightHeight(p, base);
  const at = (j) => { const q = p.positions[base + j]; return [cx + q[1] * scale, cy - height(q) * scale]; };
  ctx.strokeStyle = colour;
  ctx.lineWidth = 3;
  ctx.lineCap = "round";
  for (const [child, parent] of p.bones) {
    const [x1, y1] = at(child), [x2, y2] = at(parent);
    ctx.beginPath(); ctx.moveTo(x1, y1); ctx.lineTo(x2, y2); ctx.stroke();
  }
  ctx.fillStyle = colour;
  for (let j = 0; j < p.joints.length; j++) {
    const [x, y] = at(j);
    ctx.beginPath(); ctx.arc(x, y, 3, 0, 2 * Math.PI); ctx.fill();
  }
}

// The last minute as two lanes: what the recognizer said (an action's colour, grey for no
// action, striped for unknown) and, below, the truth the frames carry.
function drawTimeline(d) {
  const canvas = $("timeline");
  const width = Math.max(300, Math.floor(canvas.parentElement.clientWidth));
  if (canvas.width !== width) canvas.width = width;
  const ctx = canvas.getContext("2d");
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  const spans = d && Array.isArray(d.timeline) ? d.timeline : [];
  canvas.dataset.spans = String(spans.length);
  if (spans.length === 0) return;
  const pad = { l: 64, r: 8 };
  const w = canvas.width - pad.l - pad.r;
  const t1 = Math.max(...spans.map((s) => s.end_ms)), t0 = t1 - 60000;
  const x = (t) => pad.l + Math.max(0, Math.min(1, (t - t0) / 60000)) * w;
  const lanes = [{ y: 6, label: "predicted" }, { y: 38, label: "truth" }];
  ctx.fillStyle = "#6b7280"; ctx.font = "11px sans-serif";
  for (const lane of lanes) ctx.fillText(lane.label, 2, lane.y + 15);
  for (const s of spans) {
    const a = x(s.start_ms), b = Math.max(x(s.end_ms) + 2, a + 2);
    if (s.state === "no_action") ctx.fillStyle = "#e5e7eb";
    else ctx.fillStyle = PALETTE[s.action % PALETTE.length];
    ctx.fillRect(a, lanes[0].y, b - a, 22);
    if (s.state === "unknown") {
      ctx.strokeStyle = "#ffffff"; ctx.lineWidth = 1;
      for (let k = a; k < b; k += 6) { ctx.beginPath(); ctx.moveTo(k, lanes[0].y + 22); ctx.lineTo(Math.min(k + 6, b), lanes[0].y); ctx.stroke(); }
    }
    if (s.truth >= 0) { ctx.fillStyle = PALETTE[s.truth % PALETTE.length]; ctx.fillRect(a, lanes[1].y, b - a, 22); }
    if (b - a > 60 && s.state !== "no_action") {
      ctx.fillStyle = "#111827";
      // A calibrated model's confidence is a probability; a margin is shown as a number.
      const sure = d.confidence === "probability" ? ` ${Math.round(100 * s.confidence)} %` : ` ${fmt(s.confidence, 2)}`;
      ctx.fillText(className(d.classes, s.action) + (b - a > 110 ? sure : ""), a + 3, lanes[0].y + 15);
    }
  }
}

function renderBars(p, classes) {
  const scores = p.scores || [];
  const finite = scores.filter((v) => typeof v === "number" && isFinite(v));
  const lo = Math.min(0, ...finite), hi = Math.max(1e-9, ...finite);
  const bars = scores.map((v, i) => {
    const row = el("div", null, i === p.action ? "bar best" : "bar");
    const track = el("div", null, "track");
    const fill = el("div", null, "fill");
    const share = (typeof v === "number" && isFinite(v)) ? (v - lo) / (hi - lo) : 0;
    fill.style.width = `${Math.max(0, Math.min(1, share)) * 100}%`;
    track.append(fill);
    row.append(el("span", classes[i] || `class ${i}`, "name"), track, el("span", fmt(v, 3), "value"));
    return row;
  });
  $("bars").replaceChildren(...bars);
}

function cellCentre(index, cols, cell, offX, offY) {
  const r = Math.floor(index / cols), c = index % cols;
  return [offX + (c + 0.5) * cell, offY + (r + 0.5) * cell];
}

function drawMap(trace) {
  const canvas = $("map");
  const ctx = canvas.getContext("2d");
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  if (!trace) {
    canvas.dataset.observedPoints = "0";
    canvas.dataset.simulatedPoints = "0";
    ctx.fillStyle = "#6b7280";
    ctx.font = "13px sans-serif";
    ctx.fillText("no trace yet", 16, 24);
    view.drawn.observed = view.drawn.simulated = 0;
    return;
  }
  const rows = trace.map_rows, cols = trace.map_cols;
  const cell = Math.min(canvas.width / cols, canvas.height / rows);
  const offX = (canvas.width - cell * cols) / 2, offY = (canvas.height - cell * rows) / 2;
  // Activity map, when sent: darker is more active.
  if (trace.activity && trace.activity.length === rows * cols) {
    const finite = trace.activity.filter((v) => typeof v === "number" && isFinite(v));
    const lo = Math.min(...finite), hi = Math.max(...finite);
    for (let i = 0; i < trace.activity.length; i++) {
      const v = trace.activity[i];
      const t = (hi > lo && typeof v === "number" && isFinite(v)) ? (v - lo) / (hi - lo) : 0;
      const g = Math.round(250 - 120 * t);
      ctx.fillStyle = `rgb(${g},${g},${Math.min(255, g + 5)})`;
      const r = Math.floor(i / cols), c = i % cols;
      ctx.fillRect(offX + c * cell, offY + r * cell, cell, cell);
    }
  }
  ctx.strokeStyle = "#eef0f3";
  ctx.lineWidth = 1;
  for (let r = 0; r <= rows; r++) { ctx.beginPath(); ctx.moveTo(offX, offY + r * cell); ctx.lineTo(offX + cols * cell, offY + r * cell); ctx.stroke(); }
  for (let c = 0; c <= cols; c++) { ctx.beginPath(); ctx.moveTo(offX + c * cell, offY); ctx.lineTo(offX + c * cell, offY + rows * cell); ctx.stroke(); }
  const observed = trace.observed.map((w) => cellCentre(w, cols, cell, offX, offY));
  const simulated = trace.simulated.map((w) => cellCentre(w, cols, cell, offX, offY));
  const css = getComputedStyle(document.documentElement);
  const blue = css.getPropertyValue("--observed").trim() || "#1f77b4";
  const orange = css.getPropertyValue("--simulated").trim() || "#ff7f0e";
  // The simulated continuation starts where observation stopped.
  const continuation = observed.length ? [observed[observed.length - 1], ...simulated] : simulated;
  path(ctx, observed, blue, 3, []);
  dots(ctx, observed, blue, Math.max(2, cell * 0.18));
  if (observed.length) {
    const [x, y] = observed[0];
    ctx.strokeStyle = blue; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.arc(x, y, Math.max(5, cell * 0.4), 0, 2 * Math.PI); ctx.stroke();
  }
  // On top: the continuation often stays close to where observation stopped.
  path(ctx, continuation, orange, 3, [6, 4]);
  dots(ctx, simulated, orange, Math.max(3, cell * 0.25));
  if (simulated.length) {
    const [x, y] = simulated[simulated.length - 1];
    ctx.strokeStyle = orange; ctx.lineWidth = 2;
    ctx.strokeRect(x - cell * 0.45, y - cell * 0.45, cell * 0.9, cell * 0.9);
  }
  canvas.dataset.observedPoints = String(observed.length);
  canvas.dataset.simulatedPoints = String(simulated.length);
  view.drawn.observed = observed.length;
  view.drawn.simulated = simulated.length;
}

function path(ctx, points, colour, width, dash) {
  if (points.length < 2) return;
  ctx.strokeStyle = colour;
  ctx.lineWidth = width;
  ctx.setLineDash(dash);
  ctx.beginPath();
  ctx.moveTo(points[0][0], points[0][1]);
  for (const [x, y] of points.slice(1)) ctx.lineTo(x, y);
  ctx.stroke();
  ctx.setLineDash([]);
}

function dots(ctx, points, colour, radius) {
  ctx.fillStyle = colour;
  for (const [x, y] of points) { ctx.beginPath(); ctx.arc(x, y, radius, 0, 2 * Math.PI); ctx.fill(); }
}

function drawHistory(d) {
  const canvas = $("history");
  // As wide as its column (setting the width also clears it).
  const width = Math.max(300, Math.floor(canvas.parentElement.clientWidth));
  if (canvas.width !== width) canvas.width = width;
  const ctx = canvas.getContext("2d");
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  const history = d ? d.history : [];
  canvas.dataset.points = String(history.length);
  view.drawn.history = history.length;
  if (history.length < 2) {
    ctx.fillStyle = "#6b7280"; ctx.font = "13px sans-serif";
    ctx.fillText("waiting for predictions…", 16, 24);
    $("history-legend").replaceChildren();
    return;
  }
  const pad = { l: 42, r: 8, t: 8, b: 22 };
  const w = canvas.width - pad.l - pad.r, h = canvas.height - pad.t - pad.b;
  const t0 = history[0].t_ms, t1 = history[history.length - 1].t_ms;
  let lo = Infinity, hi = -Infinity;
  for (const p of history) for (const v of p.scores) if (typeof v === "number" && isFinite(v)) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
  if (!(hi > lo)) { lo -= 1; hi += 1; }
  const x = (t) => pad.l + (t1 > t0 ? (t - t0) / (t1 - t0) : 1) * w;
  const y = (v) => pad.t + (1 - (v - lo) / (hi - lo)) * h;
  ctx.strokeStyle = "#d1d5db"; ctx.lineWidth = 1; ctx.fillStyle = "#6b7280"; ctx.font = "11px sans-serif";
  for (let k = 0; k <= 4; k++) {
    const v = lo + (hi - lo) * k / 4;
    ctx.beginPath(); ctx.moveTo(pad.l, y(v)); ctx.lineTo(pad.l + w, y(v)); ctx.stroke();
    ctx.fillText(v.toFixed(2), 2, y(v) + 4);
  }
  ctx.fillText(`last ${duration(t1 - t0)}`, pad.l, canvas.height - 6);
  // Final recognitions as vertical marks.
  ctx.strokeStyle = "#9ca3af"; ctx.setLineDash([2, 3]);
  for (const p of history) if (p.final) { ctx.beginPath(); ctx.moveTo(x(p.t_ms), pad.t); ctx.lineTo(x(p.t_ms), pad.t + h); ctx.stroke(); }
  ctx.setLineDash([]);
  const n = Math.max(...history.map((p) => p.scores.length));
  for (let c = 0; c < n; c++) {
    ctx.strokeStyle = PALETTE[c % PALETTE.length];
    ctx.lineWidth = c === d.prediction.action ? 2.5 : 1.2;
    ctx.beginPath();
    let started = false;
    for (const p of history) {
      const v = p.scores[c];
      if (typeof v !== "number" || !isFinite(v)) { started = false; continue; }
      if (started) ctx.lineTo(x(p.t_ms), y(v)); else { ctx.moveTo(x(p.t_ms), y(v)); started = true; }
    }
    ctx.stroke();
  }
  const legend = [];
  for (let c = 0; c < n; c++) {
    const s = el("span", d.classes[c] || `class ${c}`);
    s.style.setProperty("--c", PALETTE[c % PALETTE.length]);
    legend.push(s);
  }
  $("history-legend").replaceChildren(...legend);
}

function renderHealth(s) {
  const cards = s.recognizers.map((r) => {
    const card = el("div", null, `recognizer ${r.alive ? "alive" : "gone"}`);
    const title = el("div", null, "name");
    title.append(el("span", null, "dot"), el("span", r.recognizer_id));
    card.append(title);
    card.append(el("div", r.alive ? `up (token seen ${duration(r.for_ms)} ago)` : `gone for ${duration(r.for_ms)}`, "muted"));
    const dl = el("dl");
    const add = (k, v, warn) => { dl.append(el("dt", k), el("dd", v, warn ? "warn" : "")); };
    if (r.model) {
      // A vote's maps are alike in size; older recognizers send no `members` (one model).
      const vote = r.model.members > 1 ? `, ${r.model.members} voting` : "";
      add("model", `${r.model.architecture}, ${r.model.classes.length} actions, map ${r.model.map_rows}×${r.model.map_cols}${vote}`);
      add("horizon", `${r.model.horizon_frames} frames`);
    }
    if (r.uptime_ms !== null && r.uptime_ms !== undefined) add("uptime", duration(r.uptime_ms));
    if (r.frames_per_second !== null && r.frames_per_second !== undefined) add("frames/s", fmt(r.frames_per_second, 0));
    if (r.open_streams !== null && r.open_streams !== undefined) add("open streams", r.open_streams);
    const c = r.counters;
    if (c) {
      add("received", c.frames_received);
      add("accepted", c.frames_accepted);
      const rejected = Object.values(c.frames_rejected).reduce((a, b) => a + b, 0);
      const reasons = Object.entries(c.frames_rejected).map(([k, v]) => `${k} ${v}`).join(", ");
      add("rejected", rejected ? `${rejected} (${reasons})` : "0", rejected > 0);
      add("missing", c.frames_missing, c.frames_missing > 0);
      if (c.payloads_rejected) add("bad payloads", c.payloads_rejected, true);
      add("predictions", c.predictions_published);
      add("finals", c.finals_published);
    }
    if (r.status_age_ms !== null && r.status_age_ms !== undefined) add("status", `${duration(r.status_age_ms)} old`, r.status_age_ms > 5000);
    else add("status", "no answer yet", true);
    card.append(dl);
    return card;
  });
  const box = $("recognizers");
  if (cards.length) box.replaceChildren(...cards);
  else box.replaceChildren(el("p", "No recognizer seen yet.", "muted"));
  const rx = s.received;
  const accuracy = rx.finals_labelled > 0 ? ` · ${fmt(100 * rx.finals_correct / rx.finals_labelled, 1)} % of ${rx.finals_labelled} labelled finals correct` : "";
  const problems = rx.undecodable + rx.traces_refused + rx.bad_status_replies;
  $("received").textContent = `${rx.predictions} predictions, ${rx.traces} traces, ${rx.finals} finals${accuracy}` +
    (problems ? ` · ${rx.undecodable} undecodable, ${rx.traces_refused} traces refused, ${rx.bad_status_replies} bad status replies` : "");
}

poll();
