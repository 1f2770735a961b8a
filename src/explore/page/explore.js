// slidemap explore: the page. It asks the server for each map, each
// observable's cells (a picture in the figures' colours, with its legend),
// a cell's values, a cell's reference trace, zooms, the map again at a new
// value of a fixed parameter, and the orbit diagram along a line, and
// draws them; it computes nothing of the model itself.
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
  line: null, // the orbit diagram shown: { from, to, whole, data }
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
  // The last hover was of another map: its values go with it.
  $("hover-empty").hidden = false;
  $("hover-params").replaceChildren();
  $("hover-values").replaceChildren();
  delete $("hover").dataset.cell;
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
  drawFixed();
  const states = $("orbit-state");
  const chosen = states.value || "0";
  states.replaceChildren(
    ...map.states.map((q, k) => {
      const option = document.createElement("option");
      option.value = String(k);
      option.textContent = q.label;
      return option;
    }),
  );
  states.value = Number(chosen) < map.states.length ? chosen : "0";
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
    const first = state.maps.get(state.trail[0]);
    const moved = map.fixed
      .filter((f) => first.fixed.some((g) => g.name === f.name && g.value !== f.value))
      .map((f) => `, ${f.symbol} = ${num(f.value)}`)
      .join("");
    const horizon = ["transient", "window"]
      .filter((n) => map.times[n] !== first.times[n])
      .map((n) => `, ${n} ${num(map.times[n])}`)
      .join("");
    const start = map.x0.some((v, i) => v !== first.x0[i]) ? `, x(0) = ${map.x0.map(num).join(",")}` : "";
    b.textContent =
      k === 0
        ? `map (${map.x.count}\u00b2)`
        : `${k}: ${map.x.symbol} ${num(map.x.start)}\u2013${num(map.x.end)}, ${map.y.symbol} ${num(map.y.start)}\u2013${num(map.y.end)}${moved}${horizon}${start}`;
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

// `text` written upwards, centred at (x, y): an axis's or a bar's title.
function upright(c, x, y, text) {
  c.save();
  c.translate(x, y);
  c.rotate(-Math.PI / 2);
  c.textAlign = "center";
  c.fillText(text, 0, 0);
  c.restore();
}

// Sizes `canvas` to `width` by `height` CSS pixels at the screen's
// resolution, white; its context, drawing in CSS pixels.
function sized(canvas, width, height) {
  const dpr = window.devicePixelRatio || 1;
  canvas.width = Math.round(width * dpr);
  canvas.height = Math.round(height * dpr);
  canvas.style.width = `${width}px`;
  canvas.style.height = `${height}px`;
  const c = canvas.getContext("2d");
  c.setTransform(dpr, 0, 0, dpr, 0, 0);
  c.fillStyle = "#fff";
  c.fillRect(0, 0, width, height);
  return c;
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
  // The overlay over it, transparent.
  sized($("overlay"), width, height).clearRect(0, 0, width, height);
  const c = sized($("map"), width, height);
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
  upright(c, 16, plot.top + plot.height / 2, map.y.label);
  $("map").dataset.plot = JSON.stringify(plot);
}

