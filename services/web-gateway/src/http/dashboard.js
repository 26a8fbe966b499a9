"use strict";
const $ = (id) => document.getElementById(id);
const LAYERS = { trajectory: "combined", obstacles: "obstacles", visited: "visited", explored: "explored" };
let state = null, authorized = false, socket = null, pollTimer = null, retryMs = 1000;
const images = {};           // layer -> { key, img }
let loadingKey = {};
let path = { revision: -1, next: 0, points: [] }, pathLoading = false;
let track = { generation: -1, points: [] }, trackLoading = false;
let history = [], historyCount = -1, historyLoading = false;
let viewing = null;          // null: live; else an index into history
// The mission's garden (GeoJSON from /api/garden): undefined while unknown,
// null when the mission's map is not a garden.
let garden;

function fmt(v, digits) {
  if (v === null || v === undefined || (typeof v === "number" && !isFinite(v))) return "-";
  if (typeof v === "number") return digits === undefined ? String(v) : v.toFixed(digits);
  return String(v);
}
function clock(s) {
  if (typeof s !== "number" || !isFinite(s)) return "-";
  s = Math.max(0, Math.round(s));
  const h = Math.floor(s / 3600), m = Math.floor(s / 60) % 60, ss = s % 60;
  return String(h).padStart(2, "0") + ":" + String(m).padStart(2, "0") + ":" + String(ss).padStart(2, "0");
}

// Fills a two-column table; rows with the same keys are updated in place,
// so the page does not flicker and a selection survives the updates.
function fillTable(table, rows) {
  const keys = rows.map((r) => r[0]).join(",");
  if (table.dataset.keys !== keys) {
    table.replaceChildren(...rows.map(([key, name]) => {
      const tr = document.createElement("tr");
      const th = document.createElement("th"); th.textContent = name;
      const td = document.createElement("td"); td.id = "st-" + key;
      tr.append(th, td);
      return tr;
    }));
    table.dataset.keys = keys;
  }
  rows.forEach(([key, , value, cls]) => {
    const td = document.getElementById("st-" + key);
    if (td.textContent !== String(value)) td.textContent = value;
    td.className = cls || "";
  });
}

function say(el, text, bad) { el.textContent = text; el.className = bad ? "bad-text" : ""; }

function post(url, body) { return send("POST", url, body); }
// A request with a JSON body and its answer, by `method`.
async function send(method, url, body) {
  try {
    const r = await fetch(url, {
      method, credentials: "same-origin",
      headers: { "Content-Type": "application/json" }, body: JSON.stringify(body),
    });
    const answer = await r.json().catch(() => ({}));
    return { ok: r.ok, status: r.status, answer };
  } catch (e) {
    return { ok: false, status: 0, answer: { error: "cannot reach the gateway: " + e } };
  }
}

async function command(url, body) {
  const r = await post(url, body);
  if (r.ok) say($("message"), "sent " + r.answer.action + " (#" + r.answer.seq + ")");
  else say($("message"), r.status + ": " + (r.answer.error || "failed"), true);
}

document.querySelectorAll("[data-drive]").forEach((b) =>
  b.addEventListener("click", () => command("/api/drive", { command: b.dataset.drive })));
document.querySelectorAll("[data-autopilot]").forEach((b) =>
  b.addEventListener("click", () => command("/api/autopilot", { on: b.dataset.autopilot === "true" })));
document.addEventListener("keydown", (e) => {
  if (!authorized || e.target.tagName === "INPUT") return;
  const keys = { ArrowUp: "forward", ArrowDown: "backward", ArrowLeft: "left", ArrowRight: "right", " ": "stop", s: "scan", "+": "increase", "-": "decrease" };
  const c = keys[e.key];
  if (c) { e.preventDefault(); command("/api/drive", { command: c }); }
});
$("save-map").addEventListener("click", async () => {
  const name = $("save-name").value.trim();
  const r = await post("/api/maps/save-current", { name });
  if (r.ok) say($("save-message"), "saved as " + r.answer.name + " (" + r.answer.width + " x " + r.answer.height + " cells); see New Map");
  else say($("save-message"), r.status + ": " + (r.answer.error || "failed"), true);
});

