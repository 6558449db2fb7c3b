// The viewer over `swgraph ui`'s API: one frame of any image output with mattes over it, the timeline, and
// a Track node's skeleton to drag; Apply keys the pose at the frame and the server runs the graph again.
"use strict";
const token = new URLSearchParams(location.search).get("token") || "";
const $ = (id) => document.getElementById(id);
const TINTS = [[80, 140, 255], [60, 255, 120], [255, 90, 200], [255, 220, 60]];
const JOINT_RADIUS = 6;  // px on screen: how near a press must be to take a joint

const ui = {
  graph: null, frame: 0, first: 0, last: 0,
  base: null, overlays: [], track: null,
  plate: null, mattes: {},   // the frame's images as drawn
  pose: null, tracked: null, keyed: false, edited: false,
  joints: [], dragging: -1,
  flags: null, running: null, loadedFrame: null, busyRefresh: false,
  paintNode: null, paint: null, paintSelected: -1,  // a DepthPaint's script, as the server read it
};
window.swgraphUI = ui;  // for scripts and the browser test

function api(path, options) {
  const sep = path.includes("?") ? "&" : "?";
  return fetch(`${path}${sep}token=${encodeURIComponent(token)}`, options);
}

async function errorText(r) {
  try { return (await r.json()).error; } catch (e) { return `${r.status} ${r.statusText}`; }
}

function status(text, bad) {
  $("status").textContent = text;
  $("status").className = bad ? "error" : "";
}

function imageUrl(port, frame, channel) {
  const [node, output] = port.split(".");
  return `/api/image/${node}/${output}/${frame}.png` + (channel ? `?channel=${channel}` : "");
}

function loadImage(port, frame, channel) {
  return api(imageUrl(port, frame, channel)).then(async (r) => {
    if (!r.ok) throw new Error(await errorText(r));
    const blob = await r.blob();
    const bitmap = await createImageBitmap(blob);
    return bitmap;
  });
}

// ---- drawing -------------------------------------------------------------------------------------------------
function tinted(bitmap, tint) {
  const c = document.createElement("canvas");
  c.width = bitmap.width; c.height = bitmap.height;
  const g = c.getContext("2d");
  g.drawImage(bitmap, 0, 0);
  const d = g.getImageData(0, 0, c.width, c.height);
  const p = d.data;
  for (let i = 0; i < p.length; i += 4) {
    const a = p[i];  // the matte, grey
    p[i] = tint[0]; p[i + 1] = tint[1]; p[i + 2] = tint[2]; p[i + 3] = a * 0.45;
  }
  g.putImageData(d, 0, 0);
  return c;
}

function draw() {
  const canvas = $("view"), g = canvas.getContext("2d");
  if (ui.plate) {
    if (canvas.width !== ui.plate.width || canvas.height !== ui.plate.height) {
      canvas.width = ui.plate.width; canvas.height = ui.plate.height;
    }
    g.drawImage(ui.plate, 0, 0);
  } else {
    g.fillStyle = "#000"; g.fillRect(0, 0, canvas.width, canvas.height);
  }
  ui.overlays.forEach((o, i) => {
    if (o.on && ui.mattes[o.port]) g.drawImage(ui.mattes[o.port], 0, 0);
  });
  if (ui.paint && ui.base === ui.paint.image) drawRegions(g);
  if (ui.pose && $("show-skeleton").checked) drawSkeleton(g);
}

// The script's regions over its still: each polygon outlined, a seed a dot, the selected op's region filled.
function drawRegions(g) {
  const regions = {};
  ui.paint.ops.forEach((op, i) => { if (op.op === "region") regions[op.name] = op; });
  ui.paint.ops.forEach((op, i) => {
    const shape = op.op === "region" ? op : (op.region ? regions[op.region] : (op.polygon || op.seed ? op : null));
    if (!shape) return;
    const selected = i === ui.paintSelected;
    g.lineWidth = selected ? 3 : 1.5;
    g.strokeStyle = selected ? "#6cf" : "rgba(120,220,255,0.7)";
    if (shape.polygon) {
      g.beginPath();
      shape.polygon.forEach(([x, y], k) => (k ? g.lineTo(x, y) : g.moveTo(x, y)));
      g.closePath(); g.stroke();
      if (selected) { g.fillStyle = "rgba(100,200,255,0.25)"; g.fill(); }
    } else if (shape.seed) {
      g.beginPath(); g.arc(shape.seed[0], shape.seed[1], selected ? 7 : 5, 0, 2 * Math.PI);
      g.fillStyle = "rgba(100,200,255,0.8)"; g.fill();
    }
  });
}

