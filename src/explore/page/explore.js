// slidemap explore: the page. It asks the server for each map, each
// observable's cells (a picture in the figures' colours, with its legend),
// a cell's values, a cell's reference trace and zooms, and draws them; it
// computes nothing of the model itself.
"use strict";

const TOKEN = new URLSearchParams(location.search).get("token") || "";
const $ = (id) => document.getElementById(id);

// Where the plot sits in the map canvas, in CSS pixels.
const MARGIN = { left: 74, right: 12, top: 10, bottom: 48 };

const state = {
  maps: new Map(), // id -> the map's description
  trail: [], // the ids of the breadcrumb trail
  pos: -1, // the shown map's place in it
  observable: "duty",
  picture: null, // the shown observable's picture and legend
  image: null, // its cells as an image
  plot: null, // { left, top, width, height, nx, ny } in CSS pixels
  hovered: null,
  run: null, // the zoom going: { id, source, map, region }
  times: {}, // latencies, in milliseconds, for the tests and the book
};
window.slidemap = state;

// An API address relative to the page ("/api/map" as "api/map"), so that
// the page also works behind a proxy that serves it under a prefix
// (jupyter-server-proxy's /user/NAME/proxy/PORT/).
function api(path, params = {}) {
  const q = new URLSearchParams({ token: TOKEN, ...params });
  return `${path.replace(/^\//, "")}?${q}`;
}

async function getJson(path, params, options) {
  const response = await fetch(api(path, params), options);
  const body = await response.json().catch(() => ({}));
  if (!response.ok) {
    throw new Error(body.error || `${response.status} ${response.statusText}`);
  }
  return body;
}

function say(text) {
  $("status").textContent = text || "";
}

// A number as the figures write it: at most 6 significant digits, a true
// minus sign.
function num(v) {
  if (typeof v !== "number" || !isFinite(v)) return String(v);
  const t = Number(v.toPrecision(6)).toString();
  return t.replace("-", "\u2212");
}

// About `n` round tick values over [lo, hi].
function ticks(lo, hi, n) {
  if (!(hi > lo)) return [lo];
  const raw = (hi - lo) / n;
  const mag = Math.pow(10, Math.floor(Math.log10(raw)));
  const step = [1, 2, 5, 10].map((m) => m * mag).find((s) => s >= raw);
  const out = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) {
    out.push(Math.abs(v) < step * 1e-9 ? 0 : v);
  }
  return out;
}

// An axis's plotted range (the server's: half a cell beyond the first and
// last centres).
function range(axis) {
  return [axis.lo, axis.hi];
}

function currentMap() {
  return state.maps.get(state.trail[state.pos]);
}

async function loadMap(id) {
  if (!state.maps.has(id)) {
    state.maps.set(id, await getJson("/api/map", { id }));
  }
  return state.maps.get(id);
}

async function show(pos) {
  state.pos = pos;
  state.hovered = null;
  const map = currentMap();
  const select = $("observable");
  select.replaceChildren(
    ...map.observables.map((o) => {
      const option = document.createElement("option");
      option.value = o.name;
      option.textContent = o.name.replaceAll("_", " ");
      option.title = o.title;
      return option;
    }),
  );
  if (!map.observables.some((o) => o.name === state.observable)) {
    state.observable = map.observables[0].name;
  }
  select.value = state.observable;
  $("subtitle").textContent = `${map.subtitle}; ${map.x.count} \u00d7 ${map.y.count} instances on ${map.backend}`;
  $("map-command").textContent = map.command;
  $("boundary-toggle").hidden = map.boundary.length === 0;
  drawTrail();
  await drawObservable();
}

// Moves to place `pos` of the trail through the browser's history.
function go(pos) {
  if (pos >= 0 && pos < state.trail.length && pos !== state.pos) {
    history.go(pos - state.pos);
  }
}