// The owner's mowing windows: read once the mission shows a day, saved
// with Save (a bad window is refused with the reason, and nothing changes).
let scheduleLoaded = false;
async function loadSchedule() {
  scheduleLoaded = true;
  try {
    const r = await fetch("/api/schedule", { cache: "no-store" });
    if (r.ok) $("schedule-text").value = (await r.json()).schedule;
  } catch (e) { scheduleLoaded = false; }
}
$("schedule-save").addEventListener("click", async () => {
  const r = await send("PUT", "/api/schedule", { schedule: $("schedule-text").value });
  if (r.ok) { $("schedule-text").value = r.answer.schedule; say($("schedule-message"), "saved: " + r.answer.schedule); }
  else say($("schedule-message"), r.status + ": " + (r.answer.error || "failed"), true);
});

// A command's value with its unit: millimetres of a move, degrees of a turn.
function commandValue(c) {
  if (c.kind === "forward" || c.kind === "backward") return c.value + " mm";
  if (c.kind === "left" || c.kind === "right") return fmt(c.value / 1000, 1) + " deg";
  return String(c.value);
}

function render(s) {
  state = s;
  $("robot").textContent = "robot: " + (s.connected ? "connected" : "not connected");
  $("robot").className = "pill" + (s.connected ? "" : " bad");
  $("modepill").textContent = s.mode + (s.safe_stopped ? " - SAFE STOP" : "");
  $("modepill").className = "pill" + (s.safe_stopped ? " bad" : s.autopilot ? "" : " off");
  $("mode-simulation").className = s.run_mode === "simulation" ? "sel" : "";
  $("mode-arduino").className = s.run_mode === "arduino" ? "sel" : "";
  $("ap-on").classList.toggle("active", s.autopilot);
  $("ap-off").classList.toggle("active", !s.autopilot);
  renderBanner(s);
  const m = s.mission, op = s.operator.last_command, pc = m.last_command, p = s.pose, cov = s.coverage, t = s.truth;
  // The manual step, once the planner has said it.
  $("manual-step").textContent = m.manual_step_mm
    ? "step " + fmt(m.manual_step_mm / 1000, 2) + " m / " + fmt(m.manual_turn_deg, 0) + " deg"
    : "step -";
  const rows = [
    ["connected", "Connected", s.connected ? "YES" : "NO"],
    ["server", "Server status", s.server_status.toUpperCase()],
    ["address", "Address", s.address],
    ["sent", "Command sent", op ? op.action.toUpperCase() + " (#" + op.seq + ")" : "-"],
    ["planner-command", "Planner command", pc ? pc.id + ") " + pc.kind.toUpperCase() + ": " + commandValue(pc) : "-"],
    ["mower-mode", "Lawn mower mode", s.mode.toUpperCase()],
    ["strategy", "Plan strategy", m.planner || "-"],
    ["map", "Map", s.map_name],
    ["mission", "Mission", m.state + ", " + m.waypoints_done + "/" + m.waypoints_total + " waypoints (" + fmt(m.progress_pct, 1) + " %)"],
    ["time", "Mission time", s.record ? clock(s.record.mission_time_s) : "-"],
    ["pose", "Pose", p.age_ms === null ? "-" : "x " + fmt(p.x, 2) + " m, y " + fmt(p.y, 2) + " m, " + fmt(p.theta_deg, 0) + " deg"],
    ["pose-std", "Pose std", p.age_ms === null ? "-" : fmt(p.std_x_m, 2) + " / " + fmt(p.std_y_m, 2) + " m, " + fmt(p.std_theta_deg, 1) + " deg"],
    ["visited", "Visited", cov ? fmt(cov.visited_pct, 1) + " % (" + cov.visited_cells + " of " + cov.free_cells + " free cells)" : "-"],
    ["explored", "Explored", cov ? fmt(cov.explored_pct, 1) + " % of the map" : "-"],
  ];
  if (t) {
    rows.push(["truth-coverage", "True coverage", fmt(t.coverage_pct, 1) + " % (" + t.mowed_cells + "/" + t.reachable_cells + ")"]);
    rows.push(["safety", "Collisions / outside", t.collisions + " / " + t.outside_area_cells]);
    rows.push(["pose-error", "Pose error", "rms " + fmt(t.pose_rms_error_m, 3) + " m, max " + fmt(t.pose_max_error_m, 3) + " m"]);
  }
  if (s.sensors) rows.push(["ultrasonic", "Ultrasonic (mm)", s.sensors.ultrasonic_mm.join(" ")]);
  if (s.sensors) rows.push(["blade", "Blade", s.sensors.blade ? "on" : "off"]);
  fillTable($("status"), rows);
  renderDay(m.day, s.sensors);
  const l = s.link, c = s.commands;
  const msg = l ? [
    ["link", "Link", (l.connected ? "up" : "down") + ", epoch " + l.epoch],
    ["frames", "Sent / received", l.sent + " / " + l.received],
    ["answers", "Reports / ACK / NAK", l.reports + " / " + l.acks + " / " + l.naks],
    ["done", "Done / retransmits", l.done + " / " + l.retransmits],
    ["errors", "Bad frames / undelivered", l.bad_frames + " / " + l.undelivered],
  ] : [["link", "Link", "no counters yet"]];
  msg.push(["turns", "Turns (left / right)", (c.left + c.right) + " (" + c.left + " / " + c.right + ")"]);
  msg.push(["forward", "Forward", c.forward + " (" + fmt(c.forward_mm / 1000, 1) + " m)"]);
  msg.push(["backward", "Backward", c.backward + " (" + fmt(c.backward_mm / 1000, 1) + " m)"]);
  msg.push(["stops-scans", "Stops / scans", c.stops + " / " + c.scans]);
  msg.push(["blade-commands", "Blade on / off", c.blade_on + " / " + c.blade_off]);
  fillTable($("messages"), msg);
  renderServices(s.services);
  renderZones(s.zones || [], s.mission);
  if (s.path.revision !== path.revision) loadPath(); else path.next = s.path.next;
  if (s.record) {
    if (s.record.track_generation !== track.generation || s.record.track_points > track.points.length) later.track();
    if (s.record.snapshots !== historyCount) loadHistory();
  }
  if (viewing === null) later.layers();
  draw();
}

