// inlay studio's page: the plate with the local scene's outline, the stages and their log.
// Plate pixels use the project's convention: the centre of the top-left pixel is (0, 0), so a
// pointer at CSS offset (x, y) over the plate shown at its own size is pixel (x - 0.5, y - 0.5).

import { setUpPanels, refreshCaptures, refreshLight, previewArrived, runEnded } from "/panels.js";

const $ = (id) => document.getElementById(id);
const HIT_PX = 7;

const state = {
  points: [], selected: -1, dragging: false, grid: null, plateSize: null,
  mode: "outline", objects: [], object: -1, moving: false, pending: false, nextPixel: null,
  corners: [], corner: -1, match: null, preview: null, method: "rectangle",
  // The stage records in run order, each one's run state, and which one a run is in.
  records: [], stageInfo: {}, current: -1, runUntil: null,
};

async function api(path, options = {}) {
  const r = await fetch(path, { credentials: "same-origin", ...options });
  const body = await r.json().catch(() => ({}));
  if (!r.ok) throw new Error(body.error || `${r.status} ${r.statusText}`);
  return body;
}

function log(line, cls) {
  const el = $("log");
  const div = document.createElement("div");
  if (cls) div.className = cls;
  div.textContent = line;
  el.appendChild(div);
  el.scrollTop = el.scrollHeight;
}

function draw() {
  // The outline as the page holds it, for a test or a person inspecting the page.
  document.body.dataset.points = JSON.stringify(state.points);
  align();
  const c = $("overlay");
  const g = c.getContext("2d");
  g.clearRect(0, 0, c.width, c.height);
  const at = (p) => [p[0] + 0.5, p[1] + 0.5];
  if (state.grid) {
    g.strokeStyle = "rgba(79, 195, 247, 0.7)";
    g.lineWidth = 1;
    for (const line of state.grid.grid_px) {
      g.beginPath();
      line.forEach((p, i) => (i ? g.lineTo(...at(p)) : g.moveTo(...at(p))));
      g.stroke();
    }
    g.strokeStyle = "rgba(255, 255, 255, 0.9)";
    for (const edge of state.grid.outline_px) {
      g.beginPath();
      edge.forEach((p, i) => (i ? g.lineTo(...at(p)) : g.moveTo(...at(p))));
      g.stroke();
    }
  }
  if (state.mode === "camera") {
    if (state.match) {
      g.strokeStyle = "rgba(255, 213, 79, 0.6)";
      g.lineWidth = 1;
      for (const line of state.match.grid_px) {
        g.beginPath();
        line.forEach((p, i) => (i ? g.lineTo(...at(p)) : g.moveTo(...at(p))));
        g.stroke();
      }
      g.strokeStyle = "#ef5350";
      g.setLineDash([6, 4]);
      g.beginPath();
      state.match.horizon_px.forEach((p, i) => (i ? g.lineTo(...at(p)) : g.moveTo(...at(p))));
      g.stroke();
      g.setLineDash([]);
    }
    if (state.method === "lines") {
      drawLines(g, at);
    } else {
      g.strokeStyle = "#4dd0e1";
      g.lineWidth = 1.5;
      g.beginPath();
      state.corners.forEach((p, i) => (i ? g.lineTo(...at(p)) : g.moveTo(...at(p))));
      if (state.corners.length === 4) g.closePath();
      g.stroke();
    }
    state.corners.forEach((p, i) => {
      g.fillStyle = i === state.corner ? "#ff8a65" : markColour(i);
      g.beginPath();
      g.arc(...at(p), 4, 0, 2 * Math.PI);
      g.fill();
    });
    $("match-step").textContent = state.corners.length < LINE_STEPS.length ? `next: ${LINE_STEPS[state.corners.length]}` : "all placed: drag a point to move it";
    document.body.dataset.corners = JSON.stringify(state.corners);
    return;
  }
  for (const o of state.objects) {
    const on = o.index === state.object;
    g.strokeStyle = on ? "#ff8a65" : "rgba(186, 104, 200, 0.9)";
    g.lineWidth = on ? 2 : 1.5;
    g.beginPath();
    o.footprint_px.forEach((p, i) => (i ? g.lineTo(...at(p)) : g.moveTo(...at(p))));
    g.stroke();
    if (o.axis_px.length === 2) {
      g.beginPath();
      g.moveTo(...at(o.axis_px[0]));
      g.lineTo(...at(o.axis_px[1]));
      g.stroke();
    }
  }
  if (state.points.length) {
    g.strokeStyle = "#ffd54f";
    g.lineWidth = 1.5;
    g.beginPath();
    state.points.forEach((p, i) => (i ? g.lineTo(...at(p)) : g.moveTo(...at(p))));
    if (state.points.length > 2) g.closePath();
    g.stroke();
    state.points.forEach((p, i) => {
      g.fillStyle = i === state.selected ? "#ff8a65" : "#ffd54f";
      g.beginPath();
      g.arc(...at(p), 4, 0, 2 * Math.PI);
      g.fill();
    });
  }
}

