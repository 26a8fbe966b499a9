"use strict";
const $ = (id) => document.getElementById(id);
let dir = "", chosen = null, authorized = false;

function say(id, text, bad) { $(id).textContent = text; $(id).className = "msg" + (bad ? " bad" : ""); }
function describe(m) {
  if (m.kind === "garden") {
    return m.width_m.toFixed(1) + " x " + m.height_m.toFixed(1) + " m; zones " + m.zones.join(", ") + "; " +
      m.no_go_areas + " no-go, " + m.obstacles + " obstacle, " + m.walls + " wall, " + m.passages + " passage" + (m.dock ? ", a dock" : "");
  }
  return m.width + " x " + m.height + " cells, " + m.width_m.toFixed(1) + " x " + m.height_m.toFixed(1) + " m at " +
    (m.resolution_m * 100).toFixed(0) + " cm; " + m.free_cells + " free, " + m.occupied_cells + " obstacle, " + m.unknown_cells + " unknown";
}
async function answer(r) {
  const body = await r.json().catch(() => ({}));
  return r.ok ? body : Promise.reject(r.status + ": " + (body.error || r.statusText));
}

async function refresh() {
  try {
    const list = await answer(await fetch("/api/maps", { cache: "no-store" }));
    dir = list.dir;
    const cards = $("cards");
    if (!list.maps.length) { cards.replaceChildren(Object.assign(document.createElement("p"), { className: "hint", textContent: "No saved maps yet." })); return; }
    cards.replaceChildren(...list.maps.map((m) => {
      const card = document.createElement("div");
      card.className = "card" + (chosen === m.name ? " sel" : "");
      card.dataset.name = m.name;
      card.dataset.kind = m.kind;
      let picture;
      if (m.kind === "garden") {
        picture = document.createElement("canvas");
        previewGarden(picture, m.name);
      } else {
        picture = document.createElement("img"); picture.src = "/api/maps/" + encodeURIComponent(m.name) + "/image.png"; picture.alt = m.name;
      }
      const b = document.createElement("b"); b.textContent = m.name;
      const small = document.createElement("small");
      small.textContent = m.width_m.toFixed(1) + " x " + m.height_m.toFixed(1) + " m, " + (m.kind === "garden" ? "garden, " + m.zones.length + (m.zones.length === 1 ? " zone" : " zones") : m.source);
      card.append(picture, b, small);
      card.addEventListener("click", () => choose(m));
      return card;
    }));
  } catch (e) { /* keep the old list */ }
}
function choose(m) {
  chosen = m.name;
  $("chosen").style.display = "block";
  $("chosen-name").textContent = m.name;
  $("chosen-info").textContent = describe(m);
  $("chosen-cmd").textContent = m.kind === "garden" ?
    "tankerino sim --map DATA_DIR/" + dir + "/" + m.name + "/garden.geojson" + (m.picked ? " --zones " + m.mow.join(",") : "") :
    "tankerino sim --map DATA_DIR/" + dir + "/" + m.name + "/map.yaml";
  if (m.kind === "garden") openSaved(m.name);
  refresh();
}

$("c-go").addEventListener("click", async () => {
  const body = { name: $("c-name").value.trim(), width_m: Number($("c-width").value), height_m: Number($("c-height").value), resolution_cm: Number($("c-res").value || 10) };
  try {
    const r = await fetch("/api/maps/create", { method: "POST", credentials: "same-origin", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) });
    const m = await answer(r);
    say("c-msg", "created " + m.name + ": " + describe(m));
    await refresh(); choose(m);
  } catch (e) { say("c-msg", String(e), true); }
});

$("u-map").addEventListener("change", () => {
  const f = $("u-map").files[0];
  const yaml = !!f && /\.ya?ml$/i.test(f.name);
  $("u-image-row").style.display = yaml ? "block" : "none";
  $("u-res-row").style.display = yaml ? "none" : "block";
  if (f && !yaml) { // the raw image at once; the checked preview follows
    $("u-img").src = URL.createObjectURL(f);
    $("u-info").textContent = "the image as chosen; press Check to see it as a map";
    $("u-preview").style.display = "block";
  }
  if (!$("u-name").value && f) $("u-name").value = f.name.replace(/\.[^.]*$/, "").replace(/[^A-Za-z0-9_-]/g, "-").slice(0, 40);
});

function form() {
  const fd = new FormData();
  fd.append("name", $("u-name").value.trim());
  const f = $("u-map").files[0];
  if (f) fd.append("map", f, f.name);
  const img = $("u-image").files[0];
  if (img) fd.append("image", img, img.name);
  fd.append("resolution_cm", $("u-res").value || "10");
  return fd;
}
async function upload(url, saving) {
  if (!$("u-map").files[0]) { say("u-msg", "choose a map file first", true); return; }
  say("u-msg", saving ? "saving..." : "checking...");
  try {
    const r = await fetch(url, { method: "POST", credentials: "same-origin", body: form() });
    const a = await answer(r);
    $("u-img").src = a.preview;
    $("u-info").textContent = describe(a.map);
    $("u-preview").style.display = "block";
    say("u-msg", saving ? "saved as " + a.map.name : "the map is valid: " + describe(a.map));
    if (saving) { await refresh(); choose(a.map); }
  } catch (e) { say("u-msg", String(e), true); }
}
$("u-check").addEventListener("click", () => upload("/api/maps/check", false));
$("u-go").addEventListener("click", () => upload("/api/maps/upload", true));

// ---------------------------------------------------------------------------
// The garden editor. The model is a list of features in the garden's frame
// (metres, x east, y north); a polygon is a list of rings, each without its
// closing point (added back on export). Properties other than kind and name
// (border_laps, angle_deg, heading_deg, ...) and the collection's own
// members (name, note) are kept as they were read.