// The mower's day: what it does, the battery, the next mowing window.
function renderDay(d, sensors) {
  $("day-section").style.display = d ? "block" : "none";
  if (!d) return;
  if (!scheduleLoaded) loadSchedule();
  const win = d.minutes_to_window === null ? "none in the schedule"
    : d.minutes_to_window === 0 ? "open now"
    : "in " + clock(d.minutes_to_window * 60);
  const rows = [
    ["day-activity", "Activity", d.activity + (d.home_reason && d.activity !== "mowing" ? " (" + d.home_reason + ")" : "")],
    ["day-battery", "Battery", fmt(d.battery_pct, 0) + " %" + (sensors ? ", " + fmt(sensors.battery_v, 2) + " V" : "")],
    ["day-window", "Mowing window", win],
    ["day-dockings", "Dockings made / tried", d.dockings_made + " / " + d.dockings_tried],
    ["day-resumes", "Resumed", d.resumes + " times"],
  ];
  if (sensors) rows.push(["day-sensors", "Rain / lifted", (sensors.rain ? "wet" : "dry") + " / " + (sensors.lifted ? "LIFTED" : "no")]);
  fillTable($("day"), rows);
}

function renderBanner(s) {
  const b = $("banner");
  if (!s.safe_stopped) { b.style.display = "none"; return; }
  const failed = s.services.filter((x) => x.state === "failed").map((x) => x.name + (x.last_exit ? " (" + x.last_exit + ")" : ""));
  b.replaceChildren();
  b.append("The robot was stopped safely: motors stopped, autopilot off.");
  const small = document.createElement("small");
  small.textContent = failed.length ? "Restarting too often, given up: " + failed.join(", ") + ". The other services keep running." : "The supervisor or the planner stopped the mission.";
  b.append(small);
  b.style.display = "block";
}

function renderServices(services) {
  const head = document.createElement("tr");
  ["Service", "State", "PID", "Uptime", "Restarts", "Last exit"].forEach((h) => {
    const th = document.createElement("th"); th.textContent = h; head.append(th);
  });
  const rows = services.map((sv) => {
    const tr = document.createElement("tr");
    [sv.name, sv.state, sv.pid || "-", clock(sv.uptime_s), sv.restarts, sv.last_exit || "-"].forEach((c, i) => {
      const td = document.createElement("td"); td.textContent = c;
      if (i === 1) td.className = "state-" + sv.state;
      if (i >= 2 && i <= 4) td.className = "num";
      tr.append(td);
    });
    return tr;
  });
  if (rows.length === 0) {
    const tr = document.createElement("tr"); const td = document.createElement("td");
    td.colSpan = 6; td.textContent = "no service table from the supervisor yet"; tr.append(td); rows.push(tr);
  }
  $("services").replaceChildren(head, ...rows);
}