function drawTrail() {
  const crumbs = state.trail.map((id, k) => {
    const map = state.maps.get(id);
    const b = document.createElement("button");
    b.textContent =
      k === 0
        ? `map (${map.x.count}\u00b2)`
        : `zoom ${k}: ${map.x.symbol} ${num(map.x.start)}\u2013${num(map.x.end)}, ${map.y.symbol} ${num(map.y.start)}\u2013${num(map.y.end)}`;
    b.className = k === state.pos ? "here" : "";
    b.onclick = () => go(k);
    return b;
  });
  $("crumbs").replaceChildren(...crumbs);
  $("back").disabled = state.pos <= 0;
  $("forward").disabled = state.pos >= state.trail.length - 1;
}

async function drawObservable() {
  const map = currentMap();
  const started = performance.now();
  const picture = await getJson("/api/view", { id: map.id, obs: state.observable });
  const image = new Image();
  image.src = `data:image/png;base64,${picture.png}`;
  await image.decode();
  state.picture = picture;
  state.image = image;
  $("map-title").textContent = picture.title;
  drawMap();
  drawLegend();
  drawOverlay();
  state.times.view = performance.now() - started;
  document.body.dataset.drawn = `${map.id}:${picture.name}`;
}

function drawMap() {
  const map = currentMap();
  const [nx, ny] = [map.x.count, map.y.count];
  // Whole CSS pixels a cell, so every cell is drawn at full resolution.
  const scale = Math.max(1, Math.floor(600 / Math.max(nx, ny)));
  const plot = {
    left: MARGIN.left,
    top: MARGIN.top,
    width: nx * scale,
    height: ny * scale,
    nx,
    ny,
  };
  state.plot = plot;
  const width = plot.left + plot.width + MARGIN.right;
  const height = plot.top + plot.height + MARGIN.bottom;
  const dpr = window.devicePixelRatio || 1;
  for (const canvas of [$("map"), $("overlay")]) {
    canvas.width = Math.round(width * dpr);
    canvas.height = Math.round(height * dpr);
    canvas.style.width = `${width}px`;
    canvas.style.height = `${height}px`;
  }
  const c = $("map").getContext("2d");
  c.setTransform(dpr, 0, 0, dpr, 0, 0);
  c.fillStyle = "#fff";
  c.fillRect(0, 0, width, height);
  c.imageSmoothingEnabled = false;
  c.drawImage(state.image, plot.left, plot.top, plot.width, plot.height);
  c.strokeStyle = "#000";
  c.lineWidth = 1;
  c.strokeRect(plot.left - 0.5, plot.top - 0.5, plot.width + 1, plot.height + 1);
  c.fillStyle = "#000";
  c.font = "12px 'DejaVu Sans', sans-serif";
  const [x0, x1] = range(map.x);
  const [y0, y1] = range(map.y);
  c.textAlign = "center";
  c.textBaseline = "top";
  for (const v of ticks(x0, x1, 5)) {
    const px = plot.left + ((v - x0) / (x1 - x0)) * plot.width;
    c.fillRect(px - 0.5, plot.top + plot.height, 1, 5);
    c.fillText(num(v), px, plot.top + plot.height + 7);
  }
  c.fillText(map.x.label, plot.left + plot.width / 2, plot.top + plot.height + 26);
  c.textAlign = "right";
  c.textBaseline = "middle";
  for (const v of ticks(y0, y1, 5)) {
    const py = plot.top + plot.height - ((v - y0) / (y1 - y0)) * plot.height;
    c.fillRect(plot.left - 5, py - 0.5, 5, 1);
    c.fillText(num(v), plot.left - 7, py);
  }
  c.save();
  c.translate(16, plot.top + plot.height / 2);
  c.rotate(-Math.PI / 2);
  c.textAlign = "center";
  c.fillText(map.y.label, 0, 0);
  c.restore();
  $("map").dataset.plot = JSON.stringify(plot);
}

