"use strict";
const DATA = JSON.parse(document.getElementById("report-data").textContent);
const SVGNS = "http://www.w3.org/2000/svg"; // a namespace name, not a link
const el = (tag, attrs, ...kids) => {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
  e.append(...kids.filter((k) => k !== null && k !== undefined));
  return e;
};
const svg = (tag, attrs) => {
  const e = document.createElementNS(SVGNS, tag);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
  return e;
};
const pct = (a, b) => (b > 0 ? (100 * a) / b : 0);
const f1 = (v) => (typeof v === "number" && isFinite(v) ? v.toFixed(1) : "-");
function clock(s) {
  if (typeof s !== "number" || !isFinite(s)) return "-";
  s = Math.max(0, Math.round(s));
  const h = Math.floor(s / 3600), m = Math.floor(s / 60) % 60, ss = s % 60;
  return String(h).padStart(2, "0") + ":" + String(m).padStart(2, "0") + ":" + String(ss).padStart(2, "0");
}
function show(v) {
  if (v === null || v === undefined) return "-";
  if (typeof v === "number") return Number.isInteger(v) ? String(v) : v.toFixed(3).replace(/0+$/, "").replace(/\.$/, "");
  if (typeof v === "boolean") return v ? "yes" : "no";
  return String(v);
}

// A table of label/value pairs, `per` pairs a row (the thesis' layout).
function grid(pairs, per) {
  const t = el("table", { class: "grid" });
  for (let i = 0; i < pairs.length; i += per) {
    const tr = el("tr");
    pairs.slice(i, i + per).forEach(([k, v, id]) => tr.append(el("td", {}, k), el("td", id ? { id } : {}, show(v))));
    t.append(tr);
  }
  return t;
}

// A line chart of `series` ([{name, color, points: [[t, v]]}]), v in 0..100 %.
function chart(series) {
  const W = 560, H = 230, L = 42, R = 34, T = 10, B = 30;
  const all = series.flatMap((s) => s.points);
  const box = el("div", { class: "chart" });
  if (all.length === 0) { box.append(el("p", { class: "empty" }, "no samples yet")); return box; }
  const tmax = Math.max(1, ...all.map((p) => p[0]));
  const x = (t) => L + (t / tmax) * (W - L - R), y = (v) => T + (1 - v / 100) * (H - T - B);
  const s = svg("svg", { viewBox: "0 0 " + W + " " + H, role: "img" });
  for (let v = 0; v <= 100; v += 25) {
    s.append(svg("line", { x1: L, x2: W - R, y1: y(v), y2: y(v), stroke: "#e3e7e1" }));
    const lab = svg("text", { x: L - 6, y: y(v) + 4, "text-anchor": "end", "font-size": 11, fill: "#667064" });
    lab.textContent = v + "%"; s.append(lab);
  }
  for (let i = 0; i <= 4; i++) {
    const t = (tmax * i) / 4;
    const lab = svg("text", { x: x(t), y: H - 10, "text-anchor": "middle", "font-size": 11, fill: "#667064" });
    lab.textContent = clock(t); s.append(lab);
  }
  for (const ser of series) {
    if (ser.points.length === 0) continue;
    const d = ser.points.map((p, i) => (i ? "L" : "M") + x(p[0]).toFixed(1) + " " + y(p[1]).toFixed(1)).join(" ");
    s.append(svg("path", { d, fill: "none", stroke: ser.color, "stroke-width": 2.2, "stroke-linejoin": "round" }));
  }
  const legend = el("div", { class: "legend" }, ...series.map((ser) => el("span", { style: "--c:" + ser.color }, ser.name)));
  box.append(legend, s);
  return box;
}

// Up to `n` rows spread over the samples, the first and the last included.
function pick(samples, n) {
  if (samples.length <= n) return samples.map((s, i) => [i, s]);
  const out = [];
  for (let k = 0; k < n; k++) { const i = Math.round((k * (samples.length - 1)) / (n - 1)); out.push([i, samples[i]]); }
  return out;
}
function table(head, rows) {
  return el("table", {}, el("tr", {}, ...head.map((h, i) => el("th", i ? { class: "num" } : {}, h))),
    ...rows.map((r) => el("tr", {}, ...r.map((c, i) => el("td", i ? { class: "num" } : {}, show(c))))));
}

