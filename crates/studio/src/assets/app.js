// inlay studio's page: the plate with the local scene's outline, the stages and their log.
// Plate pixels use the project's convention: the centre of the top-left pixel is (0, 0), so a
// pointer at CSS offset (x, y) over the plate shown at its own size is pixel (x - 0.5, y - 0.5).

const $ = (id) => document.getElementById(id);
const HIT_PX = 7;

const state = { points: [], selected: -1, dragging: false, grid: null, plateSize: null };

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
    await refreshGrid();
    await refreshState(false);
  } catch (e) {
    $("saved").textContent = "";
    log(`error: ${e.message}`, "error");
  }
}

function showStages(stages) {
  const body = $("stages").querySelector("tbody");
  body.replaceChildren();
  for (const s of stages) {
    const tr = document.createElement("tr");
    const cells = [s.stage, s.status, s.seconds == null ? "" : s.seconds.toFixed(2)];
    cells.forEach((t, i) => {
      const td = document.createElement("td");
      td.textContent = t;
      if (i === 1 && s.status === "done") td.className = "done";
      tr.appendChild(td);
    });
    body.appendChild(tr);
  }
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

function setUpCanvas() {
  const img = $("plate");
  const c = $("overlay");
  c.width = img.naturalWidth;
  c.height = img.naturalHeight;
  c.style.width = `${img.naturalWidth}px`;
  c.style.height = `${img.naturalHeight}px`;
  img.style.width = `${img.naturalWidth}px`;
  draw();
  document.body.dataset.ready = "1";
}

function wireCanvas() {
  const c = $("overlay");
  c.addEventListener("pointerdown", (ev) => {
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
    if (!state.dragging || state.selected < 0) return;
    state.points[state.selected] = pixelOf(ev);
    markUnsaved();
    draw();
  });
  c.addEventListener("pointerup", () => {
    state.dragging = false;
  });
  window.addEventListener("keydown", (ev) => {
    if (ev.key === "Delete" || ev.key === "Backspace") deleteSelected();
  });
}

function wireRuns() {
  const events = new EventSource("/api/events");
  events.onmessage = (m) => {
    const e = JSON.parse(m.data);
    if (e.kind === "progress") {
      $("progress").max = Math.max(e.total, 1);
      $("progress").value = e.done;
      $("progress-what").textContent = `${e.what}: ${e.done} of ${e.total}`;
    } else if (e.kind === "note" || e.kind === "status") {
      log(e.line);
      if (e.kind === "status") refreshState(false);
    } else if (e.kind === "error") {
      log(e.line, "error");
      refreshState(false);
    } else if (e.kind === "done") {
      log("run finished");
      refreshState(false).then(refreshGrid);
    } else if (e.kind === "started") {
      log("run started");
    }
  };
  $("run").addEventListener("click", () => api("/api/run", { method: "POST" }).catch((e) => log(`error: ${e.message}`, "error")));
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
  await refreshGrid();
}

main().catch((e) => log(`error: ${e.message}`, "error"));