function drawLegend() {
  const legend = state.picture.legend;
  const canvas = $("legend");
  const dpr = window.devicePixelRatio || 1;
  const height = state.plot.top + state.plot.height + MARGIN.bottom;
  const font = "12px 'DejaVu Sans', sans-serif";
  // A class legend as wide as its widest entry, so none is clipped.
  const measure = canvas.getContext("2d");
  measure.font = font;
  const width =
    legend.kind === "bar"
      ? 110
      : Math.ceil(Math.max(...legend.classes.map((k) => measure.measureText(k.name).width), 100)) + 28;
  canvas.width = Math.round(width * dpr);
  canvas.height = Math.round(height * dpr);
  canvas.style.width = `${width}px`;
  canvas.style.height = `${height}px`;
  const c = canvas.getContext("2d");
  c.setTransform(dpr, 0, 0, dpr, 0, 0);
  c.fillStyle = "#fff";
  c.fillRect(0, 0, width, height);
  c.font = font;
  c.fillStyle = "#000";
  if (legend.kind === "classes") {
    let y = state.plot.top;
    for (const k of legend.classes) {
      c.fillStyle = k.colour;
      c.fillRect(0, y, 14, 14);
      c.strokeStyle = "#000";
      c.strokeRect(0.5, y + 0.5, 13, 13);
      c.fillStyle = "#000";
      c.textBaseline = "top";
      c.fillText(k.name, 20, y + 1);
      y += 20;
    }
    return;
  }
  const top = state.plot.top;
  const h = state.plot.height;
  const n = legend.stops.length;
  for (let k = 0; k < n; k++) {
    c.fillStyle = legend.stops[n - 1 - k];
    c.fillRect(0, top + (k * h) / n, 18, h / n + 1);
  }
  c.strokeStyle = "#000";
  c.strokeRect(0.5, top + 0.5, 18, h);
  c.fillStyle = "#000";
  c.textBaseline = "middle";
  c.textAlign = "left";
  const [lo, hi] = [legend.lo, legend.hi];
  if (legend.zero && lo < 0 && hi > 0) {
    // A scale of the sign: the zero level, across the bar.
    const y = top + h - ((0 - lo) / (hi - lo)) * h;
    c.fillRect(0, y - 1, 18, 2);
  }
  for (const v of ticks(lo, hi, 5)) {
    const y = top + h - ((v - lo) / (hi - lo || 1)) * h;
    c.fillRect(18, y - 0.5, 4, 1);
    c.fillText(num(v), 25, y);
  }
  c.save();
  c.translate(92, top + h / 2);
  c.rotate(-Math.PI / 2);
  c.textAlign = "center";
  c.fillText(legend.label, 0, 0);
  c.restore();
}

// The overlay: boundary points, the hovered cell, the dragged rectangle.
function drawOverlay(drag) {
  const map = currentMap();
  const canvas = $("overlay");
  const dpr = window.devicePixelRatio || 1;
  const c = canvas.getContext("2d");
  c.setTransform(dpr, 0, 0, dpr, 0, 0);
  c.clearRect(0, 0, canvas.width, canvas.height);
  const p = state.plot;
  if (!p) return;
  const [x0, x1] = range(map.x);
  const [y0, y1] = range(map.y);
  if ($("boundary").checked && !$("boundary-toggle").hidden) {
    c.fillStyle = "#000";
    for (const [x, y] of map.boundary) {
      const px = p.left + ((x - x0) / (x1 - x0)) * p.width;
      const py = p.top + p.height - ((y - y0) / (y1 - y0)) * p.height;
      c.beginPath();
      c.arc(px, py, 1.6, 0, 2 * Math.PI);
      c.fill();
    }
  }
  if (state.hovered) {
    const [ix, iy] = state.hovered;
    const w = p.width / p.nx;
    const h = p.height / p.ny;
    c.strokeStyle = "#fff";
    c.lineWidth = 2;
    c.strokeRect(p.left + ix * w - 1, p.top + (p.ny - 1 - iy) * h - 1, w + 2, h + 2);
    c.strokeStyle = "#000";
    c.lineWidth = 1;
    c.strokeRect(p.left + ix * w - 0.5, p.top + (p.ny - 1 - iy) * h - 0.5, w + 1, h + 1);
  }
  // The region a zoom of this map is sweeping.
  if (!drag && state.run && state.run.map === map.id) {
    const r = state.run.region;
    const px = (x) => p.left + ((x - x0) / (x1 - x0)) * p.width;
    const py = (y) => p.top + p.height - ((y - y0) / (y1 - y0)) * p.height;
    drag = { x: px(r.x0), y: py(r.y1), w: px(r.x1) - px(r.x0), h: py(r.y0) - py(r.y1) };
  }
  if (drag) {
    c.strokeStyle = "#000";
    c.setLineDash([4, 3]);
    c.strokeRect(drag.x, drag.y, drag.w, drag.h);
    c.setLineDash([]);
    c.fillStyle = "rgba(255,255,255,0.25)";
    c.fillRect(drag.x, drag.y, drag.w, drag.h);
  }
}