function drawSkeleton(g) {
  const s = $("view").width / $("view").getBoundingClientRect().width;  // canvas px per screen px
  g.lineWidth = 2 * s;
  g.strokeStyle = ui.edited ? "#fd3" : "#fff";
  for (const [name, [[x0, y0], [x1, y1]]] of Object.entries(ui.pose.links)) {
    g.beginPath(); g.moveTo(x0, y0); g.lineTo(x1, y1); g.stroke();
  }
  ui.joints.forEach((j, i) => {
    g.beginPath();
    g.arc(j.x, j.y, JOINT_RADIUS * s * (i === ui.dragging ? 1.4 : 1), 0, 2 * Math.PI);
    g.fillStyle = i === ui.dragging ? "#fd3" : "rgba(255,255,255,0.6)";
    g.fill();
    g.strokeStyle = "#000"; g.lineWidth = 1 * s; g.stroke();
  });
}

function drawTimeline() {
  const c = $("timeline"), g = c.getContext("2d");
  const w = c.clientWidth;
  if (c.width !== w) c.width = w;
  const n = ui.last - ui.first + 1, cell = w / n;
  g.fillStyle = "#333"; g.fillRect(0, 0, w, c.height);
  const keys = (ui.graph && ui.track) ? ui.graph.tracks[ui.track].keys : [];
  for (let i = 0; i < n; i++) {
    const x = i * cell;
    const f = ui.flags;
    if (f && f.flagged[i] !== null) {
      g.fillStyle = "#555"; g.fillRect(x, 6, Math.max(cell, 1), c.height - 12);
      if (f.flagged[i] > 0) { g.fillStyle = "#e33"; g.fillRect(x, 6, Math.max(cell, 2), c.height - 12); }
      if (f.auto_restart[i] > 0) { g.fillStyle = "#f90"; g.fillRect(x, 0, Math.max(cell, 2), 6); }
    }
    if (keys.includes(ui.first + i)) { g.fillStyle = "#fd3"; g.fillRect(x, c.height - 6, Math.max(cell, 3), 6); }
  }
  g.strokeStyle = "#fff"; g.lineWidth = 2;  // the frame on screen, outlined so its marks show
  g.strokeRect((ui.frame - ui.first) * cell + 1, 1, Math.max(cell - 2, 2), c.height - 2);
}

// ---- the skeleton's joints: link ends that meet are one joint ---------------------------------------------------
function jointsOf(pose) {
  const joints = [];
  for (const [name, ends] of Object.entries(pose.links)) {
    ends.forEach(([x, y], end) => {
      let j = joints.find((q) => Math.hypot(q.x - x, q.y - y) < 0.75);
      if (!j) { j = { x, y, members: [] }; joints.push(j); }
      j.members.push([name, end]);
    });
  }
  return joints;
}

function moveJoint(i, x, y) {
  const j = ui.joints[i];
  j.x = x; j.y = y;
  for (const [name, end] of j.members) ui.pose.links[name][end] = [x, y];
  ui.edited = true;
  buttons();
}

ui.jointScreenPosition = (i) => {  // a joint's position in the page (CSS px), for the browser test
  const r = $("view").getBoundingClientRect(), s = r.width / $("view").width;
  return { x: r.left + ui.joints[i].x * s, y: r.top + ui.joints[i].y * s };
};

function canvasPoint(ev) {
  const r = $("view").getBoundingClientRect(), s = $("view").width / r.width;
  return { x: (ev.clientX - r.left) * s, y: (ev.clientY - r.top) * s, s };
}