const POLYGON_KINDS = ["zone", "no_go", "obstacle", "wall", "passage"];
const POINT_KINDS = ["dock", "start"];
const STYLE = {
  zone: { fill: "rgba(76,175,80,.22)", stroke: "#2e7d32", swatch: "#a5d6a7" },
  passage: { fill: "rgba(120,120,120,.35)", stroke: "#616161", swatch: "#bdbdbd" },
  no_go: { fill: "rgba(229,57,53,.30)", stroke: "#c62828", swatch: "#ef9a9a", hatch: true },
  obstacle: { fill: "#455a64", stroke: "#263238", swatch: "#455a64" },
  wall: { fill: "#455a64", stroke: "#263238", swatch: "#455a64" },
  dock: { fill: "#37474f", stroke: "#263238", swatch: "#37474f" },
  start: { fill: "#fff", stroke: "#1b5e20", swatch: "#fff" },
};
const DRAW_ORDER = ["zone", "passage", "no_go", "obstacle", "wall", "dock", "start"];
const HIT_PX = 8;
const cm = (v) => Math.round(v * 100) / 100;

const ed = {
  features: [],      // {kind, props, geom: {type: "Polygon", rings} | {type: "LineString", points} | {type: "Point", point} | {type: "raw", value}}
  extra: {},         // the collection's members other than type and features
  sel: null,         // {f, ring, v} (v null: the whole feature)
  drawing: null,     // {kind, name, points}
  view: null,        // {cx, cy, ppm}
  hover: null,       // world point under the pointer
  drag: null,        // {kind: "vertex" | "pan", ...}
  savedName: null,   // the saved garden the editor shows, if any
  dirty: false,
  map: null,         // {img, g} the mission's map
  loads: 0,          // counts the garden loads asked for: only the last one is shown
};

function featureName(f) { return typeof f.props.name === "string" ? f.props.name : ""; }

function readFeature(feature) {
  if (!feature || typeof feature !== "object") throw new Error("a feature is not an object");
  const props = Object.assign({}, feature.properties || {});
  const kind = String(props.kind || "");
  const g = feature.geometry || {};
  const strip = (ring) => {
    const pts = ring.map((p) => [Number(p[0]), Number(p[1])]);
    if (pts.length > 1 && pts[0][0] === pts[pts.length - 1][0] && pts[0][1] === pts[pts.length - 1][1]) pts.pop();
    return pts;
  };
  let geom;
  if (g.type === "Polygon" && Array.isArray(g.coordinates)) geom = { type: "Polygon", rings: g.coordinates.map(strip) };
  else if (g.type === "LineString" && Array.isArray(g.coordinates)) geom = { type: "LineString", points: g.coordinates.map((p) => [Number(p[0]), Number(p[1])]) };
  else if (g.type === "Point" && Array.isArray(g.coordinates)) geom = { type: "Point", point: [Number(g.coordinates[0]), Number(g.coordinates[1])] };
  else geom = { type: "raw", value: feature.geometry };
  return { kind, props, geom };
}

function writeFeature(f) {
  const props = { kind: f.kind };
  if (featureName(f)) props.name = f.props.name;
  for (const [k, v] of Object.entries(f.props)) if (k !== "kind" && k !== "name") props[k] = v;
  let geometry;
  if (f.geom.type === "Polygon") geometry = { type: "Polygon", coordinates: f.geom.rings.map((r) => r.concat([r[0]]).map((p) => [p[0], p[1]])) };
  else if (f.geom.type === "LineString") geometry = { type: "LineString", coordinates: f.geom.points.map((p) => [p[0], p[1]]) };
  else if (f.geom.type === "Point") geometry = { type: "Point", coordinates: [f.geom.point[0], f.geom.point[1]] };
  else geometry = f.geom.value;
  return { type: "Feature", properties: props, geometry };
}

function collection() {
  const c = { type: "FeatureCollection" };
  for (const [k, v] of Object.entries(ed.extra)) c[k] = v;
  c.features = ed.features.map(writeFeature);
  return c;
}
function geojsonText() { return JSON.stringify(collection(), null, 1) + "\n"; }

// Loads a GeoJSON collection (an object) into the editor.
function loadCollection(obj, savedName) {
  if (!obj || obj.type !== "FeatureCollection" || !Array.isArray(obj.features)) throw new Error("not a GeoJSON FeatureCollection");
  const features = obj.features.map(readFeature);
  ed.extra = {};
  for (const [k, v] of Object.entries(obj)) if (k !== "type" && k !== "features") ed.extra[k] = v;
  ed.features = features;
  ed.sel = null; ed.drawing = null; ed.dirty = false;
  ed.savedName = savedName || null;
  if (savedName) $("g-save-name").value = savedName;
  fit(); changed(false);
  loadZones();
}

function changed(dirty) {
  if (dirty) ed.dirty = true;
  renderFeatures(); renderSelected(); drawEditor();
}

// --- the view: world metres <-> canvas pixels (CSS), y flipped ----------