// Camera match from two pairs of floor lines (`inlay camera-match --lines`): the points in the
// order they are clicked.
const LINE_STEPS = [
  "the start of an X line", "its end (towards +X)", "the start of the other X line", "its end",
  "the start of a Y line", "its end", "the start of the other Y line", "its end",
  "the origin", "the start of the scale segment", "its end",
];

function needed() {
  return state.method === "lines" ? LINE_STEPS.length : 4;
}

// X lines red, Y lines green, the origin white, the scale segment cyan.
function markColour(i) {
  if (state.method !== "lines") return "#4dd0e1";
  return i < 4 ? "#ef5350" : i < 8 ? "#66bb6a" : i === 8 ? "#ffffff" : "#4dd0e1";
}

function drawLines(g, at) {
  g.lineWidth = 1.5;
  for (const [a, b] of [[0, 1], [2, 3], [4, 5], [6, 7], [9, 10]]) {
    if (state.corners.length <= b) continue;
    g.strokeStyle = markColour(a);
    g.beginPath();
    g.moveTo(...at(state.corners[a]));
    g.lineTo(...at(state.corners[b]));
    g.stroke();
  }
}

// The match request's target: the rectangle and its sides, or the lines file's content.
function matchTarget() {
  const c = state.corners;
  if (state.method !== "lines") {
    return { corners: c, size_m: [Number($("rect-w").value), Number($("rect-h").value)] };
  }
  return {
    lines: {
      x_lines: [[c[0], c[1]], [c[2], c[3]]],
      y_lines: [[c[4], c[5]], [c[6], c[7]]],
      origin_px: c[8],
      scale: { from_px: c[9], to_px: c[10], length_m: Number($("line-scale").value) },
    },
  };
}

function pixelOf(ev) {
  return [ev.offsetX - 0.5, ev.offsetY - 0.5];
}

function nearest(p) {
  let best = -1;
  let bestD = HIT_PX;
  state.points.forEach((q, i) => {
    const d = Math.hypot(q[0] - p[0], q[1] - p[1]);
    if (d <= bestD) {
      best = i;
      bestD = d;
    }
  });
  return best;
}

function markUnsaved() {
  $("saved").textContent = "";
  state.grid = null;
}

function deleteSelected() {
  if (state.selected < 0) return;
  state.points.splice(state.selected, 1);
  state.selected = -1;
  markUnsaved();
  draw();
}

async function refreshGrid() {
  const r = await api("/api/grid");
  state.grid = r.grid;
  $("grid-note").textContent = r.grid
    ? `Outline on the table: ${r.grid.area_m2.toFixed(3)} m², grid every ${(r.grid.spacing_m * 100).toFixed(0)} cm (through the calibrated lens).`
    : r.why || "";
  draw();
}

async function save() {
  try {
    const r = await api("/api/polygon", {
      method: "PUT",
      headers: { "content-type": "application/json" },
      body: JSON.stringify({ pixels: state.points }),
    });
    $("saved").textContent = `saved ${r.saved} points`;
    requestPreview();
    await refreshGrid();
    await refreshState(false);
  } catch (e) {
    $("saved").textContent = "";
    log(`error: ${e.message}`, "error");
  }
}

function info(name) {
  if (!state.stageInfo[name]) state.stageInfo[name] = { lines: [], progress: null, error: null, open: false };
  return state.stageInfo[name];
}