$("view").addEventListener("mousedown", (ev) => {
  if (!ui.pose || !$("show-skeleton").checked) return;
  const p = canvasPoint(ev);
  let best = -1, dist = JOINT_RADIUS * 1.5 * p.s;
  ui.joints.forEach((j, i) => {
    const d = Math.hypot(j.x - p.x, j.y - p.y);
    if (d < dist) { best = i; dist = d; }
  });
  ui.dragging = best;
  if (best >= 0) { ev.preventDefault(); draw(); }
});
window.addEventListener("mousemove", (ev) => {
  if (ui.dragging < 0) return;
  const p = canvasPoint(ev);
  moveJoint(ui.dragging, Math.round(p.x * 100) / 100, Math.round(p.y * 100) / 100);
  draw();
});
window.addEventListener("mouseup", () => {
  if (ui.dragging >= 0) { ui.dragging = -1; draw(); }
});

// ---- loading a frame -------------------------------------------------------------------------------------------
async function loadFrame() {
  const frame = ui.frame;
  document.body.dataset.loaded = "";
  $("frame").textContent = frame;
  drawTimeline();
  const want = [];
  $("message").textContent = "";
  want.push(loadImage(ui.base, frame).then((b) => { if (frame === ui.frame) ui.plate = b; }));
  ui.overlays.forEach((o, i) => {
    if (!o.on) return;
    want.push(loadImage(o.port, frame, "A").then((b) => {
      if (frame === ui.frame) ui.mattes[o.port] = tinted(b, TINTS[i % TINTS.length]);
    }).catch((e) => { if (frame === ui.frame) delete ui.mattes[o.port]; throw e; }));
  });
  if (ui.track && !(ui.edited && ui.pose && ui.pose.frame === frame)) {
    want.push(api(`/api/pose/${ui.track}/${frame}`).then(async (r) => {
      if (!r.ok) throw new Error(await errorText(r));
      const doc = await r.json();
      if (frame !== ui.frame) return;
      ui.pose = doc; ui.tracked = JSON.parse(JSON.stringify(doc.links)); ui.keyed = doc.keyed;
      ui.edited = false; ui.joints = jointsOf(doc);
    }).catch((e) => { if (frame === ui.frame) { ui.pose = null; ui.joints = []; } throw e; }));
  }
  const results = await Promise.allSettled(want);
  if (frame !== ui.frame) return;
  const failed = results.filter((r) => r.status === "rejected");
  $("message").textContent = failed.length ? failed[0].reason.message : "";
  draw();
  buttons();
  ui.loadedFrame = failed.length ? null : frame;
  document.body.dataset.loaded = failed.length ? "" : String(frame);
}

function seek(frame) {
  frame = Math.max(ui.first, Math.min(ui.last, frame));
  if (frame === ui.frame && ui.loadedFrame === frame) return;
  ui.frame = frame;
  ui.edited = false;
  loadFrame();
}

function buttons() {
  const running = ui.running !== null;
  $("apply").disabled = !ui.edited;
  $("reset").disabled = !ui.edited;
  $("undo").disabled = !ui.keyed || ui.edited;
  $("run").disabled = false;
  const keys = ui.track ? ui.graph.tracks[ui.track].keys : [];
  $("keys").textContent = keys.length ? keys.join(", ") : "none";
}

async function refreshGraph() {
  const r = await api("/api/graph");
  if (!r.ok) { status(await errorText(r), true); return; }
  ui.graph = await r.json();
  if (ui.track) await refreshFlags();
  buttons();
  drawTimeline();
}

async function refreshFlags() {
  if (!ui.track) return;
  const r = await api(`/api/flags/${ui.track}`);
  if (r.ok) ui.flags = await r.json();
  drawTimeline();
}