// The zones' progress, one row per zone, updated in place; the zone the
// mission is in shows its waypoints reached.
function renderZones(zones, mission) {
  $("zones-section").style.display = zones.length ? "block" : "none";
  const table = $("zones");
  const keys = zones.map((z) => z.name).join("\u0000");
  if (table.dataset.keys !== keys) {
    const head = document.createElement("tr");
    [["Zone", ""], ["Coverage", "num"], ["Edge", "num"], ["Blade on", "num"], ["Waypoints", "num"]].forEach(([h, cls]) => {
      const th = document.createElement("th"); th.textContent = h; th.className = cls; head.append(th);
    });
    table.replaceChildren(head, ...zones.map((z, i) => {
      const tr = document.createElement("tr"); tr.id = "zone-" + i;
      const name = document.createElement("td"); name.textContent = z.name;
      tr.append(name);
      ["coverage", "edge", "length", "waypoints"].forEach((k) => {
        const td = document.createElement("td"); td.className = "num"; td.dataset.k = k; tr.append(td);
      });
      return tr;
    }));
    table.dataset.keys = keys;
  }
  zones.forEach((z, i) => {
    const cells = $("zone-" + i).querySelectorAll("td[data-k]");
    const here = mission && mission.zone === i;
    const text = [fmt(z.coverage_pct, 1) + " %", fmt(z.edge_coverage_pct, 1) + " %", fmt(z.length_m, 1) + " m",
      here ? mission.zone_waypoints_done + " / " + mission.zone_waypoints_total : ""];
    $("zone-" + i).classList.toggle("current", here);
    cells.forEach((td, k) => { if (td.textContent !== text[k]) td.textContent = text[k]; });
  });
}

async function loadGarden() {
  try {
    const r = await fetch("/api/garden", { cache: "no-store" });
    if (r.status === 404) { garden = null; return; }
    if (!r.ok) throw new Error(r.status);
    garden = await r.json();
    $("garden-legend").style.display = "flex";
    draw();
  } catch (e) { setTimeout(loadGarden, 5000); }
}

// A hatch of red lines for the no-go areas, made once.
let hatch = null;
function hatchPattern(ctx) {
  if (hatch) return hatch;
  const c = document.createElement("canvas"); c.width = c.height = 10;
  const g = c.getContext("2d");
  g.strokeStyle = "rgba(183,28,28,.8)"; g.lineWidth = 1.5;
  g.beginPath(); g.moveTo(0, 10); g.lineTo(10, 0); g.moveTo(-5, 5); g.lineTo(5, -5); g.moveTo(5, 15); g.lineTo(15, 5); g.stroke();
  hatch = ctx.createPattern(c, "repeat");
  return hatch;
}