function canvasSize() { const c = $("g-canvas"); return [Math.max(1, c.clientWidth), Math.max(1, c.clientHeight)]; }
function bounds() {
  let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
  const grow = (p) => { x0 = Math.min(x0, p[0]); y0 = Math.min(y0, p[1]); x1 = Math.max(x1, p[0]); y1 = Math.max(y1, p[1]); };
  for (const f of ed.features) {
    if (f.geom.type === "Polygon") f.geom.rings.forEach((r) => r.forEach(grow));
    else if (f.geom.type === "LineString") f.geom.points.forEach(grow);
    else if (f.geom.type === "Point") grow(f.geom.point);
  }
  if (!isFinite(x0) && ed.map && $("g-show-map").checked) {
    const g = ed.map.g;
    grow([g.origin_x, g.origin_y]); grow([g.origin_x + g.width * g.resolution_m, g.origin_y + g.height * g.resolution_m]);
  }
  if (!isFinite(x0)) return [0, 0, 20, 15];
  return [x0, y0, x1, y1];
}
function fit() {
  const [w, h] = canvasSize();
  const [x0, y0, x1, y1] = bounds();
  const pad = Math.max(0.5, 0.06 * Math.max(x1 - x0, y1 - y0));
  const ppm = Math.min(w / (x1 - x0 + 2 * pad), h / (y1 - y0 + 2 * pad));
  ed.view = { cx: (x0 + x1) / 2, cy: (y0 + y1) / 2, ppm: isFinite(ppm) && ppm > 0 ? ppm : 20 };
}
function toCanvas(p) {
  const [w, h] = canvasSize();
  return [w / 2 + (p[0] - ed.view.cx) * ed.view.ppm, h / 2 - (p[1] - ed.view.cy) * ed.view.ppm];
}
function toWorld(q) {
  const [w, h] = canvasSize();
  return [ed.view.cx + (q[0] - w / 2) / ed.view.ppm, ed.view.cy - (q[1] - h / 2) / ed.view.ppm];
}

// --- drawing -------------------------------------------------------------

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

function drawDock(ctx, at, headingDeg, ppm) {
  const h = (Number(headingDeg) || 0) * Math.PI / 180;
  ctx.save(); ctx.translate(at[0], at[1]); ctx.rotate(-h);
  const l = Math.max(8, 0.4 * ppm), w = Math.max(6, 0.3 * ppm);
  ctx.fillStyle = STYLE.dock.fill; ctx.fillRect(-l / 2, -w / 2, l, w);
  ctx.strokeStyle = "#ffeb3b"; ctx.lineWidth = 1.5;
  ctx.beginPath(); ctx.moveTo(-l / 2 + 2, 0); ctx.lineTo(l / 2 - 2, 0); ctx.lineTo(l / 2 - 5, -3); ctx.moveTo(l / 2 - 2, 0); ctx.lineTo(l / 2 - 5, 3); ctx.stroke();
  ctx.restore();
}

// Draws `features` (the editor's model) with `map` from world to canvas.
function drawFeatures(ctx, features, map, ppm, labels) {
  const order = features.map((f, i) => i).sort((a, b) => DRAW_ORDER.indexOf(features[a].kind) - DRAW_ORDER.indexOf(features[b].kind));
  ctx.lineJoin = "round";
  for (const i of order) {
    const f = features[i], st = STYLE[f.kind] || STYLE.obstacle;
    if (f.geom.type === "Polygon") {
      ctx.beginPath();
      for (const ring of f.geom.rings) {
        ring.forEach((p, k) => { const q = map(p); if (k) ctx.lineTo(q[0], q[1]); else ctx.moveTo(q[0], q[1]); });
        ctx.closePath();
      }
      ctx.fillStyle = st.fill; ctx.fill("evenodd");
      if (st.hatch) { ctx.fillStyle = hatchPattern(ctx); ctx.fill("evenodd"); }
      ctx.strokeStyle = st.stroke; ctx.lineWidth = 1.5; ctx.stroke();
    } else if (f.geom.type === "LineString") {
      ctx.beginPath();
      f.geom.points.forEach((p, k) => { const q = map(p); if (k) ctx.lineTo(q[0], q[1]); else ctx.moveTo(q[0], q[1]); });
      ctx.strokeStyle = st.fill; ctx.lineWidth = Math.max(3, 0.10 * ppm); ctx.lineCap = "butt"; ctx.stroke();
    } else if (f.geom.type === "Point" && f.kind === "dock") {
      drawDock(ctx, map(f.geom.point), f.props.heading_deg, ppm);
    } else if (f.geom.type === "Point") {
      const q = map(f.geom.point);
      ctx.beginPath(); ctx.arc(q[0], q[1], 5, 0, 2 * Math.PI);
      ctx.fillStyle = st.fill; ctx.fill(); ctx.strokeStyle = st.stroke; ctx.lineWidth = 2; ctx.stroke();
    }
  }
  if (!labels) return;
  ctx.font = "600 12px system-ui"; ctx.textAlign = "center"; ctx.textBaseline = "middle";
  for (const f of features) {
    const name = featureName(f);
    if (!name || f.geom.type !== "Polygon" || !f.geom.rings[0] || !f.geom.rings[0].length) continue;
    const r = f.geom.rings[0], xs = r.map((p) => p[0]), ys = r.map((p) => p[1]);
    const q = map([(Math.min(...xs) + Math.max(...xs)) / 2, (Math.min(...ys) + Math.max(...ys)) / 2]);
    ctx.lineWidth = 3; ctx.strokeStyle = "rgba(255,255,255,.85)"; ctx.strokeText(name, q[0], q[1]);
    ctx.fillStyle = f.kind === "zone" ? "#1b5e20" : f.kind === "no_go" ? "#8e1c1c" : "#263238"; ctx.fillText(name, q[0], q[1]);
  }
}

function drawGrid(ctx, w, h) {
  const ppm = ed.view.ppm;
  const step = ppm > 40 ? 1 : ppm > 12 ? 5 : ppm > 3 ? 10 : 50;
  const [x0, y1] = toWorld([0, 0]), [x1, y0] = toWorld([w, h]);
  ctx.strokeStyle = "rgba(0,0,0,.07)"; ctx.lineWidth = 1;
  ctx.fillStyle = "rgba(0,0,0,.4)"; ctx.font = "10px system-ui"; ctx.textAlign = "left"; ctx.textBaseline = "top";
  for (let x = Math.ceil(x0 / step) * step; x <= x1; x += step) {
    const q = toCanvas([x, 0]); ctx.beginPath(); ctx.moveTo(q[0], 0); ctx.lineTo(q[0], h); ctx.stroke();
    ctx.fillText(x + " m", q[0] + 2, 2);
  }
  ctx.textBaseline = "bottom";
  for (let y = Math.ceil(y0 / step) * step; y <= y1; y += step) {
    const q = toCanvas([0, y]); ctx.beginPath(); ctx.moveTo(0, q[1]); ctx.lineTo(w, q[1]); ctx.stroke();
    ctx.fillText(y + " m", 2, q[1] - 1);
  }
}