// The cell under CSS pixel (x, y) of the map canvas, if any.
function cellAt(x, y) {
  const p = state.plot;
  if (!p || x < p.left || y < p.top || x >= p.left + p.width || y >= p.top + p.height) {
    return null;
  }
  const ix = Math.floor(((x - p.left) / p.width) * p.nx);
  const iy = p.ny - 1 - Math.floor(((y - p.top) / p.height) * p.ny);
  return [ix, iy];
}

// The parameter values at CSS pixel (x, y).
function valueAt(x, y) {
  const map = currentMap();
  const p = state.plot;
  const [x0, x1] = range(map.x);
  const [y0, y1] = range(map.y);
  const cx = Math.min(Math.max(x, p.left), p.left + p.width);
  const cy = Math.min(Math.max(y, p.top), p.top + p.height);
  return [
    x0 + ((cx - p.left) / p.width) * (x1 - x0),
    y0 + ((p.top + p.height - cy) / p.height) * (y1 - y0),
  ];
}

let hoverRequest = 0;
async function hover(cell) {
  const key = cell && cell.join(",");
  if (key === (state.hovered && state.hovered.join(","))) return;
  state.hovered = cell;
  drawOverlay();
  if (!cell) return;
  const ask = ++hoverRequest;
  const map = currentMap();
  try {
    const info = await getJson("/api/cell", { id: map.id, ix: cell[0], iy: cell[1] });
    if (ask !== hoverRequest) return;
    $("hover-empty").hidden = true;
    fillTable($("hover-params"), info.params.map((p) => [`${p.symbol} (${p.name})`, p.value]));
    fillTable($("hover-values"), info.values.map((v) => [v.name, v.value]));
    $("hover").dataset.cell = `${info.ix},${info.iy}`;
  } catch (e) {
    say(e.message);
  }
}

function fillTable(table, rows, head) {
  const lines = rows.map((cells) => {
    const tr = document.createElement("tr");
    for (const text of cells) {
      const td = document.createElement("td");
      td.textContent = text;
      tr.appendChild(td);
    }
    return tr;
  });
  if (head) {
    const tr = document.createElement("tr");
    for (const text of head) {
      const th = document.createElement("th");
      th.textContent = text;
      tr.appendChild(th);
    }
    lines.unshift(tr);
  }
  table.replaceChildren(...lines);
}

