"use strict";
const $ = (id) => document.getElementById(id);
let dir = "", chosen = null;

function say(id, text, bad) { $(id).textContent = text; $(id).className = "msg" + (bad ? " bad" : ""); }
function describe(m) {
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
      const img = document.createElement("img"); img.src = "/api/maps/" + encodeURIComponent(m.name) + "/image.png"; img.alt = m.name;
      const b = document.createElement("b"); b.textContent = m.name;
      const small = document.createElement("small"); small.textContent = m.width_m.toFixed(1) + " x " + m.height_m.toFixed(1) + " m, " + m.source;
      card.append(img, b, small);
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
  $("chosen-cmd").textContent = "tankerino sim --map DATA_DIR/" + dir + "/" + m.name + "/map.yaml";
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

(async () => {
  let yes = false;
  try { yes = (await (await fetch("/api/session", { cache: "no-store" })).json()).authorized === true; } catch (e) { /* read-only */ }
  $("login").style.display = yes ? "none" : "block";
  document.querySelectorAll("button.auth").forEach((b) => (b.disabled = !yes));
  refresh();
})();