function drawEditor() {
  const canvas = $("g-canvas");
  const dpr = window.devicePixelRatio || 1;
  const [w, h] = canvasSize();
  if (canvas.width !== Math.round(w * dpr) || canvas.height !== Math.round(h * dpr)) { canvas.width = Math.round(w * dpr); canvas.height = Math.round(h * dpr); }
  if (!ed.view) fit();
  const ctx = canvas.getContext("2d");
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  ctx.fillStyle = "#dfe5dc"; ctx.fillRect(0, 0, w, h);
  if (ed.map && $("g-show-map").checked) {
    const g = ed.map.g, img = ed.map.img;
    const a = toCanvas([g.origin_x, g.origin_y + g.height * g.resolution_m]);
    const s = g.resolution_m * ed.view.ppm;
    ctx.globalAlpha = 0.55; ctx.imageSmoothingEnabled = false;
    ctx.drawImage(img, a[0], a[1], img.width * s, img.height * s);
    ctx.globalAlpha = 1;
  }
  drawGrid(ctx, w, h);
  drawFeatures(ctx, ed.features, toCanvas, ed.view.ppm, true);
  // The selected feature, with its corners.
  if (ed.sel && ed.features[ed.sel.f]) {
    const f = ed.features[ed.sel.f];
    ctx.strokeStyle = "#1565c0"; ctx.lineWidth = 2.5; ctx.setLineDash([6, 4]);
    for (const [ring, closed] of rings(f)) {
      ctx.beginPath();
      ring.forEach((p, k) => { const q = toCanvas(p); if (k) ctx.lineTo(q[0], q[1]); else ctx.moveTo(q[0], q[1]); });
      if (closed) ctx.closePath();
      ctx.stroke();
    }
    ctx.setLineDash([]);
    rings(f).forEach(([ring], ri) => ring.forEach((p, k) => {
      const q = toCanvas(p), on = ed.sel.ring === ri && ed.sel.v === k;
      ctx.fillStyle = on ? "#1565c0" : "#fff"; ctx.strokeStyle = "#1565c0"; ctx.lineWidth = 1.5;
      ctx.fillRect(q[0] - 4, q[1] - 4, 8, 8); ctx.strokeRect(q[0] - 4, q[1] - 4, 8, 8);
    }));
  }
  // The feature being drawn, with a line to the pointer.
  if (ed.drawing) {
    const pts = ed.drawing.points.slice();
    if (ed.hover) pts.push(ed.hover);
    ctx.strokeStyle = "#0d47a1"; ctx.lineWidth = 2; ctx.setLineDash([5, 4]);
    ctx.beginPath();
    pts.forEach((p, k) => { const q = toCanvas(p); if (k) ctx.lineTo(q[0], q[1]); else ctx.moveTo(q[0], q[1]); });
    ctx.stroke(); ctx.setLineDash([]);
    ed.drawing.points.forEach((p, k) => {
      const q = toCanvas(p);
      ctx.beginPath(); ctx.arc(q[0], q[1], k === 0 ? 7 : 4, 0, 2 * Math.PI);
      ctx.fillStyle = k === 0 ? "rgba(13,71,161,.25)" : "#0d47a1"; ctx.fill();
      ctx.strokeStyle = "#0d47a1"; ctx.lineWidth = 1.5; ctx.stroke();
    });
  }
}

// The rings of a feature's outline with whether each is closed; a point
// is one ring of one point.
function rings(f) {
  if (f.geom.type === "Polygon") return f.geom.rings.map((r) => [r, true]);
  if (f.geom.type === "LineString") return [[f.geom.points, false]];
  if (f.geom.type === "Point") return [[[f.geom.point], false]];
  return [];
}
function setVertex(f, ring, v, p) {
  if (f.geom.type === "Polygon") f.geom.rings[ring][v] = p;
  else if (f.geom.type === "LineString") f.geom.points[v] = p;
  else if (f.geom.type === "Point") f.geom.point = p;
}

// --- hit tests (canvas pixels) -------------------------------------------