function showStages(stages) {
  if (stages) state.records = stages;
  const body = $("stages").querySelector("tbody");
  body.replaceChildren();
  state.records.forEach((s, i) => {
    const st = info(s.stage);
    const tr = document.createElement("tr");
    tr.id = `stage-${s.stage}`;
    const name = document.createElement("td");
    name.textContent = s.stage;
    name.className = "stage-name";
    name.title = "show its log";
    name.addEventListener("click", () => {
      st.open = !st.open;
      showStages();
    });
    tr.appendChild(name);
    const status = document.createElement("td");
    if (i === state.current && st.progress) {
      const bar = document.createElement("progress");
      bar.max = Math.max(st.progress.total, 1);
      bar.value = st.progress.done;
      bar.title = `${st.progress.what}: ${st.progress.done} of ${st.progress.total}`;
      status.appendChild(bar);
    } else if (i === state.current) {
      status.textContent = "running";
      status.className = "running";
    } else if (st.error) {
      status.textContent = "failed";
      status.className = "failed";
    } else {
      status.textContent = s.status;
      if (s.status === "done") status.className = "done";
    }
    tr.appendChild(status);
    const secs = document.createElement("td");
    secs.textContent = s.seconds == null ? "" : s.seconds.toFixed(2);
    tr.appendChild(secs);
    const act = document.createElement("td");
    const run = document.createElement("button");
    run.type = "button";
    run.textContent = "Run to";
    run.title = `run the stages up to ${s.kind}`;
    run.className = "small";
    run.dataset.until = s.kind;
    run.addEventListener("click", () => runUntil(s.kind));
    act.appendChild(run);
    tr.appendChild(act);
    body.appendChild(tr);
    if (st.error) {
      const er = document.createElement("tr");
      er.className = "stage-error";
      const td = document.createElement("td");
      td.colSpan = 4;
      td.textContent = st.error;
      er.appendChild(td);
      body.appendChild(er);
    }
    if (st.open) {
      const lr = document.createElement("tr");
      lr.className = "stage-log";
      const td = document.createElement("td");
      td.colSpan = 4;
      td.textContent = st.lines.length ? st.lines.join("\n") : "(nothing logged in this session)";
      lr.appendChild(td);
      body.appendChild(lr);
    }
  });
}

function runUntil(until) {
  const body = until ? JSON.stringify({ until }) : "";
  const headers = until ? { "content-type": "application/json" } : {};
  api("/api/run", { method: "POST", headers, body }).catch((e) => log(`error: ${e.message}`, "error"));
}

async function refreshState(loadPoints) {
  const s = await api("/api/state");
  $("project").textContent = s.project.plate;
  showStages(s.stages);
  if (loadPoints) {
    state.points = s.polygon.map((p) => [p[0], p[1]]);
    state.plateSize = s.plate.size;
  }
  return s;
}

// The plate on whole CSS pixels: crisp, and a pointer at a whole position is a plate pixel.
// Again after anything above it changes height.
function align() {
  const area = $("stage-area");
  area.style.marginLeft = "0px";
  area.style.marginTop = "0px";
  const r = area.getBoundingClientRect();
  area.style.marginLeft = `${Math.ceil(r.left) - r.left}px`;
  area.style.marginTop = `${Math.ceil(r.top) - r.top}px`;
}

function setUpCanvas() {
  const img = $("plate");
  const c = $("overlay");
  c.width = img.naturalWidth;
  c.height = img.naturalHeight;
  c.style.width = `${img.naturalWidth}px`;
  c.style.height = `${img.naturalHeight}px`;
  img.style.width = `${img.naturalWidth}px`;
  align();
  draw();
  document.body.dataset.ready = "1";
}

// Objects: moved where the pointer's ray meets the table (the server intersects it through
// the calibrated lens), one request at a time, the last position always sent.
async function moveObject(pixel) {
  if (state.object < 0) return;
  if (state.pending) {
    state.nextPixel = pixel;
    return;
  }
  state.pending = true;
  document.body.dataset.lastPixel = JSON.stringify(pixel);
  try {
    await api(`/api/objects/${state.object}`, {
      method: "PUT",
      headers: { "content-type": "application/json" },
      body: JSON.stringify({ pixel }),
    });
    await refreshObjects();
  } catch (e) {
    log(`error: ${e.message}`, "error");
  } finally {
    state.pending = false;
  }
  if (state.nextPixel) {
    const next = state.nextPixel;
    state.nextPixel = null;
    await moveObject(next);
  } else if (!state.moving) {
    document.body.dataset.moved = String(Date.now());
    requestPreview();
  }
}