function drawLegend() {
  const legend = state.picture.legend;
  const canvas = $("legend");
  const height = state.plot.top + state.plot.height + MARGIN.bottom;
  const font = "12px 'DejaVu Sans', sans-serif";
  // A class legend as wide as its widest entry, so none is clipped.
  const measure = canvas.getContext("2d");
  measure.font = font;
  const width =
    legend.kind === "bar"
      ? 110
      : Math.ceil(Math.max(...legend.classes.map((k) => measure.measureText(k.name).width), 100)) + 28;
  const c = sized(canvas, width, height);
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
  upright(c, 92, top + h / 2, legend.label);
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
  const px = (x) => p.left + ((x - x0) / (x1 - x0)) * p.width;
  const py = (y) => p.top + p.height - ((y - y0) / (y1 - y0)) * p.height;
  if ($("boundary").checked && !$("boundary-toggle").hidden) {
    c.fillStyle = "#000";
    for (const [x, y] of map.boundary) {
      c.beginPath();
      c.arc(px(x), py(y), 1.6, 0, 2 * Math.PI);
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
    drag = { x: px(r.x0), y: py(r.y1), w: px(r.x1) - px(r.x0), h: py(r.y0) - py(r.y1) };
  }
  // The line whose orbit diagram is shown (or is being drawn).
  const shown = state.line && state.line.map === map.id;
  const segment = drag && drag.line ? drag.line : shown && [
    [px(state.line.from[0]), py(state.line.from[1])],
    [px(state.line.to[0]), py(state.line.to[1])],
  ];
  if (segment) {
    c.save();
    c.beginPath();
    c.rect(p.left, p.top, p.width, p.height);
    c.clip();
    for (const [colour, width] of [["#fff", 4], ["#000", 1.5]]) {
      c.strokeStyle = colour;
      c.lineWidth = width;
      c.setLineDash(drag && drag.line ? [5, 3] : []);
      c.beginPath();
      c.moveTo(...segment[0]);
      c.lineTo(...segment[1]);
      c.stroke();
    }
    c.setLineDash([]);
    c.fillStyle = "#000";
    for (const end of segment) {
      c.beginPath();
      c.arc(end[0], end[1], 3, 0, 2 * Math.PI);
      c.fill();
    }
    c.restore();
  }
  if (drag && !drag.line) {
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

// The parameter values at CSS pixel `at`, within the map's first and last
// cell centres (its edges are half a cell beyond, where a parameter may be
// out of the model's range).
function insideAt(at) {
  const map = currentMap();
  const inside = (v, axis) =>
    Math.min(Math.max(v, Math.min(axis.start, axis.end)), Math.max(axis.start, axis.end));
  const [x, y] = valueAt(at[0], at[1]);
  return [inside(x, map.x), inside(y, map.y)];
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
  const [xa, ya, xb, yb] = [...insideAt(a), ...insideAt(b)];
  const n = $("resolution").value;
  const xs = Math.abs(xb - xa);
  const ys = Math.abs(yb - ya);
  await run({
    id: map.id,
    x0: snap(Math.min(xa, xb), xs),
    x1: snap(Math.max(xa, xb), xs),
    y0: snap(Math.min(ya, yb), ys),
    y1: snap(Math.max(ya, yb), ys),
    nx: n,
    ny: n,
  });
}

// The shown map swept again (its own axes and cells) with the settings of
// `changed`: a fixed parameter (`set: "NAME=VALUE"`), the transient and
// window, or the initial state (`start`).
async function resweep(changed) {
  if (state.run) {
    say(`zoom ${state.run.id} is still running; cancel it or wait for it`);
    drawFixed();
    return;
  }
  const map = currentMap();
  await run({
    id: map.id,
    x0: map.x.start,
    x1: map.x.end,
    y0: map.y.start,
    y1: map.y.end,
    nx: map.x.count,
    ny: map.y.count,
    ...changed,
  });
}

// Starts a new map of the shown one (`params`: the zoom's query) and
// follows its progress until it is shown.
async function run(params) {
  const map = currentMap();
  const started = performance.now();
  let run;
  try {
    run = await getJson("/api/zoom", params, { method: "POST" });
  } catch (e) {
    say(e.message);
    drawFixed();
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
    source.addEventListener(ending, (event) => {
      finish(JSON.parse(event.data).message);
      drawFixed();
    });
  }
  source.onerror = () => {
    if (state.run && source.readyState === EventSource.CLOSED) {
      finish("the server stopped answering");
    }
  };
}

// The sliders of the parameters the shown map holds fixed, each with the
// number beside it; either, changed, sweeps the map again at its value.
function drawFixed() {
  const map = currentMap();
  const rows = [];
  for (const f of map.fixed) {
    const name = document.createElement("label");
    name.textContent = `${f.symbol} (${f.name})`;
    name.title = f.label;
    const slider = document.createElement("input");
    slider.type = "range";
    slider.min = String(f.lo);
    slider.max = String(f.hi);
    slider.step = String((f.hi - f.lo) / 200);
    slider.value = String(f.value);
    slider.dataset.name = f.name;
    slider.setAttribute("aria-label", f.name);
    const box = document.createElement("input");
    box.type = "number";
    box.step = "any";
    box.value = String(f.value);
    box.dataset.name = f.name;
    box.setAttribute("aria-label", `${f.name} value`);
    slider.addEventListener("input", () => {
      box.value = String(snap(Number(slider.value), f.hi - f.lo));
    });
    const changed = (v) => {
      if (isFinite(v) && v !== f.value) resweep({ set: `${f.name}=${v}` });
    };
    slider.addEventListener("change", () => changed(snap(Number(slider.value), f.hi - f.lo)));
    box.addEventListener("change", () => changed(Number(box.value)));
    rows.push(name, slider, box);
  }
  $("fixed").replaceChildren(...rows);
  // The horizon and the start, swept again together.
  $("transient").value = String(map.times.transient);
  $("window").value = String(map.times.window);
  $("x0").value = map.x0.join(",");
}

// The map again at the horizon and start the page's boxes give.
function resweepHorizon() {
  resweep({
    transient: $("transient").value.trim(),
    window: $("window").value.trim(),
    start: $("x0").value.replace(/\s+/g, ""),
  });
}

// The orbit diagram of the shown map along the segment `from`, `to` (in
// its axes' values); `whole` is the line first drawn on the map, which a
// drag across the diagram narrows.
async function orbit(from, to, whole) {
  const map = currentMap();
  const started = performance.now();
  say("computing the orbit diagram along the line\u2026");
  try {
    const d = await getJson("/api/line", {
      id: map.id,
      x0: from[0],
      y0: from[1],
      x1: to[0],
      y1: to[1],
      n: $("orbit-count").value,
      var: $("orbit-state").value || "0",
    });
    whole = whole || { from: d.from, to: d.to };
    state.line = { from: d.from, to: d.to, whole, data: d, map: map.id };
    drawOrbit();
    drawOverlay();
    const same = (p, q) => p.every((v, i) => v === q[i]);
    $("orbit-whole").disabled = same(d.from, whole.from) && same(d.to, whole.to);
    const section = $("orbit");
    section.scrollIntoView({ block: "start" });
    state.times.orbit = performance.now() - started;
    section.dataset.drawn = `${map.id}:${d.from.join(",")}:${d.to.join(",")}:${d.count}`;
    say("");
  } catch (e) {
    say(e.message);
  }
}

// Where the orbit diagram's plot sits in its canvas, in CSS pixels, and
// the margin of its line's places beyond 0 and 1, so that no end's points
// are cut by the frame.
const ORBIT = { left: 74, right: 16, top: 12, bottom: 62, width: 640, height: 320, pad: 0.02 };

// Where place `s` along the line is drawn, and the place drawn at `x`.
const orbitX = (s) => ORBIT.left + ((s + ORBIT.pad) / (1 + 2 * ORBIT.pad)) * ORBIT.width;
const orbitPlace = (x) =>
  Math.min(Math.max(((x - ORBIT.left) / ORBIT.width) * (1 + 2 * ORBIT.pad) - ORBIT.pad, 0), 1);

function drawOrbit() {
  const d = state.line.data;
  const section = $("orbit");
  section.hidden = false;
  const moving = [
    [d.x, 0],
    [d.y, 1],
  ].filter(([, i]) => d.from[i] !== d.to[i]);
  const held = [
    [d.x, 0],
    [d.y, 1],
  ].filter(([, i]) => d.from[i] === d.to[i]);
  $("orbit-title").textContent = `orbit diagram of map ${state.line.map}: ${d.state.label} along ${moving
    .map(([a, i]) => `${a.symbol} ${num(d.from[i])}\u2192${num(d.to[i])}`)
    .join(", ")}${held.map(([a, i]) => `, ${a.symbol} = ${num(d.from[i])}`).join("")}`;
  $("orbit-note").textContent = `${d.count} points, each computed by ${d.method}; up to 256 section points of each are drawn, the last of its window.`;
  const canvas = $("orbit-canvas");
  const o = ORBIT;
  const width = o.left + o.width + o.right;
  const height = o.top + o.height + o.bottom;
  const c = sized(canvas, width, height);
  const finite = d.v.filter((v) => isFinite(v));
  let [lo, hi] = finite.length ? [Math.min(...finite), Math.max(...finite)] : [0, 1];
  if (!(hi > lo)) [lo, hi] = [lo - 0.5, hi + 0.5];
  const pad = 0.04 * (hi - lo);
  [lo, hi] = [lo - pad, hi + pad];
  const sx = orbitX;
  const sy = (v) => o.top + o.height - ((v - lo) / (hi - lo)) * o.height;
  // Points drawn translucent, so that where many land the diagram darkens.
  c.fillStyle = "rgba(0, 114, 178, 0.55)";
  let drawn = 0;
  for (let k = 0; k < d.s.length; k++) {
    if (!isFinite(d.v[k])) continue;
    c.fillRect(sx(d.s[k]) - 1, sy(d.v[k]) - 1, 2, 2);
    drawn++;
  }
  c.strokeStyle = "#000";
  c.lineWidth = 1;
  c.strokeRect(o.left - 0.5, o.top - 0.5, o.width + 1, o.height + 1);
  c.fillStyle = "#000";
  c.font = "12px 'DejaVu Sans', sans-serif";
  c.textAlign = "center";
  c.textBaseline = "top";
  // Each tick along the line names the value of every axis that moves.
  for (const s of [0, 0.25, 0.5, 0.75, 1]) {
    c.fillRect(sx(s) - 0.5, o.top + o.height, 1, 5);
    moving.forEach(([, i], row) => {
      const v = d.from[i] + s * (d.to[i] - d.from[i]);
      c.fillText(num(Number(v.toPrecision(4))), sx(s), o.top + o.height + 7 + 14 * row);
    });
  }
  c.fillText(
    moving.map(([a]) => a.label).join(" / "),
    o.left + o.width / 2,
    o.top + o.height + 9 + 14 * moving.length,
  );
  c.textAlign = "right";
  c.textBaseline = "middle";
  for (const v of ticks(lo, hi, 5)) {
    c.fillRect(o.left - 5, sy(v) - 0.5, 5, 1);
    c.fillText(num(v), o.left - 7, sy(v));
  }
  upright(c, 16, o.top + o.height / 2, d.state.label);
  canvas.dataset.plot = JSON.stringify({ left: o.left, top: o.top, width: o.width, height: o.height, pad: o.pad, drawn });
}

// A drag across the orbit diagram: the part of its line between.
function listenOrbit() {
  const canvas = $("orbit-canvas");
  let down = null;
  const at = (event) => event.clientX - canvas.getBoundingClientRect().left;
  canvas.addEventListener("mousedown", (event) => {
    down = at(event);
  });
  canvas.addEventListener("mousemove", (event) => {
    if (down === null || !state.line) return;
    drawOrbit();
    const c = canvas.getContext("2d");
    const here = at(event);
    c.fillStyle = "rgba(0, 0, 0, 0.12)";
    c.fillRect(Math.min(down, here), ORBIT.top, Math.abs(here - down), ORBIT.height);
  });
  window.addEventListener("mouseup", (event) => {
    if (down === null) return;
    const [a, b] = [orbitPlace(down), orbitPlace(at(event))].sort((p, q) => p - q);
    down = null;
    if (!state.line || b - a < 0.01) {
      if (state.line) drawOrbit();
      return;
    }
    const { from, to, whole } = state.line;
    const along = (s) => from.map((f, i) => f + s * (to[i] - f));
    orbit(along(a), along(b), whole);
  });
  $("orbit-whole").addEventListener("click", () => {
    if (state.line) orbit(state.line.whole.from, state.line.whole.to);
  });
  for (const id of ["orbit-state", "orbit-count"]) {
    $(id).addEventListener("change", () => {
      if (state.line) orbit(state.line.from, state.line.to, state.line.whole);
    });
  }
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
  let line = false;
  overlay.addEventListener("mousedown", (event) => {
    down = at(event);
    line = event.shiftKey || $("drag").value === "line";
  });
  overlay.addEventListener("mousemove", (event) => {
    const here = at(event);
    if (down && Math.hypot(here[0] - down[0], here[1] - down[1]) > 4) {
      if (line) {
        drawOverlay({ line: [down, here] });
        return;
      }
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
      if (line) {
        orbit(insideAt(start), insideAt(end));
      } else {
        zoom(start, end);
      }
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
  $("again").addEventListener("click", resweepHorizon);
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
  listenOrbit();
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