function segDist(q, a, b) {
  const dx = b[0] - a[0], dy = b[1] - a[1], l2 = dx * dx + dy * dy;
  const t = l2 === 0 ? 0 : Math.max(0, Math.min(1, ((q[0] - a[0]) * dx + (q[1] - a[1]) * dy) / l2));
  return Math.hypot(q[0] - a[0] - t * dx, q[1] - a[1] - t * dy);
}
function inRing(p, ring) {
  let inside = false;
  for (let i = 0, j = ring.length - 1; i < ring.length; j = i++) {
    const [xi, yi] = ring[i], [xj, yj] = ring[j];
    if ((yi > p[1]) !== (yj > p[1]) && p[0] < ((xj - xi) * (p[1] - yi)) / (yj - yi) + xi) inside = !inside;
  }
  return inside;
}
function vertexAt(q, fi) {
  const f = ed.features[fi];
  let best = null;
  rings(f).forEach(([ring], ri) => ring.forEach((p, v) => {
    const d = Math.hypot(...[0, 1].map((k) => toCanvas(p)[k] - q[k]));
    if (d <= HIT_PX && (!best || d < best.d)) best = { f: fi, ring: ri, v, d };
  }));
  return best;
}
function edgeAt(q, fi) {
  const f = ed.features[fi];
  if (f.geom.type !== "Polygon" && f.geom.type !== "LineString") return null;
  let best = null;
  rings(f).forEach(([ring, closed], ri) => {
    const n = ring.length;
    for (let k = 0; k < (closed ? n : n - 1); k++) {
      const d = segDist(q, toCanvas(ring[k]), toCanvas(ring[(k + 1) % n]));
      if (d <= HIT_PX * 0.75 && (!best || d < best.d)) best = { ring: ri, after: k, d };
    }
  });
  return best;
}
function featureAt(q) {
  const p = toWorld(q);
  const order = ed.features.map((f, i) => i).sort((a, b) => DRAW_ORDER.indexOf(ed.features[b].kind) - DRAW_ORDER.indexOf(ed.features[a].kind));
  for (const i of order) {
    const f = ed.features[i];
    if (f.geom.type === "Polygon") {
      const [outer, ...holes] = f.geom.rings;
      if (outer && inRing(p, outer) && !holes.some((h) => inRing(p, h))) return i;
    } else if (f.geom.type === "LineString") {
      for (let k = 0; k + 1 < f.geom.points.length; k++) if (segDist(q, toCanvas(f.geom.points[k]), toCanvas(f.geom.points[k + 1])) <= HIT_PX) return i;
    } else if (f.geom.type === "Point") {
      const c = toCanvas(f.geom.point);
      if (Math.hypot(c[0] - q[0], c[1] - q[1]) <= HIT_PX * 1.5) return i;
    }
  }
  return null;
}

// --- drawing a new feature -----------------------------------------------

function hint(text, bad) { say("g-hint", text, bad); }
function startDrawing() {
  const kind = $("g-kind").value, name = $("g-name").value.trim();
  ed.drawing = { kind, name, points: [] };
  ed.sel = null;
  hint(POINT_KINDS.includes(kind) ? "click where the " + kind + " is" :
    "click the corners of the " + kind + (name ? " `" + name + "`" : "") + "; click the first corner or Close to close it" + (kind === "wall" ? ", or Finish as a line" : ""));
  $("g-canvas").focus();
  changed(false);
}
function finishDrawing(asLine) {
  const d = ed.drawing;
  if (!d) return;
  const props = { kind: d.kind };
  if (d.name) props.name = d.name;
  let geom;
  if (POINT_KINDS.includes(d.kind)) {
    if (d.points.length < 1) return;
    geom = { type: "Point", point: d.points[0] };
    if (d.kind === "dock") props.heading_deg = 0;
  } else if (asLine) {
    if (d.kind !== "wall") { hint("only a wall can be a line", true); return; }
    if (d.points.length < 2) { hint("a line needs two points", true); return; }
    geom = { type: "LineString", points: d.points };
  } else {
    if (d.points.length < 3) { hint("a polygon needs three corners", true); return; }
    geom = { type: "Polygon", rings: [d.points] };
  }
  ed.features.push({ kind: d.kind, props, geom });
  ed.drawing = null;
  ed.sel = { f: ed.features.length - 1, ring: null, v: null };
  hint("added the " + d.kind + (d.name ? " `" + d.name + "`" : "") + "; Save garden to keep it");
  changed(true);
}
function cancelDrawing() {
  if (!ed.drawing) return;
  ed.drawing = null; hint("drawing cancelled"); changed(false);
}

// --- editing -------------------------------------------------------------

function deleteVertex() {
  const s = ed.sel;
  if (!s || s.v === null || !ed.features[s.f]) { hint("select a corner first: click the feature, then a corner", true); return; }
  const f = ed.features[s.f];
  if (f.geom.type === "Polygon") {
    const ring = f.geom.rings[s.ring];
    if (ring.length <= 3) { hint("a polygon keeps three corners: delete the feature instead", true); return; }
    ring.splice(s.v, 1);
  } else if (f.geom.type === "LineString") {
    if (f.geom.points.length <= 2) { hint("a line keeps two points: delete the feature instead", true); return; }
    f.geom.points.splice(s.v, 1);
  } else { deleteFeature(); return; }
  ed.sel = { f: s.f, ring: null, v: null };
  hint("corner deleted");
  changed(true);
}
function deleteFeature(i) {
  const fi = i === undefined ? (ed.sel ? ed.sel.f : null) : i;
  if (fi === null || !ed.features[fi]) { hint("select a feature first", true); return; }
  const f = ed.features.splice(fi, 1)[0];
  ed.sel = null;
  hint("deleted the " + f.kind + (featureName(f) ? " `" + featureName(f) + "`" : ""));
  changed(true);
}

function pointerPos(e) {
  const r = $("g-canvas").getBoundingClientRect();
  return [e.clientX - r.left, e.clientY - r.top];
}