function showObjects() {
  const body = $("objects").querySelector("tbody");
  body.replaceChildren();
  for (const o of state.objects) {
    const tr = document.createElement("tr");
    const pick = document.createElement("input");
    pick.type = "radio";
    pick.name = "object";
    pick.id = `object-${o.index}`;
    pick.checked = o.index === state.object;
    pick.addEventListener("change", () => selectObject(o.index));
    const cells = [pick, String(o.index), o.kind, o.position_m.map((v) => v.toFixed(3)).join(", "), o.proxy ? "yes" : ""];
    for (const c of cells) {
      const td = document.createElement("td");
      if (typeof c === "string") td.textContent = c;
      else td.appendChild(c);
      tr.appendChild(td);
    }
    body.appendChild(tr);
  }
}

function selectObject(i) {
  state.object = i;
  const o = state.objects.find((x) => x.index === i);
  if (o) {
    $("obj-yaw").value = o.rotate_z_deg;
    $("obj-size").value = o.size;
    $("obj-proxy").checked = o.proxy;
  }
  draw();
}

async function refreshObjects() {
  const r = await api("/api/objects");
  state.objects = r.objects;
  showObjects();
  draw();
}

async function refreshMeshes() {
  const r = await api("/api/meshes");
  const sel = $("mesh-file");
  sel.replaceChildren();
  for (const m of r.meshes) {
    const o = document.createElement("option");
    o.value = m;
    o.textContent = m;
    sel.appendChild(o);
  }
  $("add-mesh").disabled = r.meshes.length === 0;
  if (!r.meshes.length) {
    const o = document.createElement("option");
    o.textContent = "(no OBJ, PLY or glTF file in the project)";
    sel.appendChild(o);
  }
}

async function addObject(kind, path) {
  try {
    const r = await api("/api/objects", {
      method: "POST",
      headers: { "content-type": "application/json" },
      body: JSON.stringify(path ? { kind, path } : { kind }),
    });
    await refreshObjects();
    selectObject(r.index);
    showObjects();
  } catch (e) {
    log(`error: ${e.message}`, "error");
  }
}

async function applyObject() {
  if (state.object < 0) return;
  const hex = $("obj-colour").value;
  const albedo = [1, 3, 5].map((k) => parseInt(hex.slice(k, k + 2), 16) / 255);
  const type = $("obj-material").value;
  const material = type === "glass" ? { type, ior: 1.5 } : type === "roughplastic" ? { type, albedo, alpha: 0.1, ior: 1.5 } : { type, albedo };
  try {
    await api(`/api/objects/${state.object}`, {
      method: "PUT",
      headers: { "content-type": "application/json" },
      body: JSON.stringify({
        rotate_z_deg: Number($("obj-yaw").value),
        size: Number($("obj-size").value),
        proxy: $("obj-proxy").checked,
        material,
      }),
    });
    await refreshObjects();
    requestPreview();
  } catch (e) {
    log(`error: ${e.message}`, "error");
  }
}

async function matchCamera(save) {
  if (state.corners.length !== needed()) {
    $("match-note").textContent = state.method === "lines" ? "place the lines, the origin and the scale first" : "click four corners first";
    return;
  }
  try {
    const r = await api("/api/camera-match", {
      method: "POST",
      headers: { "content-type": "application/json" },
      body: JSON.stringify({ ...matchTarget(), save }),
    });
    state.match = r;
    const f = r.camera.K[0][0];
    $("match-note").textContent = `focal ${f.toFixed(1)} px (${r.report.focal_source}), rms ${r.rms_px.toFixed(2)} px` + (r.saved ? `; saved ${r.saved}` : "");
    document.body.dataset.matched = String(Date.now());
  } catch (e) {
    state.match = null;
    $("match-note").textContent = "";
    log(`error: ${e.message}`, "error");
  }
  draw();
}