// The garden over the map, in the map's frame: `px`, `py` map metres to
// the canvas, `ppm` is pixels per metre.
function drawGarden(ctx, px, py, ppm, dpr) {
  if (!garden || !Array.isArray(garden.features)) return;
  const polygons = (geom) => geom.type === "Polygon" ? [geom.coordinates] : geom.type === "MultiPolygon" ? geom.coordinates : [];
  const trace = (rings) => {
    ctx.beginPath();
    rings.forEach((ring) => ring.forEach(([x, y], i) => (i ? ctx.lineTo(px(x), py(y)) : ctx.moveTo(px(x), py(y)))));
    ctx.closePath();
  };
  const styles = {
    zone: { fill: "rgba(76,175,80,.18)", stroke: "#2e7d32", width: 2 },
    passage: { fill: "rgba(120,120,120,.35)", stroke: "#616161", width: 1.5 },
    no_go: { fill: "rgba(229,57,53,.28)", stroke: "#c62828", width: 2, hatch: true },
    obstacle: { fill: "#37474f", stroke: "#263238", width: 1 },
    wall: { fill: "#37474f", stroke: "#263238", width: 1 },
  };
  const order = ["zone", "passage", "no_go", "obstacle", "wall", "dock", "start"];
  const features = garden.features.filter((f) => f && f.geometry && f.properties)
    .sort((a, b) => order.indexOf(a.properties.kind) - order.indexOf(b.properties.kind));
  ctx.save();
  ctx.lineJoin = "round";
  for (const f of features) {
    const kind = f.properties.kind, geom = f.geometry, st = styles[kind];
    if (st && (geom.type === "Polygon" || geom.type === "MultiPolygon")) {
      for (const rings of polygons(geom)) {
        trace(rings);
        ctx.fillStyle = st.fill; ctx.fill("evenodd");
        if (st.hatch) { ctx.fillStyle = hatchPattern(ctx); ctx.fill("evenodd"); }
        ctx.strokeStyle = st.stroke; ctx.lineWidth = st.width * dpr; ctx.stroke();
      }
    } else if (kind === "wall" && geom.type === "LineString") {
      ctx.beginPath();
      geom.coordinates.forEach(([x, y], i) => (i ? ctx.lineTo(px(x), py(y)) : ctx.moveTo(px(x), py(y))));
      ctx.strokeStyle = "#37474f"; ctx.lineWidth = Math.max(2 * dpr, 0.10 * ppm); ctx.lineCap = "butt"; ctx.stroke();
    } else if (kind === "dock" && geom.type === "Point") {
      const [x, y] = geom.coordinates, h = (Number(f.properties.heading_deg) || 0) * Math.PI / 180;
      ctx.save();
      ctx.translate(px(x), py(y)); ctx.rotate(-h);
      const l = Math.max(6 * dpr, 0.4 * ppm), w = Math.max(4.5 * dpr, 0.3 * ppm);
      ctx.fillStyle = "#37474f"; ctx.fillRect(-l / 2, -w / 2, l, w);
      ctx.strokeStyle = "#ffeb3b"; ctx.lineWidth = Math.max(1, dpr);
      ctx.beginPath(); ctx.moveTo(-l / 2 + 2 * dpr, 0); ctx.lineTo(l / 2 - 2 * dpr, 0); ctx.stroke();
      ctx.restore();
    } else if (kind === "start" && geom.type === "Point") {
      const [x, y] = geom.coordinates;
      ctx.beginPath(); ctx.arc(px(x), py(y), 4 * dpr, 0, 2 * Math.PI);
      ctx.strokeStyle = "#1b5e20"; ctx.lineWidth = 2 * dpr; ctx.stroke();
    }
  }
  // The zones' names, at the middle of their outlines' bounds.
  ctx.font = "600 " + (12 * dpr) + "px system-ui";
  ctx.textAlign = "center"; ctx.textBaseline = "middle";
  for (const f of features) {
    if (f.properties.kind !== "zone" || typeof f.properties.name !== "string") continue;
    const ring = polygons(f.geometry)[0] && polygons(f.geometry)[0][0];
    if (!ring || !ring.length) continue;
    const xs = ring.map((p) => p[0]), ys = ring.map((p) => p[1]);
    const cx = (Math.min(...xs) + Math.max(...xs)) / 2, cy = (Math.min(...ys) + Math.max(...ys)) / 2;
    ctx.lineWidth = 3 * dpr; ctx.strokeStyle = "rgba(255,255,255,.85)"; ctx.strokeText(f.properties.name, px(cx), py(cy));
    ctx.fillStyle = "#1b5e20"; ctx.fillText(f.properties.name, px(cx), py(cy));
  }
  ctx.restore();
}

// Runs `f` at most every `ms` milliseconds, and once more after the last
// call, so the images and the trajectory follow the state without
// flooding the gateway (which limits each client's request rate).
function throttle(f, ms) {
  let last = 0, timer = null;
  return () => {
    const wait = last + ms - Date.now();
    if (wait <= 0) { last = Date.now(); f(); }
    else if (!timer) timer = setTimeout(() => { timer = null; last = Date.now(); f(); }, wait);
  };
}
const later = { layers: throttle(() => loadLayers(), 500), track: throttle(() => loadTrack(), 500) };

function loadImage(url) {
  return new Promise((ok, fail) => { const img = new Image(); img.onload = () => ok(img); img.onerror = fail; img.src = url; });
}

async function loadLayerSet(keyOf, urlOf) {
  await Promise.all(Object.entries(LAYERS).map(async ([canvas, layer]) => {
    const key = keyOf(layer);
    if ((images[canvas] && images[canvas].key === key) || loadingKey[canvas] === key) return;
    loadingKey[canvas] = key;
    try {
      const img = await loadImage(urlOf(layer));
      if (loadingKey[canvas] === key) images[canvas] = { key, img };
    } catch (e) { /* the next state retries */ }
    if (loadingKey[canvas] === key) loadingKey[canvas] = null;
    draw();
  }));
}