$("g-canvas").addEventListener("pointerdown", (e) => {
  if (e.button !== 0) return;
  const q = pointerPos(e), p = toWorld(q).map(cm);
  $("g-canvas").focus();
  if (ed.drawing) {
    const d = ed.drawing;
    if (POINT_KINDS.includes(d.kind)) { d.points = [p]; finishDrawing(false); return; }
    if (d.points.length >= 3) {
      const first = toCanvas(d.points[0]);
      if (Math.hypot(first[0] - q[0], first[1] - q[1]) <= HIT_PX + 2) { finishDrawing(false); return; }
    }
    d.points.push(p);
    changed(false);
    return;
  }
  if (ed.sel && ed.features[ed.sel.f]) {
    const v = vertexAt(q, ed.sel.f);
    if (v) {
      ed.sel = { f: v.f, ring: v.ring, v: v.v };
      ed.drag = { kind: "vertex" };
      $("g-canvas").setPointerCapture(e.pointerId);
      changed(false);
      return;
    }
    const edge = edgeAt(q, ed.sel.f);
    if (edge) {
      const f = ed.features[ed.sel.f];
      const list = f.geom.type === "Polygon" ? f.geom.rings[edge.ring] : f.geom.points;
      list.splice(edge.after + 1, 0, p);
      ed.sel = { f: ed.sel.f, ring: edge.ring, v: edge.after + 1 };
      ed.drag = { kind: "vertex" };
      $("g-canvas").setPointerCapture(e.pointerId);
      hint("corner added; drag it, or Delete removes it");
      changed(true);
      return;
    }
  }
  const fi = featureAt(q);
  if (fi !== null) { ed.sel = { f: fi, ring: null, v: null }; changed(false); return; }
  ed.drag = { kind: "pan", from: q, view: Object.assign({}, ed.view), moved: false };
  $("g-canvas").setPointerCapture(e.pointerId);
});
$("g-canvas").addEventListener("pointermove", (e) => {
  const q = pointerPos(e), p = toWorld(q).map(cm);
  ed.hover = p;
  $("g-status").textContent = "x " + p[0].toFixed(2) + " m, y " + p[1].toFixed(2) + " m" + (ed.dirty ? " - unsaved changes" : "");
  if (ed.drag && ed.drag.kind === "vertex" && ed.sel && ed.sel.v !== null) {
    setVertex(ed.features[ed.sel.f], ed.sel.ring, ed.sel.v, p);
    ed.dirty = true;
    drawEditor();
  } else if (ed.drag && ed.drag.kind === "pan") {
    const dx = q[0] - ed.drag.from[0], dy = q[1] - ed.drag.from[1];
    if (Math.hypot(dx, dy) > 3) ed.drag.moved = true;
    ed.view = { cx: ed.drag.view.cx - dx / ed.view.ppm, cy: ed.drag.view.cy + dy / ed.view.ppm, ppm: ed.view.ppm };
    drawEditor();
  } else if (ed.drawing) drawEditor();
});
function endDrag() {
  const d = ed.drag;
  ed.drag = null;
  if (d && d.kind === "pan" && !d.moved && ed.sel) { ed.sel = null; changed(false); }
  else if (d && d.kind === "vertex") changed(false);
}
$("g-canvas").addEventListener("pointerup", endDrag);
$("g-canvas").addEventListener("pointercancel", endDrag);
$("g-canvas").addEventListener("pointerleave", () => { ed.hover = null; if (ed.drawing) drawEditor(); });
$("g-canvas").addEventListener("wheel", (e) => {
  e.preventDefault();
  const q = pointerPos(e), before = toWorld(q);
  ed.view.ppm = Math.max(0.5, Math.min(2000, ed.view.ppm * (e.deltaY < 0 ? 1.15 : 1 / 1.15)));
  const after = toWorld(q);
  ed.view.cx += before[0] - after[0]; ed.view.cy += before[1] - after[1];
  drawEditor();
}, { passive: false });
document.addEventListener("keydown", (e) => {
  const typing = e.target && (e.target.tagName === "INPUT" || e.target.tagName === "SELECT" || e.target.tagName === "TEXTAREA");
  if (typing) return;
  if (e.key === "Escape") { if (ed.drawing) cancelDrawing(); else if (ed.sel) { ed.sel = null; changed(false); } }
  else if (e.key === "Enter" && ed.drawing) { e.preventDefault(); finishDrawing(false); }
  else if ((e.key === "Delete" || e.key === "Backspace") && ed.sel) {
    e.preventDefault();
    if (ed.sel.v !== null) deleteVertex(); else deleteFeature();
  }
});

$("g-draw").addEventListener("click", startDrawing);
$("g-close").addEventListener("click", () => finishDrawing(false));
$("g-finish-line").addEventListener("click", () => finishDrawing(true));
$("g-cancel").addEventListener("click", cancelDrawing);
$("g-del-vertex").addEventListener("click", deleteVertex);
$("g-del-feature").addEventListener("click", () => deleteFeature());
$("g-fit").addEventListener("click", () => { fit(); drawEditor(); });
$("g-show-map").addEventListener("change", drawEditor);
window.addEventListener("resize", drawEditor);

// --- the side panel ------------------------------------------------------

function renderFeatures() {
  const table = $("g-features");
  if (!ed.features.length) {
    const tr = document.createElement("tr"), td = document.createElement("td");
    td.className = "hint"; td.textContent = "no features yet"; tr.append(td);
    table.replaceChildren(tr);
    return;
  }
  table.replaceChildren(...ed.features.map((f, i) => {
    const tr = document.createElement("tr");
    tr.id = "g-f-" + i;
    tr.dataset.kind = f.kind; tr.dataset.name = featureName(f);
    if (ed.sel && ed.sel.f === i) tr.className = "sel";
    const kind = document.createElement("td");
    const sw = document.createElement("span"); sw.className = "swatch"; sw.style.background = (STYLE[f.kind] || STYLE.obstacle).swatch;
    kind.append(sw, f.kind);
    const name = document.createElement("td"); name.textContent = featureName(f) || "-";
    const size = document.createElement("td"); size.className = "hint";
    size.textContent = f.geom.type === "Polygon" ? f.geom.rings[0].length + " corners" : f.geom.type === "LineString" ? "line, " + f.geom.points.length + " points" :
      f.geom.type === "Point" ? f.geom.point.map((v) => v.toFixed(2)).join(", ") : "not editable";
    const del = document.createElement("td");
    const b = document.createElement("button"); b.className = "plain"; b.textContent = "x"; b.title = "delete"; b.dataset.del = String(i);
    b.addEventListener("click", (e) => { e.stopPropagation(); deleteFeature(i); });
    del.append(b);
    tr.append(kind, name, size, del);
    tr.addEventListener("click", () => { ed.sel = { f: i, ring: null, v: null }; changed(false); });
    return tr;
  }));
}