// ---- the controls --------------------------------------------------------------------------------------------
$("apply").addEventListener("click", async () => {
  const frame = ui.frame;
  const r = await api(`/api/pose/${ui.track}/${frame}`, {
    method: "PUT", headers: { "Content-Type": "application/json" },
    body: JSON.stringify({ links: ui.pose.links }),
  });
  if (!r.ok) { status(await errorText(r), true); return; }
  const done = await r.json();
  status(`keyed ${ui.track}.pose at frame ${frame}; run ${done.run} queued`);
  ui.edited = false; ui.keyed = true;
  draw();
  await refreshGraph();
});
$("reset").addEventListener("click", () => {
  ui.pose.links = JSON.parse(JSON.stringify(ui.tracked));
  ui.joints = jointsOf(ui.pose); ui.edited = false;
  draw(); buttons();
});
$("undo").addEventListener("click", async () => {
  const frame = ui.frame;
  const r = await api(`/api/pose/${ui.track}/${frame}`, { method: "DELETE" });
  if (!r.ok) { status(await errorText(r), true); return; }
  const done = await r.json();
  status(`removed the key at frame ${frame}; run ${done.run} queued`);
  ui.keyed = false;
  await refreshGraph();
});
$("run").addEventListener("click", async () => {
  const r = await api("/api/run", { method: "POST" });
  if (!r.ok) status(await errorText(r), true);
});
$("show-skeleton").addEventListener("change", draw);
$("base").addEventListener("change", () => showBase($("base").value));
$("track").addEventListener("change", () => { ui.track = $("track").value; ui.pose = null; refreshFlags(); loadFrame(); });
$("timeline").addEventListener("click", (ev) => {
  const r = $("timeline").getBoundingClientRect();
  seek(ui.first + Math.floor((ev.clientX - r.left) / r.width * (ui.last - ui.first + 1)));
});
window.addEventListener("keydown", (ev) => {
  if (ev.target.tagName === "SELECT" || ev.target.tagName === "INPUT") return;
  const step = ev.shiftKey ? 10 : 1;
  if (ev.key === "ArrowRight") seek(ui.frame + step);
  else if (ev.key === "ArrowLeft") seek(ui.frame - step);
  else if (ev.key === "Home") seek(ui.first);
  else if (ev.key === "End") seek(ui.last);
  else return;
  ev.preventDefault();
});
window.addEventListener("resize", () => { draw(); drawTimeline(); });

// ---- depth painting ------------------------------------------------------------------------------------------
async function loadPaint() {
  const r = await api(`/api/paint/${ui.paintNode}`);
  if (!r.ok) { status(await errorText(r), true); return; }
  ui.paint = await r.json();
  $("paint-script").textContent = ui.paint.script;
  $("paint-base").value = ui.paint.base === null ? "" : ui.paint.base;
  $("paint-base").disabled = ui.paint.base === null;
  const list = $("paint-ops");
  list.innerHTML = "";
  ui.paint.ops.forEach((op, i) => {
    const li = document.createElement("li");
    const text = document.createElement("textarea");
    text.rows = 2; text.value = JSON.stringify(op); text.dataset.index = i;
    text.addEventListener("input", () => { $("paint-apply").disabled = false; });
    text.addEventListener("focus", () => selectOp(i));
    li.append(`${op.op}${op.name ? " " + op.name : op.region ? " on " + op.region : ""}`, text);
    li.addEventListener("click", () => selectOp(i));
    list.append(li);
  });
  $("paint-apply").disabled = true;
  draw();
}

function selectOp(i) {
  ui.paintSelected = i;
  Array.from($("paint-ops").children).forEach((li, k) => li.classList.toggle("selected", k === i));
  draw();
}

$("paint-node").addEventListener("change", () => { ui.paintNode = $("paint-node").value; loadPaint(); });
$("paint-still").addEventListener("click", () => { showBase(ui.paint.image); });
$("paint-sides").addEventListener("click", () => { showBase(ui.paint.sides); });
$("paint-base").addEventListener("input", () => { $("paint-apply").disabled = false; });
$("paint-apply").addEventListener("click", async () => {
  const ops = [];
  for (const t of $("paint-ops").querySelectorAll("textarea")) {
    try { ops.push(JSON.parse(t.value)); t.classList.remove("bad"); }
    catch (e) { t.classList.add("bad"); status(`op ${Number(t.dataset.index) + 1} is not JSON: ${e.message}`, true); return; }
  }
  const body = { ops };
  if (ui.paint.base !== null) body.base = Number($("paint-base").value);
  const r = await api(`/api/paint/${ui.paintNode}`, {
    method: "PUT", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) });
  if (!r.ok) { status(await errorText(r), true); return; }
  const done = await r.json();
  status(`wrote ${done.written}; run ${done.run} queued`);
  await loadPaint();
});