function loadLayers() {
  if (!state || !state.map) return;
  const v = state.map.version;
  loadLayerSet((layer) => "live:" + layer + ":" + v, (layer) => "/api/map/" + layer + ".png?v=" + v);
}

function loadSnapshot() {
  const snap = history[viewing];
  if (!snap) return;
  loadLayerSet((layer) => "snap:" + layer + ":" + snap.id, (layer) => "/api/history/" + snap.id + "/" + layer + ".png");
}

async function getJson(url) {
  const r = await fetch(url, { cache: "no-store" });
  if (!r.ok) throw new Error(r.status);
  return r.json();
}
async function loadPath() {
  if (pathLoading) return;
  pathLoading = true;
  try { path = await getJson("/api/path"); } catch (e) { /* retried */ }
  pathLoading = false; draw();
}
async function loadTrack() {
  if (trackLoading) return;
  trackLoading = true;
  try {
    const fresh = state.record.track_generation !== track.generation;
    const t = await getJson("/api/trajectory?from=" + (fresh ? 0 : track.points.length));
    if (t.generation !== track.generation || t.from === 0) track = { generation: t.generation, points: t.points };
    else if (t.from === track.points.length) track.points = track.points.concat(t.points);
  } catch (e) { /* retried */ }
  trackLoading = false; draw();
}
async function loadHistory() {
  if (historyLoading) return;
  historyLoading = true;
  try {
    const h = await getJson("/api/history");
    history = h.snapshots;
    historyCount = history.length;
  } catch (e) { /* retried */ }
  historyLoading = false;
  navText();
}

function navText() {
  const n = history.length;
  $("h-where").textContent = viewing === null ? "live" + (n ? " (" + n + (n === 1 ? " snapshot)" : " snapshots)") : "") :
    "map " + (viewing + 1) + " of " + n + " - " + clock(history[viewing].t_s);
  $("h-live").classList.toggle("active", viewing === null);
  $("h-first").disabled = $("h-prev").disabled = n === 0 || viewing === 0;
  $("h-next").disabled = $("h-last").disabled = viewing === null;
}
function go(i) {
  if (history.length === 0) return;
  viewing = i === null ? null : Math.max(0, Math.min(history.length - 1, i));
  if (viewing === null) loadLayers(); else loadSnapshot();
  navText(); draw();
}
$("h-first").addEventListener("click", () => go(0));
$("h-prev").addEventListener("click", () => go(viewing === null ? history.length - 1 : viewing - 1));
$("h-next").addEventListener("click", () => go(viewing === null ? null : viewing + 1 >= history.length ? null : viewing + 1));
$("h-last").addEventListener("click", () => go(history.length - 1));
$("h-live").addEventListener("click", () => go(null));

function draw() {
  const snap = viewing === null ? null : history[viewing];
  const g = state && state.map;
  $("maptime").textContent = snap ? "snapshot at " + clock(snap.t_s) : state && state.record ? clock(state.record.mission_time_s) : "";
  for (const canvas of Object.keys(LAYERS)) drawOne(canvas, g, snap);
}