function cornerDown(p) {
  const i = state.corners.findIndex((q) => Math.hypot(q[0] - p[0], q[1] - p[1]) <= HIT_PX);
  if (i >= 0) {
    state.corner = i;
    state.dragging = true;
  } else if (state.corners.length < needed()) {
    state.corners.push(p);
    state.corner = state.corners.length - 1;
  }
  draw();
}

function wireCanvas() {
  const c = $("overlay");
  c.addEventListener("pointerdown", (ev) => {
    if (state.mode === "camera") {
      c.setPointerCapture(ev.pointerId);
      cornerDown(pixelOf(ev));
      return;
    }
    if (state.mode === "objects") {
      state.moving = true;
      c.setPointerCapture(ev.pointerId);
      moveObject(pixelOf(ev));
      return;
    }
    const p = pixelOf(ev);
    const i = nearest(p);
    if (i >= 0) {
      state.selected = i;
      state.dragging = true;
      c.setPointerCapture(ev.pointerId);
    } else {
      state.points.push(p);
      state.selected = state.points.length - 1;
      markUnsaved();
    }
    draw();
  });
  c.addEventListener("pointermove", (ev) => {
    if (state.mode === "camera") {
      if (state.dragging && state.corner >= 0) {
        state.corners[state.corner] = pixelOf(ev);
        draw();
      }
      return;
    }
    if (state.mode === "objects") {
      if (state.moving) moveObject(pixelOf(ev));
      return;
    }
    if (!state.dragging || state.selected < 0) return;
    state.points[state.selected] = pixelOf(ev);
    markUnsaved();
    draw();
  });
  c.addEventListener("pointerup", (ev) => {
    const draggedCorner = state.mode === "camera" && state.dragging;
    state.dragging = false;
    // The floor grid and the horizon follow a dragged corner.
    if (draggedCorner && state.corners.length === needed()) matchCamera(false);
    if (state.mode === "objects" && state.moving) {
      state.moving = false;
      moveObject(pixelOf(ev));
    }
  });
  window.addEventListener("keydown", (ev) => {
    if (ev.key === "Delete" || ev.key === "Backspace") deleteSelected();
  });
}

// The live preview: a differential insertion at reduced size, refined a few times; each
// refinement replaces the picture. The slider shows the plate left of it, the preview right.
function showPreview() {
  const e = state.preview;
  if (!e) return;
  const view = $("preview-view").value;
  const file = view === "final" ? e.final : `${e.passes}/${view}.png`;
  const img = $("preview-image");
  const w = state.plateSize ? state.plateSize[0] : 320;
  img.style.width = `${w}px`;
  $("preview-plate").style.width = `${w}px`;
  img.src = `/files/${file.split("/").map(encodeURIComponent).join("/")}?v=${e.level}-${Date.now()}`;
  const split = Number($("preview-split").value);
  img.style.clipPath = `inset(0 0 0 ${split}%)`;
  $("preview-note").textContent = `${e.spp} spp (${e.level + 1} of ${e.levels}), ${e.seconds.toFixed(2)} s after the request`;
  document.body.dataset.previewLevel = String(e.level);
  previewArrived(e, img.src);
}

function requestPreview() {
  api("/api/preview", { method: "POST" }).catch((e) => log(`error: ${e.message}`, "error"));
}