function showBase(port) {
  ui.base = port; $("base").value = port; ui.loadedFrame = null; loadFrame();
}

// ---- the server's runs ---------------------------------------------------------------------------------------
function showState(s) {
  ui.running = s.running;
  if (s.running !== null && s.progress) showProgress(s.progress);
  else if (s.running !== null) status(`run ${s.running} starting…`);
  else if (s.queued !== null) status(`run ${s.queued} queued`);
  else if (s.last) status(s.last.ok ? `run ${s.last.run} done in ${s.last.seconds.toFixed(1)} s` :
                          `run ${s.last.run} failed: ${s.last.error}`, !s.last.ok);
  else status("ready: press Run to compute the graph's outputs");
  document.body.dataset.running = s.running !== null || s.queued !== null ? "1" : "";
  buttons();
}

function showProgress(p) {
  const eta = p.eta === null ? "" : `, ${Math.ceil(p.eta)} s left`;
  status(`run ${p.run}: ${p.node} frame ${p.frame} (${p.done}/${p.total}, ${p.rate.toFixed(1)}/s${eta})`);
}

let lastRefresh = 0;
function connect() {
  const events = new EventSource(`/api/events?token=${encodeURIComponent(token)}`);
  events.addEventListener("state", (e) => showState(JSON.parse(e.data)));
  events.addEventListener("progress", (e) => {
    const p = JSON.parse(e.data);
    showProgress(p);
    // The frame on screen is redrawn once the run has gone past it (not more than once a second).
    const now = Date.now();
    if (p.frame >= ui.frame && ui.loadedFrame !== ui.frame && now - lastRefresh > 1000 && !ui.edited) {
      lastRefresh = now; loadFrame();
    }
  });
  events.addEventListener("done", async (e) => {
    const d = JSON.parse(e.data);
    await refreshGraph();
    if (!ui.edited) { ui.loadedFrame = null; await loadFrame(); }
    document.body.dataset.lastRun = String(d.run);  // after the frame on screen is the run's
  });
  events.onerror = () => status("lost the server; reconnecting…", true);
}

async function start() {
  await refreshGraph();
  if (!ui.graph) return;
  const g = ui.graph;
  $("file").textContent = g.file;
  [ui.first, ui.last] = g.range;
  ui.frame = ui.first;
  $("range").textContent = `${ui.first}-${ui.last}`;
  for (const port of g.images) $("base").add(new Option(port, port));
  ui.base = g.defaults.base || g.images[0];
  $("base").value = ui.base;
  g.defaults.overlays.forEach((port, i) => {
    const o = { port, on: true };
    ui.overlays.push(o);
    const label = document.createElement("label");
    const box = document.createElement("input");
    box.type = "checkbox"; box.checked = true;
    box.addEventListener("change", () => { o.on = box.checked; ui.loadedFrame = null; loadFrame(); });
    const swatch = document.createElement("i");
    swatch.style.cssText = `display:inline-block;width:10px;height:10px;margin:0 4px;background:rgb(${TINTS[i % TINTS.length]})`;
    label.append(box, swatch, port);
    $("overlays").append(label);
  });
  const tracks = Object.keys(g.tracks);
  for (const t of tracks) $("track").add(new Option(t, t));
  ui.track = tracks.length ? tracks[0] : null;
  if (!ui.track) $("skeleton").hidden = true;
  if (!ui.overlays.length) $("overlays").hidden = true;
  if (g.paints.length) {
    $("paint").hidden = false;
    for (const p of g.paints) $("paint-node").add(new Option(p, p));
    ui.paintNode = g.paints[0];
    await loadPaint();
  }
  await refreshFlags();
  connect();
  showState(g.run);
  loadFrame();
}
start();