function messages(m) {
  const l = m.link || {}, c = m.commands;
  const sec = el("section", {}, el("h2", {}, "Messages overview"));
  sec.append(grid([
    ["Duration", clock(m.duration_s), "msg-duration"], ["Messages sent", l.sent, "msg-sent"], ["Messages received", l.received, "msg-received"],
    ["Report", l.reports, "msg-reports"], ["Ack", l.acks, "msg-acks"], ["Nak", l.naks, "msg-naks"],
    ["Count turn", c.turns, "msg-turns"], ["Left", c.left], ["Right", c.right],
    ["Count forward", c.forward, "msg-forward"], ["metres", f1(c.forward_m)], ["Done", l.done],
    ["Count backwards", c.backward], ["metres", f1(c.backward_m)], ["Retransmits", l.retransmits],
    ["Count stop", c.stops], ["Count scan", c.scans], ["Bad frames", l.bad_frames],
    ["Blade on", c.blade_on, "msg-blade-on"], ["Blade off", c.blade_off, "msg-blade-off"], ["Unknown", c.unknown],
    ["Count alive", l.keep_alives, "msg-alive"],
  ], 3));
  if (!m.link) sec.append(el("p", { class: "empty" }, "No link counters were published."));
  sec.append(el("p", { class: "sub" }, "Link counters from the serial gateway; moves, turns, stops, scans and blade commands counted from the planner's command requests (metres as requested)."));
  sec.append(el("h3", {}, "Not published"),
    el("ul", { class: "missing" }, ...m.not_published.map((x) => el("li", {}, x.name + ": " + x.why))));
  return sec;
}

function mapsOverview(samples) {
  const sec = el("section", {}, el("h2", {}, "Maps overview"));
  const pts = (f) => samples.map((s) => [s.t_s, f(s)]);
  sec.append(chart([
    { name: "explored", color: "#1e88e5", points: pts((s) => pct(s.explored, s.cells)) },
    { name: "unknown", color: "#9e9e9e", points: pts((s) => pct(s.unknown, s.cells)) },
    { name: "obstacle", color: "#212121", points: pts((s) => pct(s.obstacle, s.cells)) },
  ]));
  const row = ([i, s]) => [i, clock(s.t_s), s.unknown, s.explored, s.obstacle, f1(pct(s.explored, s.cells))];
  const head = ["id", "time", "unknown", "explored", "obstacle", "explored %"];
  sec.append(table(head, pick(samples, 10).map(row)));
  if (samples.length > 10) sec.append(el("details", {}, el("summary", {}, "all " + samples.length + " samples"), table(head, samples.map((s, i) => row([i, s])))));
  return sec;
}

function visitedOverview(samples) {
  const sec = el("section", {}, el("h2", {}, "Visited map percentage"));
  sec.append(chart([{ name: "visited (of the free cells)", color: "#2e7d32", points: samples.map((s) => [s.t_s, pct(s.visited, s.free)]) }]));
  const row = ([i, s]) => [i, clock(s.t_s), s.visited, s.free - s.visited, s.obstacle, f1(pct(s.visited, s.free))];
  const head = ["id", "time", "visited", "not visited", "obstacle", "visited %"];
  sec.append(table(head, pick(samples, 10).map(row)));
  if (samples.length > 10) sec.append(el("details", {}, el("summary", {}, "all " + samples.length + " samples"), table(head, samples.map((s, i) => row([i, s])))));
  return sec;
}