async function trace(cell) {
  const map = currentMap();
  const started = performance.now();
  say(`tracing cell (${cell[0]}, ${cell[1]}) with the reference integrator\u2026`);
  try {
    const t = await getJson("/api/trace", { id: map.id, ix: cell[0], iy: cell[1] });
    const section = $("trace");
    section.hidden = false;
    $("trace-title").textContent = `reference trace of cell (${t.ix}, ${t.iy}): ${t.params
      .slice(0, 2)
      .map((p) => `${p.symbol} = ${p.value}`)
      .join(", ")}`;
    $("trace-command").textContent = t.command;
    for (const [id, figure] of [
      ["trace-history", t.time_history],
      ["trace-phase", t.phase],
    ]) {
      const img = $(id);
      if (img.src.startsWith("blob:")) URL.revokeObjectURL(img.src);
      if (figure.svg) {
        img.src = URL.createObjectURL(new Blob([figure.svg], { type: "image/svg+xml" }));
        img.alt = id;
      } else {
        img.removeAttribute("src");
        img.alt = `not drawn: ${figure.skipped}`;
      }
    }
    fillTable($("trace-summary"), t.summary.map((s) => [s.name, s.value]));
    $("trace-summary").dataset.duty = String(t.duty);
    $("trace-events-title").textContent =
      t.events_total > t.events.length
        ? `events: the first ${t.events.length} of ${t.events_total}`
        : `events: ${t.events_total}`;
    fillTable(
      $("trace-events"),
      t.events.map((e) => [num(e.t), e.kind, e.from, e.to]),
      ["t", "event", "from", "to"],
    );
    await Promise.all(
      [$("trace-history"), $("trace-phase")].map((img) => (img.src ? img.decode().catch(() => {}) : null)),
    );
    state.times.trace = performance.now() - started;
    // The panel opens below the map: bring it into view.
    section.scrollIntoView({ block: "start" });
    section.dataset.cell = `${t.ix},${t.iy}`;
    say("");
  } catch (e) {
    say(e.message);
  }
}

// A value rounded to 4 significant digits of `span` (the zoom's edges,
// so that its command line reads well and gives the same numbers).
function snap(v, span) {
  const digits = Math.max(0, 3 - Math.floor(Math.log10(Math.abs(span))));
  return Number(v.toFixed(Math.min(digits, 15)));
}

async function zoom(a, b) {
  if (state.run) {
    say(`zoom ${state.run.id} is still running; cancel it or wait for it`);
    return;
  }
  const map = currentMap();
  // Within the map's first and last cell centres (its edges are half a
  // cell beyond, where a parameter may be out of the model's range).
  const inside = (v, axis) =>
    Math.min(Math.max(v, Math.min(axis.start, axis.end)), Math.max(axis.start, axis.end));
  const [xa, ya, xb, yb] = [...valueAt(a[0], a[1]), ...valueAt(b[0], b[1])].map((v, k) =>
    inside(v, k % 2 ? map.y : map.x),
  );
  const n = $("resolution").value;
  const xs = Math.abs(xb - xa);
  const ys = Math.abs(yb - ya);
  const params = {
    id: map.id,
    x0: snap(Math.min(xa, xb), xs),
    x1: snap(Math.max(xa, xb), xs),
    y0: snap(Math.min(ya, yb), ys),
    y1: snap(Math.max(ya, yb), ys),
    nx: n,
    ny: n,
  };
  const started = performance.now();
  let run;
  try {
    run = await getJson("/api/zoom", params, { method: "POST" });
  } catch (e) {
    say(e.message);
    return;
  }
  say("");
  $("run").hidden = false;
  $("run-progress").value = 0;
  $("run-text").textContent = "starting";
  const source = new EventSource(api("/api/progress", { run: run.run }));
  state.run = { id: run.run, source, map: map.id, region: params };
  document.body.dataset.running = String(run.run);
  drawOverlay();
  const finish = (message) => {
    source.close();
    state.run = null;
    drawOverlay();
    delete document.body.dataset.running;
    $("run").hidden = true;
    say(message);
  };
  source.addEventListener("progress", (event) => {
    const p = JSON.parse(event.data);
    $("run-progress").value = p.total ? p.done / p.total : 0;
    $("run-text").textContent = `${p.stage} ${p.total ? Math.floor((100 * p.done) / p.total) : 0} % \u00b7 ${p.seconds.toFixed(1)} s`;
  });
  source.addEventListener("done", async (event) => {
    const done = JSON.parse(event.data);
    finish("");
    await loadMap(done.map);
    state.trail = state.trail.slice(0, state.pos + 1).concat([done.map]);
    await show(state.trail.length - 1);
    history.pushState({ pos: state.pos }, "");
    state.times.zoom = performance.now() - started;
    state.times.zoomServer = done.seconds * 1000;
  });
  for (const ending of ["failed", "cancelled"]) {
    source.addEventListener(ending, (event) => finish(JSON.parse(event.data).message));
  }
  source.onerror = () => {
    if (state.run && source.readyState === EventSource.CLOSED) {
      finish("the server stopped answering");
    }
  };
}