function wireRuns() {
  const events = new EventSource("/api/events");
  events.onmessage = (m) => {
    const e = JSON.parse(m.data);
    if (e.kind === "preview") {
      state.preview = e;
      showPreview();
      return;
    }
    if (e.kind === "preview-error") {
      $("preview-note").textContent = e.line;
      return;
    }
    const cur = state.records[state.current];
    if (e.kind === "progress") {
      $("progress").max = Math.max(e.total, 1);
      $("progress").value = e.done;
      const where = cur && cur.stage !== e.what ? `${cur.stage}: ` : "";
      $("progress-what").textContent = `${where}${e.what}: ${e.done} of ${e.total}`;
      if (cur) {
        info(cur.stage).progress = { what: e.what, done: e.done, total: e.total };
        showStages();
      }
    } else if (e.kind === "note" || e.kind === "status") {
      log(e.line);
      // "stage NAME: ran in …" ends that stage; the run goes on with the next record.
      const m = e.kind === "status" && /^stage ([^:]+):/.exec(e.line);
      const at = m ? state.records.findIndex((r) => r.stage === m[1]) : -1;
      if (at >= 0) {
        info(m[1]).lines.push(e.line);
        info(m[1]).progress = null;
        state.current = at + 1;
        refreshState(false);
      } else if (cur) {
        info(cur.stage).lines.push(e.line);
      }
    } else if (e.kind === "error") {
      log(e.line, "error");
      // The CLI's one line, on the stage it names (else the one the run was in).
      const m = /^error: stage ([^:]+):/.exec(e.line);
      const name = m && state.records.some((r) => r.stage === m[1]) ? m[1] : cur && cur.stage;
      if (name) {
        info(name).error = e.line;
        info(name).lines.push(e.line);
      }
      state.current = -1;
      refreshState(false);
      runEnded();
    } else if (e.kind === "done") {
      log("run finished");
      state.current = -1;
      refreshState(false).then(refreshGrid);
      runEnded();
    } else if (e.kind === "started") {
      log(e.until ? `run started (up to ${e.until})` : "run started");
      for (const r of state.records) {
        info(r.stage).error = null;
        info(r.stage).progress = null;
      }
      state.current = 0;
      showStages();
    }
  };
  $("run").addEventListener("click", () => runUntil(null));
  $("stop").addEventListener("click", () => api("/api/cancel", { method: "POST" }));
}

async function main() {
  const s = await refreshState(true);
  const img = $("plate");
  img.addEventListener("load", setUpCanvas);
  img.src = `/files/${s.plate.path.split("/").map(encodeURIComponent).join("/")}`;
  wireCanvas();
  wireRuns();
  $("delete").addEventListener("click", deleteSelected);
  $("clear").addEventListener("click", () => {
    state.points = [];
    state.selected = -1;
    markUnsaved();
    draw();
  });
  $("save").addEventListener("click", save);
  for (const r of document.querySelectorAll("input[name=mode]")) {
    r.addEventListener("change", () => {
      state.mode = r.value;
      state.selected = -1;
      $("outline-tools").style.display = state.mode === "outline" ? "" : "none";
      $("camera-tools").style.display = state.mode === "camera" ? "" : "none";
      align();
      draw();
    });
  }
  $("add-sphere").addEventListener("click", () => addObject("sphere"));
  $("add-box").addEventListener("click", () => addObject("box"));
  $("add-mesh").addEventListener("click", () => addObject("mesh", $("mesh-file").value));
  setUpPanels({ api, log, requestPreview, runUntil });
  for (const b of document.querySelectorAll("#tabs button")) {
    b.addEventListener("click", () => showPanel(b.dataset.panel));
  }
  $("obj-apply").addEventListener("click", applyObject);
  $("match").addEventListener("click", () => matchCamera(false));
  $("match-method").addEventListener("change", () => {
    state.method = $("match-method").value;
    state.corners = [];
    state.corner = -1;
    state.match = null;
    $("rect-tools").style.display = state.method === "lines" ? "none" : "";
    $("lines-tools").style.display = state.method === "lines" ? "" : "none";
    $("match-note").textContent = "";
    draw();
  });
  $("preview").addEventListener("click", requestPreview);
  $("preview-view").addEventListener("change", showPreview);
  $("preview-split").addEventListener("input", () => {
    $("preview-image").style.clipPath = `inset(0 0 0 ${$("preview-split").value}%)`;
  });
  $("preview-plate").src = img.src;
  $("match-save").addEventListener("click", () => matchCamera(true));
  await refreshObjects();
  await refreshGrid();
  await refreshMeshes();
}

// One panel on show at a time; the captures and light panels read the files when shown.
function showPanel(name) {
  for (const b of document.querySelectorAll("#tabs button")) b.classList.toggle("on", b.dataset.panel === name);
  for (const p of document.querySelectorAll("main > .panel")) p.hidden = p.id !== name;
  document.body.dataset.panel = name;
  const fail = (e) => log(`error: ${e.message}`, "error");
  if (name === "captures") refreshCaptures().catch(fail);
  if (name === "light") refreshLight().catch(fail);
  if (name === "view") {
    align();
    refreshMeshes().catch(fail);
  }
}

window.addEventListener("resize", align);
main().catch((e) => log(`error: ${e.message}`, "error"));