function layers(doc) {
  const sec = el("section", {}, el("h2", {}, "Map layers"));
  if (!doc.layers.length || !doc.map) { sec.append(el("p", { class: "empty" }, "No map was received.")); return sec; }
  const g = doc.map, box = el("div", { class: "layers" });
  for (const layer of doc.layers) {
    const frame = el("div", { class: "frame" }, el("img", { src: layer.src, alt: layer.title + " layer" }));
    if (layer.title === "Trajectory" && doc.track.length > 1) {
      const s = svg("svg", { viewBox: "0 0 " + g.width + " " + g.height, preserveAspectRatio: "none" });
      const d = doc.track.map(([x, y], i) => (i ? "L" : "M") + ((x - g.origin_x) / g.resolution_m).toFixed(2) + " " + (g.height - (y - g.origin_y) / g.resolution_m).toFixed(2)).join(" ");
      s.append(svg("path", { d, fill: "none", stroke: "#ff8f00", "stroke-width": Math.max(0.4, g.width / 250), "stroke-linejoin": "round" }));
      frame.append(s);
    }
    box.append(el("figure", {}, frame, el("figcaption", {}, layer.title + (layer.title === "Trajectory" ? " (the path driven in orange)" : ""))));
  }
  sec.append(box, el("p", { class: "sub" }, g.width + " x " + g.height + " cells of " + (g.resolution_m * 100).toFixed(0) + " cm. The planner's potential layer is not published."));
  return sec;
}

function outcome(o) {
  const sec = el("section", {}, el("h2", {}, "Outcome (report.json)"));
  const cols = el("div", { class: "cols" });
  const groups = Object.entries(o).filter(([, v]) => v && typeof v === "object");
  const top = Object.entries(o).filter(([, v]) => !v || typeof v !== "object");
  const flat = (obj, prefix) => Object.entries(obj).flatMap(([k, v]) => v && typeof v === "object" ? flat(v, prefix + k + ".") : [[prefix + k, v]]);
  cols.append(el("div", {}, el("h3", {}, "mission"), table(["field", "value"], top)));
  for (const [name, v] of groups) cols.append(el("div", {}, el("h3", {}, name), table(["field", "value"], flat(v, ""))));
  sec.append(cols);
  return sec;
}

function liveTruth(h) {
  const sec = el("section", {}, el("h2", {}, "Mission so far"));
  const t = h.truth, c = h.coverage;
  const pairs = [["State", h.state, "rep-state"], ["Mode", h.mode], ["Safe stopped", h.safe_stopped]];
  if (c) pairs.push(["Visited (map)", f1(c.visited_pct) + " %", "rep-visited"], ["Explored (map)", f1(c.explored_pct) + " %"], ["Free cells", c.free_cells]);
  if (t) pairs.push(["True coverage", f1(t.coverage_pct) + " %"], ["Collisions", t.collisions], ["Outside-area cells", t.outside_area_cells],
    ["Path length", f1(t.path_length_m) + " m"], ["Turns", t.turns], ["Pose error (rms)", show(t.pose_rms_error_m) + " m"]);
  sec.append(grid(pairs, 3));
  return sec;
}

function render(doc) {
  const h = doc.heading, main = document.getElementById("main");
  const title = el("section", {}, el("h2", { style: "font-size:1.4em" }, "Tankerino report"),
    el("p", { class: "sub" }, [h.planner, h.map, h.run_mode || (h.noise ? "simulation, " + h.noise + " noise" : null), h.state].filter(Boolean).join(" - ")));
  if (h.notes && h.notes.length) title.append(el("ul", { class: "notes" }, ...h.notes.map((n) => el("li", {}, n))));
  const parts = [title];
  if (doc.outcome) parts.push(outcome(doc.outcome)); else parts.push(liveTruth(h));
  parts.push(messages(doc.messages));
  const cols = el("div", { class: "cols" }, mapsOverview(doc.samples), visitedOverview(doc.samples));
  parts.push(cols, layers(doc));
  main.replaceChildren(...parts);
}

if (DATA) {
  document.getElementById("kind").textContent = "offline report";
  render(DATA);
} else {
  const nav = document.getElementById("nav");
  [["/", "Dashboard"], ["/maps", "New Map"], ["/report", "Report"]].forEach(([href, text]) => {
    const a = el("a", { href }, text); if (href === "/report") a.className = "here"; nav.append(a);
  });
  document.getElementById("kind").textContent = "live";
  const load = async () => {
    try {
      const r = await fetch("/api/report", { cache: "no-store" });
      if (r.ok) render(await r.json());
    } catch (e) { /* the next round retries */ }
  };
  load();
  setInterval(load, 2000);
}