function renderSelected() {
  const f = ed.sel && ed.features[ed.sel.f];
  $("g-sel-fields").style.display = f ? "block" : "none";
  if (!f) { $("g-selected").textContent = "nothing selected"; return; }
  $("g-selected").textContent = f.kind + (featureName(f) ? " `" + featureName(f) + "`" : "") +
    (ed.sel.v !== null ? ", corner " + (ed.sel.v + 1) : "");
  const kinds = f.geom.type === "Polygon" ? POLYGON_KINDS : f.geom.type === "LineString" ? ["wall"] : f.geom.type === "Point" ? POINT_KINDS : [f.kind];
  const select = $("g-sel-kind");
  if (select.dataset.kinds !== kinds.join(",")) {
    select.replaceChildren(...kinds.map((k) => Object.assign(document.createElement("option"), { value: k, textContent: k })));
    select.dataset.kinds = kinds.join(",");
  }
  select.value = f.kind;
  if (document.activeElement !== $("g-sel-name")) $("g-sel-name").value = featureName(f);
  $("g-sel-heading-row").style.display = f.kind === "dock" ? "block" : "none";
  if (document.activeElement !== $("g-sel-heading")) $("g-sel-heading").value = f.props.heading_deg === undefined ? "" : f.props.heading_deg;
}
$("g-sel-kind").addEventListener("change", () => {
  const f = ed.sel && ed.features[ed.sel.f];
  if (!f) return;
  f.kind = $("g-sel-kind").value; f.props.kind = f.kind;
  if (f.kind !== "dock") delete f.props.heading_deg; else if (f.props.heading_deg === undefined) f.props.heading_deg = 0;
  changed(true);
});
$("g-sel-name").addEventListener("input", () => {
  const f = ed.sel && ed.features[ed.sel.f];
  if (!f) return;
  const name = $("g-sel-name").value.trim();
  if (name) f.props.name = name; else delete f.props.name;
  ed.dirty = true; renderFeatures(); drawEditor();
});
$("g-sel-heading").addEventListener("input", () => {
  const f = ed.sel && ed.features[ed.sel.f];
  if (!f || f.kind !== "dock") return;
  const v = Number($("g-sel-heading").value);
  if ($("g-sel-heading").value !== "" && isFinite(v)) { f.props.heading_deg = v; ed.dirty = true; drawEditor(); }
});

// --- loading, import, export, save ---------------------------------------

async function loadMissionMap() {
  try {
    const s = await (await fetch("/api/state", { cache: "no-store" })).json();
    if (!s.map) return;
    const img = await new Promise((ok, fail) => { const i = new Image(); i.onload = () => ok(i); i.onerror = fail; i.src = "/api/map/obstacles.png?v=" + s.map.version; });
    ed.map = { img, g: s.map };
    if (!ed.features.length) fit();
    drawEditor();
  } catch (e) { /* no map yet */ }
}

async function loadCurrent(quiet) {
  const load = ++ed.loads;
  try {
    const r = await fetch("/api/garden", { cache: "no-store" });
    if (load !== ed.loads) return false;
    if (r.status === 404) {
      if (!quiet) say("g-msg", "the mission runs on a raster map, not a garden: draw one over it (New garden)");
      return false;
    }
    const body = await r.text();
    if (load !== ed.loads) return false;
    if (!r.ok) { let e = body; try { e = JSON.parse(body).error || body; } catch (x) { /* as it is */ } throw new Error(r.status + ": " + e); }
    loadCollection(JSON.parse(body), null);
    say("g-msg", "the mission's garden: " + ed.features.length + " features; save it under a name to keep changes");
    return true;
  } catch (e) { say("g-msg", String(e.message || e), true); return false; }
}

async function openSaved(name) {
  const load = ++ed.loads;
  try {
    const r = await fetch("/api/gardens/" + encodeURIComponent(name), { cache: "no-store" });
    const body = await r.text();
    if (load !== ed.loads) return;
    if (!r.ok) { let e = body; try { e = JSON.parse(body).error || body; } catch (x) { /* as it is */ } throw new Error(r.status + ": " + e); }
    loadCollection(JSON.parse(body), name);
    say("g-msg", "the saved garden " + name + ": " + ed.features.length + " features");
    $("garden-editor").scrollIntoView({ block: "start" });
  } catch (e) { say("g-msg", String(e.message || e), true); }
}

$("g-load-current").addEventListener("click", () => loadCurrent(false));
$("g-new").addEventListener("click", () => {
  ed.loads++;
  ed.features = []; ed.extra = {}; ed.sel = null; ed.drawing = null; ed.savedName = null; ed.dirty = false;
  $("g-save-name").value = "";
  fit(); changed(false); loadZones();
  say("g-msg", "a new garden: draw its zones first");
});
$("g-import").addEventListener("change", () => {
  const file = $("g-import").files[0];
  if (!file) return;
  const reader = new FileReader();
  reader.onload = () => {
    try {
      ed.loads++;
      loadCollection(JSON.parse(String(reader.result)), null);
      if (!$("g-save-name").value) $("g-save-name").value = file.name.replace(/\.[^.]*$/, "").replace(/[^A-Za-z0-9_-]/g, "-").slice(0, 40);
      ed.dirty = true;
      say("g-msg", "imported " + file.name + ": " + ed.features.length + " features; Save garden checks and keeps it");
    } catch (e) { say("g-msg", "cannot import " + file.name + ": " + (e.message || e), true); }
    $("g-import").value = "";
  };
  reader.onerror = () => say("g-msg", "cannot read " + file.name, true);
  reader.readAsText(file);
});
$("g-export").addEventListener("click", () => {
  const name = $("g-save-name").value.trim() || ed.extra.name || "garden";
  const url = URL.createObjectURL(new Blob([geojsonText()], { type: "application/geo+json" }));
  const a = document.createElement("a");
  a.href = url; a.download = String(name).replace(/[^A-Za-z0-9_-]/g, "-") + ".geojson";
  document.body.append(a); a.click(); a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 10000);
});