function drawOne(name, g, snap) {
  const canvas = $("cv-" + name);
  const dpr = window.devicePixelRatio || 1;
  const w = Math.max(1, Math.round(canvas.clientWidth * dpr)), h = Math.max(1, Math.round(canvas.clientHeight * dpr));
  if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
  const ctx = canvas.getContext("2d");
  ctx.setTransform(1, 0, 0, 1, 0, 0);
  ctx.fillStyle = "#b0b6ad";
  ctx.fillRect(0, 0, w, h);
  const entry = images[name];
  if (!g || !entry) {
    ctx.fillStyle = "#fff";
    ctx.font = (15 * dpr) + "px system-ui";
    ctx.fillText(state ? "waiting for the map..." : "waiting for the gateway...", 14 * dpr, 26 * dpr);
    return;
  }
  const img = entry.img;
  const scale = Math.min(w / img.width, h / img.height);
  const ox = (w - img.width * scale) / 2, oy = (h - img.height * scale) / 2;
  ctx.imageSmoothingEnabled = false;
  ctx.drawImage(img, ox, oy, img.width * scale, img.height * scale);
  const px = (x) => ox + ((x - g.origin_x) / g.resolution_m) * scale;
  const py = (y) => oy + (img.height - (y - g.origin_y) / g.resolution_m) * scale;
  const line = (pts, color, width) => {
    if (pts.length < 2) return;
    ctx.lineWidth = width; ctx.strokeStyle = color; ctx.lineJoin = "round"; ctx.beginPath();
    pts.forEach(([x, y], i) => (i ? ctx.lineTo(px(x), py(y)) : ctx.moveTo(px(x), py(y))));
    ctx.stroke();
  };
  // The mower's body is a disk of about 0.25 m; the marker is as long.
  const size = Math.max((name === "trajectory" ? 7 : 5) * dpr, (0.16 / g.resolution_m) * scale);
  if (name === "trajectory") {
    drawGarden(ctx, px, py, scale / g.resolution_m, dpr);
    if (!snap) {
      const pts = path.points || [];
      line(pts, "rgba(21,101,192,.3)", Math.max(1, dpr));
      const from = Math.min(Math.max(path.next - 1, 0), Math.max(pts.length - 1, 0));
      line(pts.slice(from), "#1565c0", Math.max(1.5, 1.5 * dpr));
    }
    const driven = snap ? track.points.slice(0, snap.track_len) : track.points;
    line(driven, "#ff8f00", Math.max(2, 2.5 * dpr));
  }
  if (snap) {
    triangle(ctx, px(snap.pose[0]), py(snap.pose[1]), snap.pose[2], size, "#d32f2f", true);
    return;
  }
  if (state.truth) triangle(ctx, px(state.truth.x), py(state.truth.y), state.truth.theta, size, "#6a1b9a", false);
  if (state.pose.age_ms !== null) triangle(ctx, px(state.pose.x), py(state.pose.y), state.pose.theta, size, "#d32f2f", true);
}

function triangle(ctx, x, y, theta, size, color, filled) {
  ctx.save();
  ctx.translate(x, y);
  ctx.rotate(-theta); // world yaw is counter-clockwise; canvas y points down
  ctx.beginPath();
  ctx.moveTo(size, 0);
  ctx.lineTo(-size * 0.6, size * 0.55);
  ctx.lineTo(-size * 0.6, -size * 0.55);
  ctx.closePath();
  ctx.lineWidth = 2;
  ctx.strokeStyle = filled ? "#fff" : color;
  if (filled) { ctx.fillStyle = color; ctx.fill(); }
  ctx.stroke();
  ctx.restore();
}

function setLive(text, ok) {
  $("live").textContent = text;
  $("live").className = "pill" + (ok ? "" : " bad");
}

function setAuthorized(yes) {
  authorized = yes;
  $("login").style.display = yes ? "none" : "block";
  document.querySelectorAll("[data-drive], [data-autopilot], #save-map, #schedule-save").forEach((b) => (b.disabled = !yes));
}

async function poll() {
  try {
    const r = await fetch("/api/state", { cache: "no-store" });
    if (r.ok) { render(await r.json()); setLive("read-only (polling)", true); }
    else setLive("offline", false);
  } catch (e) { setLive("offline", false); }
}

async function connect() {
  let yes = false;
  try {
    const r = await fetch("/api/session", { cache: "no-store" });
    yes = r.ok && (await r.json()).authorized === true;
  } catch (e) { setLive("offline", false); }
  setAuthorized(yes);
  if (!yes) {
    if (!pollTimer) pollTimer = setInterval(poll, 1000);
    poll();
    setTimeout(connect, 10000);
    return;
  }
  if (pollTimer) { clearInterval(pollTimer); pollTimer = null; }
  const scheme = location.protocol === "https:" ? "wss://" : "ws://";
  socket = new WebSocket(scheme + location.host + "/api/live");
  socket.onopen = () => { retryMs = 1000; setLive("live", true); };
  socket.onmessage = (e) => { try { render(JSON.parse(e.data)); } catch (err) { /* skip a bad message */ } };
  socket.onclose = () => {
    setLive("reconnecting...", false);
    socket = null;
    setTimeout(connect, retryMs);
    retryMs = Math.min(retryMs * 2, 10000);
  };
}

window.addEventListener("resize", draw);
navText();
draw();
loadGarden();
connect();