function cancel() {
  if (!state.run) return;
  fetch(api("/api/cancel", { run: state.run.id }), { method: "POST" }).catch(() => {});
}

function exportAs(format) {
  const map = currentMap();
  const a = document.createElement("a");
  a.href = api("/api/export", { id: map.id, format, obs: state.observable });
  a.download = "";
  document.body.appendChild(a);
  a.click();
  a.remove();
}

function listen() {
  const overlay = $("overlay");
  let down = null;
  const at = (event) => {
    const r = overlay.getBoundingClientRect();
    return [event.clientX - r.left, event.clientY - r.top];
  };
  overlay.addEventListener("mousedown", (event) => {
    down = at(event);
  });
  overlay.addEventListener("mousemove", (event) => {
    const here = at(event);
    if (down && Math.hypot(here[0] - down[0], here[1] - down[1]) > 4) {
      drawOverlay({
        x: Math.min(down[0], here[0]),
        y: Math.min(down[1], here[1]),
        w: Math.abs(here[0] - down[0]),
        h: Math.abs(here[1] - down[1]),
      });
      return;
    }
    hover(cellAt(here[0], here[1]));
  });
  overlay.addEventListener("mouseleave", () => {
    if (!down) hover(null);
  });
  window.addEventListener("mouseup", (event) => {
    if (!down) return;
    const start = down;
    down = null;
    const end = at(event);
    drawOverlay();
    if (Math.hypot(end[0] - start[0], end[1] - start[1]) > 4) {
      zoom(start, end);
    } else {
      const cell = cellAt(end[0], end[1]);
      if (cell) trace(cell);
    }
  });
  $("observable").addEventListener("change", (event) => {
    state.observable = event.target.value;
    drawObservable().catch((e) => say(e.message));
  });
  $("boundary").addEventListener("change", () => drawOverlay());
  $("back").addEventListener("click", () => go(state.pos - 1));
  $("forward").addEventListener("click", () => go(state.pos + 1));
  // The browser's own back and forward move along the trail too (one
  // history entry a map), rather than leave the page.
  window.addEventListener("popstate", (event) => {
    const pos = event.state && event.state.pos;
    if (Number.isInteger(pos) && pos >= 0 && pos < state.trail.length) {
      show(pos).catch((e) => say(e.message));
    }
  });
  $("cancel").addEventListener("click", cancel);
  for (const b of document.querySelectorAll("#exports button")) {
    b.addEventListener("click", () => exportAs(b.dataset.format));
  }
  // Closing the page cancels its zoom (the server also notices the
  // progress stream close).
  window.addEventListener("pagehide", () => {
    if (state.run) navigator.sendBeacon(api("/api/cancel", { run: state.run.id }));
  });
}

async function main() {
  listen();
  try {
    await loadMap(0);
    state.trail = [0];
    history.replaceState({ pos: 0 }, "");
    await show(0);
    state.times.firstPaint = performance.now();
    document.body.dataset.ready = "1";
  } catch (e) {
    say(e.message);
  }
}

main();