$("g-save").addEventListener("click", async () => {
  const name = $("g-save-name").value.trim();
  if (ed.drawing) { say("g-msg", "finish or cancel the feature being drawn first", true); return; }
  say("g-msg", "saving...");
  try {
    const r = await fetch("/api/gardens/" + encodeURIComponent(name), {
      method: "PUT", credentials: "same-origin", headers: { "Content-Type": "application/geo+json" }, body: geojsonText(),
    });
    const body = await r.json().catch(() => ({}));
    if (!r.ok) { say("g-msg", r.status + ": " + (body.error || r.statusText), true); return; }
    ed.savedName = body.name; ed.dirty = false;
    say("g-msg", (r.status === 201 ? "saved as " : "saved over ") + body.name + ": " + describe(Object.assign({ kind: "garden" }, body)));
    await refresh();
    renderZones(body);
  } catch (e) { say("g-msg", "cannot reach the gateway: " + e, true); }
});

// The zones of the saved garden, with a checkbox each for the ones to mow.
function renderZones(pick) {
  const box = $("g-zones");
  if (!pick || !ed.savedName) {
    box.replaceChildren(Object.assign(document.createElement("span"), { className: "hint", textContent: "Save the garden to pick its zones." }));
    return;
  }
  box.replaceChildren(...pick.zones.map((z, i) => {
    const label = document.createElement("label");
    const input = document.createElement("input");
    input.type = "checkbox"; input.id = "g-zone-" + i; input.dataset.zone = z; input.checked = pick.mow.includes(z);
    label.append(input, document.createTextNode(z));
    return label;
  }));
}
async function loadZones() {
  const name = ed.savedName;
  if (!name) { renderZones(null); return; }
  try {
    const pick = await answer(await fetch("/api/gardens/" + encodeURIComponent(name) + "/zones", { cache: "no-store" }));
    if (ed.savedName === name) renderZones(pick);
  } catch (e) { if (ed.savedName === name) renderZones(null); }
}
$("g-zones-save").addEventListener("click", async () => {
  if (!ed.savedName) { say("g-zones-msg", "save the garden first", true); return; }
  const zones = [...document.querySelectorAll("#g-zones input[data-zone]")].filter((i) => i.checked).map((i) => i.dataset.zone);
  try {
    const r = await fetch("/api/gardens/" + encodeURIComponent(ed.savedName) + "/zones", {
      method: "PUT", credentials: "same-origin", headers: { "Content-Type": "application/json" }, body: JSON.stringify({ zones }),
    });
    const pick = await answer(r);
    renderZones(pick);
    say("g-zones-msg", "to mow: " + pick.mow.join(", "));
    await refresh();
  } catch (e) { say("g-zones-msg", String(e), true); }
});

// A saved garden's picture on its card.
async function previewGarden(canvas, name) {
  try {
    const r = await fetch("/api/gardens/" + encodeURIComponent(name), { cache: "no-store" });
    if (!r.ok) return;
    const features = (await r.json()).features.map(readFeature);
    requestAnimationFrame(() => {
      const dpr = window.devicePixelRatio || 1, w = canvas.clientWidth || 220, h = canvas.clientHeight || 140;
      canvas.width = w * dpr; canvas.height = h * dpr;
      const ctx = canvas.getContext("2d"); ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
      let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
      features.forEach((f) => rings(f).forEach(([ring]) => ring.forEach((p) => { x0 = Math.min(x0, p[0]); y0 = Math.min(y0, p[1]); x1 = Math.max(x1, p[0]); y1 = Math.max(y1, p[1]); })));
      if (!isFinite(x0)) return;
      const ppm = Math.min((w - 10) / Math.max(x1 - x0, 0.1), (h - 10) / Math.max(y1 - y0, 0.1));
      const map = (p) => [w / 2 + (p[0] - (x0 + x1) / 2) * ppm, h / 2 - (p[1] - (y0 + y1) / 2) * ppm];
      drawFeatures(ctx, features, map, ppm, false);
    });
  } catch (e) { /* no picture */ }
}

// For scripts and tests: the editor's garden as GeoJSON features, where a
// garden point is in the browser's viewport, and the text that Save sends.
window.gardenEditor = {
  features: () => collection().features,
  geojson: () => geojsonText(),
  toClient: (x, y) => {
    const r = $("g-canvas").getBoundingClientRect(), q = toCanvas([x, y]);
    return { x: r.left + q[0], y: r.top + q[1] };
  },
  selected: () => (ed.sel ? Object.assign({}, ed.sel) : null),
  drawing: () => (ed.drawing ? ed.drawing.points.map((p) => p.slice()) : null),
  savedName: () => ed.savedName,
  dirty: () => ed.dirty,
};

(async () => {
  let yes = false;
  try { yes = (await (await fetch("/api/session", { cache: "no-store" })).json()).authorized === true; } catch (e) { /* read-only */ }
  authorized = yes;
  $("login").style.display = yes ? "none" : "block";
  document.querySelectorAll("button.auth").forEach((b) => (b.disabled = !yes));
  drawEditor();
  renderFeatures(); renderSelected();
  refresh();
  loadMissionMap();
  const wanted = new URLSearchParams(location.search).get("garden");
  if (wanted) openSaved(wanted); else loadCurrent(true);
})();
