"""The live page: the robot's last camera frame and its goal image beside a top-down map of the memory (scan map,
graph, blocked edges), the node plan, the believed pose and trajectory, redrawn from server-sent events after
every step. Drawn in the browser from JSON, in the colours of `mgnav viz` pictures, so the server renders
nothing per step."""

from __future__ import annotations

import json

PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>MG-Nav live</title>
<style>
 body { font: 14px system-ui, sans-serif; margin: 12px; color: #222; }
 header { display: flex; gap: 16px; align-items: baseline; }
 #main { display: flex; gap: 16px; align-items: flex-start; margin-top: 8px; }
 #side { display: flex; flex-direction: column; gap: 8px; }
 #side img { width: 256px; height: 256px; image-rendering: pixelated; border: 1px solid #ccc; background: #eee; }
 canvas { border: 1px solid #ccc; background: #fff; }
 table { border-collapse: collapse; } td { padding: 1px 8px 1px 0; vertical-align: top; }
 td:first-child { color: #666; }
 .legend span { display: inline-block; margin-right: 12px; }
 .legend i { display: inline-block; width: 10px; height: 10px; margin-right: 4px; }
 #sessions a { margin-right: 8px; }
</style></head>
<body data-session="">
<header><h2 style="margin:0">MG-Nav live</h2><span id="status">connecting</span><span id="sessions"></span></header>
<div id="main">
 <canvas id="map" width="640" height="560" data-step="-1" data-points="0"></canvas>
 <div id="side">
  <div>camera<br><img id="frame" alt="last camera frame"></div>
  <div>goal<br><img id="goal" alt="goal image"></div>
  <table id="facts"></table>
 </div>
</div>
<div class="legend" id="legend"></div>
<script>
const FIXED = __SESSION__;
const params = new URLSearchParams(location.search);
const token = params.get("token");
function url(path, extra) {
  const q = new URLSearchParams(extra || {});
  if (token) q.set("token", token);
  const s = q.toString();
  return s ? path + (path.includes("?") ? "&" : "?") + s : path;
}
let sid = null, map = null, view = null, trajectory = [], stream = null;
const canvas = document.getElementById("map"), ctx = canvas.getContext("2d");

function frameOf() {  // world (x, z) -> canvas pixels, fitted once per map
  const pts = map.nodes.concat(map.scan);
  let x0 = Infinity, z0 = Infinity, x1 = -Infinity, z1 = -Infinity;
  for (const [x, z] of pts) { x0 = Math.min(x0, x); x1 = Math.max(x1, x); z0 = Math.min(z0, z); z1 = Math.max(z1, z); }
  if (!isFinite(x0)) { x0 = z0 = -1; x1 = z1 = 1; }
  const m = 0.5, s = Math.min(canvas.width / (x1 - x0 + 2 * m), canvas.height / (z1 - z0 + 2 * m));
  map.px = ([x, z]) => [(x - x0 + m) * s, (z - z0 + m) * s];
  map.scale = s;
}

function line(points, colour, width) {
  if (points.length < 2) return;
  ctx.strokeStyle = colour; ctx.lineWidth = width; ctx.beginPath();
  points.forEach((p, i) => { const [u, v] = map.px(p); i ? ctx.lineTo(u, v) : ctx.moveTo(u, v); });
  ctx.stroke();
}
function dot(p, colour, r) {
  const [u, v] = map.px(p); ctx.fillStyle = colour; ctx.beginPath(); ctx.arc(u, v, r, 0, 2 * Math.PI); ctx.fill();
}

function draw() {
  const c = map.colours, st = view ? view.state : {};
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  ctx.fillStyle = "#9a9a9a";
  for (const p of map.scan) { const [u, v] = map.px(p); ctx.fillRect(u - 1, v - 1, 2, 2); }
  const blocked = new Set((st.blocked_edges || []).map(([a, b]) => Math.min(a, b) + "-" + Math.max(a, b)));
  for (const [a, b] of map.edges) {
    const shut = blocked.has(Math.min(a, b) + "-" + Math.max(a, b));
    line([map.nodes[a], map.nodes[b]], shut ? c.blocked : c.edge, shut ? 3 : 2);
  }
  map.nodes.forEach((p) => dot(p, c.node, 4));
  if (st.pose && st.plan) line([[st.pose[0], st.pose[1]]].concat(st.plan.map((n) => map.nodes[n])), c.plan, 3);
  line(trajectory, c.trajectory, 2);
  if (st.goal_node !== null && st.goal_node !== undefined) dot(map.nodes[st.goal_node], c.goal, 7);
  if (st.goal_pose) dot([st.goal_pose[0], st.goal_pose[1]], c.goal, 4);
  if (st.node !== null && st.node !== undefined) {
    const [u, v] = map.px(map.nodes[st.node]); ctx.strokeStyle = c.start; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.arc(u, v, 8, 0, 2 * Math.PI); ctx.stroke();
  }
  if (st.pose) {  // the believed pose: a triangle along the heading (yaw 0 looks toward -z)
    const [x, z, yaw] = st.pose, f = [-Math.sin(yaw), -Math.cos(yaw)], l = [-f[1], f[0]], s = 0.25;
    const tri = [[x + f[0] * s, z + f[1] * s], [x - f[0] * s * 0.6 + l[0] * s * 0.6, z - f[1] * s * 0.6 + l[1] * s * 0.6],
                 [x - f[0] * s * 0.6 - l[0] * s * 0.6, z - f[1] * s * 0.6 - l[1] * s * 0.6]];
    ctx.fillStyle = c.trajectory; ctx.beginPath();
    tri.forEach((p, i) => { const [u, v] = map.px(p); i ? ctx.lineTo(u, v) : ctx.moveTo(u, v); });
    ctx.closePath(); ctx.fill();
  }
  canvas.dataset.step = view ? view.step : 0;
  canvas.dataset.points = trajectory.length;
}

function facts() {
  const st = view.state, rows = [["session", sid], ["step", view.step], ["action", view.action || "-"],
    ["stopped", view.stopped], ["node", st.node], ["plan", (st.plan || []).join(" > ")], ["goal node", st.goal_node],
    ["confidence", st.localization_confidence], ["mode", st.mode], ["last leg", st.last_leg],
    ["localizing", st.localizing], ["blocked", (st.blocked_edges || []).map((e) => e.join("-")).join(", ")]];
  document.getElementById("facts").innerHTML = rows.map(([k, v]) =>
    `<tr><td>${k}</td><td>${v === null || v === undefined ? "-" : String(v).replace(/</g, "&lt;")}</td></tr>`).join("");
}

async function follow(id) {
  if (stream) stream.close();
  sid = id; view = null; trajectory = [];
  document.body.dataset.session = id || "";
  if (!id) { document.getElementById("status").textContent = "no session yet"; return; }
  const r = await fetch(url(`/sessions/${id}/map`));
  if (!r.ok) { document.getElementById("status").textContent = `map: ${r.status}`; return; }
  map = await r.json(); frameOf(); draw();
  document.getElementById("goal").src = url(`/sessions/${id}/goal`);
  document.getElementById("legend").innerHTML = [["node", "nodes"], ["edge", "edges"], ["blocked", "blocked edges"],
    ["plan", "node plan"], ["trajectory", "believed pose and trajectory"], ["goal", "goal node / placed goal"],
    ["start", "current node"]].map(([k, t]) => `<span><i style="background:${map.colours[k]}"></i>${t}</span>`).join("")
    + '<span><i style="background:#9a9a9a"></i>scan map</span>';
  stream = new EventSource(url(`/sessions/${id}/events`));
  stream.addEventListener("state", (e) => {
    view = JSON.parse(e.data);
    if (view.trajectory_from === 0) trajectory = [];
    trajectory = trajectory.concat(view.trajectory);
    document.getElementById("frame").src = url(`/sessions/${id}/frame`, {v: view.step});
    document.getElementById("status").textContent = `live: step ${view.step}`;
    facts(); draw();
  });
  stream.addEventListener("closed", () => { document.getElementById("status").textContent = "session closed"; stream.close(); });
  stream.onerror = () => { document.getElementById("status").textContent = "reconnecting"; };
}

if (FIXED) { follow(FIXED); } else {
  const list = new EventSource(url("/events"));
  list.addEventListener("sessions", (e) => {
    const d = JSON.parse(e.data);
    document.getElementById("sessions").innerHTML = d.sessions.map((s) =>
      `<a href="${url('/sessions/' + s + '/view')}">${s}</a>`).join("");
    if (d.latest !== sid) follow(d.latest);
  });
}
</script></body></html>
"""


def render_page(session_id: str | None) -> str:
    return PAGE.replace("__SESSION__", json.dumps(session_id))
