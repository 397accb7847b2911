// inlay studio's captures and light panels. Pictures are drawn on canvases at a whole zoom k
// (each photo pixel k × k CSS pixels); photo pixel (x, y), centre of the top-left pixel at
// (0, 0), is at canvas position ((x + 0.5) k, (y + 0.5) k), and a pointer at CSS offset (u, v)
// is photo pixel (u / k − 0.5, v / k − 0.5).

const $ = (id) => document.getElementById(id);
const HANDLE_PX = 9;

/// Colours of the drawings, shared with the legend (style.css) and read by the tests.
export const COLOURS = {
  corner: "#ffea00",
  rows: ["#ef5350", "#ffa726", "#d4e157", "#66bb6a", "#26c6da", "#5c6bc0", "#ab47bc", "#ec407a"],
  axes: ["#ff1744", "#00e676", "#2979ff"],
  circle: "#00e676",
  handle: "#ffffff",
  light: "#ffd740",
};

let hooks = null;
const panel = { captures: null, view: null, light: null, circle: null, drag: null, k: 1 };

const fileUrl = (path) => `/files/${path.split("/").map(encodeURIComponent).join("/")}?v=${Date.now()}`;

function loadImage(path) {
  return new Promise((ok, fail) => {
    const img = new Image();
    img.onload = () => ok(img);
    img.onerror = () => fail(new Error(`${path}: cannot load the picture`));
    img.src = fileUrl(path);
  });
}

/// The largest whole zoom at which a `w`-pixel picture fits `room` CSS pixels (at most 4); a
/// picture wider than the room is shown at 1/n, the largest that fits.
function zoom(w, room) {
  if (w > room) return 1 / Math.ceil(w / Math.max(room, 1));
  return Math.max(1, Math.min(4, Math.floor(room / w)));
}

function zoomText(k) {
  return k >= 1 ? `${k}×` : `1/${Math.round(1 / k)}`;
}

/// The element on whole CSS pixels of the page, so that a pointer at a whole position is at a
/// known place on it.
export function alignBox(el) {
  el.style.marginLeft = "0px";
  el.style.marginTop = "0px";
  const r = el.getBoundingClientRect();
  el.style.marginLeft = `${Math.ceil(r.left) - r.left}px`;
  el.style.marginTop = `${Math.ceil(r.top) - r.top}px`;
}

function sizeCanvas(c, img, k) {
  c.width = Math.round(img.naturalWidth * k);
  c.height = Math.round(img.naturalHeight * k);
  c.style.width = `${c.width}px`;
  c.style.height = `${c.height}px`;
  const g = c.getContext("2d");
  // Photo pixels as squares when enlarged, averaged when reduced.
  g.imageSmoothingEnabled = k < 1;
  g.drawImage(img, 0, 0, c.width, c.height);
  alignBox(c.parentElement);
  return g;
}

function cell(tr, text, cls) {
  const td = document.createElement("td");
  if (text instanceof Node) td.appendChild(text);
  else td.textContent = text;
  if (cls) td.className = cls;
  tr.appendChild(td);
  return td;
}

function seconds(t) {
  if (t == null) return "?";
  return t >= 1 ? `${t} s` : `1/${Math.round(1 / t)} s`;
}

// --- Captures ---------------------------------------------------------------------------

export async function refreshCaptures() {
  const c = await hooks.api("/api/captures");
  panel.captures = c;
  const cal = c.calibration;
  $("cal-note").textContent = `Board ${cal.board} inner corners, ${(cal.square_m * 100).toFixed(1)} cm squares; ` +
    (cal.calibrated ? `calibrated, rms ${cal.rms_px.toFixed(3)} px.` : "not calibrated yet: run the calibrate stage.");
  const body = $("board-views").querySelector("tbody");
  body.replaceChildren();
  for (const v of cal.views) {
    const tr = document.createElement("tr");
    tr.id = `board-view-${v.index}`;
    tr.className = "pick";
    const name = v.path.split("/").pop() + (v.reference ? " (reference)" : "");
    cell(tr, name);
    cell(tr, v.size ? `${v.size[0]}×${v.size[1]}` : "");
    const st = cell(tr, v.status, v.status.replace(/ /g, "-"));
    if (v.reason) st.title = v.reason;
    cell(tr, v.rms_px == null ? "" : v.rms_px.toFixed(3));
    tr.addEventListener("click", () => showBoardView(v.index).catch((e) => hooks.log(`error: ${e.message}`, "error")));
    body.appendChild(tr);
  }
  const brackets = $("brackets");
  brackets.replaceChildren();
  for (const b of c.brackets) {
    const box = document.createElement("div");
    box.className = "bracket";
    const head = document.createElement("div");
    head.textContent = `ball view ${b.index}: ${b.images.length} exposures (${b.times_file}), stage ${b.stage} ${b.done ? "done" : "to do"}`;
    box.appendChild(head);
    if (b.error) {
      const e = document.createElement("div");
      e.className = "error";
      e.textContent = b.error;
      box.appendChild(e);
    }
    const strip = document.createElement("div");
    strip.className = "strip";
    const pictures = b.images.map((im) => ({ path: im.path, label: seconds(im.time_s) }));
    if (b.radiance) pictures.push({ path: b.radiance, label: "merged", ball: true });
    pictures.forEach((p, i) => {
      const fig = document.createElement("figure");
      fig.id = p.ball ? `ball-photo-${b.index}` : `bracket-${b.index}-${i}`;
      const img = document.createElement("img");
      img.src = fileUrl(p.path);
      img.alt = p.path;
      const cap = document.createElement("figcaption");
      cap.textContent = p.label;
      fig.append(img, cap);
      fig.addEventListener("click", () => showPicture(p.path, `${p.path} (${p.label})`));
      strip.appendChild(fig);
    });
    box.appendChild(strip);
    brackets.appendChild(box);
  }
  $("real-block").hidden = c.real.length === 0;
  const real = $("real");
  real.replaceChildren();
  for (const r of c.real) {
    const div = document.createElement("div");
    div.textContent = `${r.name}: ${r.kind}${r.model ? ` of ${r.model}` : ""}: `;
    for (const p of r.photos) {
      const a = document.createElement("button");
      a.type = "button";
      a.textContent = p.path.split("/").pop();
      a.addEventListener("click", () => showPicture(p.path, p.path));
      div.appendChild(a);
    }
    real.appendChild(div);
  }
  document.body.dataset.captures = String(Date.now());
  // The view on show stays; at first, the reference view.
  if (panel.view == null && cal.views.length) panel.view = Math.max(0, cal.views.findIndex((v) => v.reference));
  if (panel.view != null) await showBoardView(panel.view);
}

async function showPicture(path, title) {
  panel.view = null;
  for (const tr of $("board-views").querySelectorAll("tr")) tr.classList.remove("on");
  const img = await loadImage(path);
  const c = $("capture-canvas");
  const k = zoom(img.naturalWidth, $("capture-view").clientWidth);
  sizeCanvas(c, img, k);
  $("capture-title").textContent = title;
  $("capture-note").textContent = `${img.naturalWidth}×${img.naturalHeight} px, shown at ${zoomText(k)}.`;
}

export async function showBoardView(index) {
  panel.view = index;
  for (const tr of $("board-views").querySelectorAll("tr")) tr.classList.toggle("on", tr.id === `board-view-${index}`);
  const v = await hooks.api(`/api/captures/board/${index}`);
  const img = await loadImage(v.picture.path);
  const c = $("capture-canvas");
  const k = zoom(img.naturalWidth, $("capture-view").clientWidth);
  const g = sizeCanvas(c, img, k);
  const at = (p) => [(p[0] + 0.5) * k, (p[1] + 0.5) * k];
  // Rows of corners joined in the detector's order, as OpenCV draws them.
  const cols = Number(v.board.split("x")[0]);
  g.lineWidth = 1.5;
  for (let i = 1; i < v.corners_px.length; i++) {
    const row = Math.floor(v.ids[i] / cols);
    if (Math.floor(v.ids[i - 1] / cols) !== row) continue;
    g.strokeStyle = COLOURS.rows[row % COLOURS.rows.length];
    g.beginPath();
    g.moveTo(...at(v.corners_px[i - 1]));
    g.lineTo(...at(v.corners_px[i]));
    g.stroke();
  }
  if (v.axes_px) {
    v.axes_px.forEach((seg, i) => {
      const [a, b] = [at(seg[0]), at(seg[1])];
      g.strokeStyle = COLOURS.axes[i];
      g.fillStyle = COLOURS.axes[i];
      g.lineWidth = 3;
      g.beginPath();
      g.moveTo(...a);
      g.lineTo(...b);
      g.stroke();
      const ang = Math.atan2(b[1] - a[1], b[0] - a[0]);
      g.beginPath();
      g.moveTo(...b);
      g.lineTo(b[0] - 10 * Math.cos(ang - 0.4), b[1] - 10 * Math.sin(ang - 0.4));
      g.lineTo(b[0] - 10 * Math.cos(ang + 0.4), b[1] - 10 * Math.sin(ang + 0.4));
      g.fill();
      g.font = "bold 13px system-ui, sans-serif";
      g.fillText("XYZ"[i], b[0] + 6 * Math.cos(ang) - 4, b[1] + 6 * Math.sin(ang) + 12 * Math.max(0, Math.sin(ang)));
    });
  }
  // The corners last, on top: a dot of one colour at each, ringed in black.
  for (const p of v.corners_px) {
    const [x, y] = at(p);
    g.fillStyle = "#000";
    g.beginPath();
    g.arc(x, y, 3, 0, 2 * Math.PI);
    g.fill();
    g.fillStyle = COLOURS.corner;
    g.beginPath();
    g.arc(x, y, 2, 0, 2 * Math.PI);
    g.fill();
  }
  $("capture-title").textContent = `${v.picture.path}${v.used === true ? "" : v.used === false ? " (not used by the calibration)" : ""}`;
  const parts = [`${img.naturalWidth}×${img.naturalHeight} px at ${zoomText(k)}`];
  parts.push(v.detect_error ? v.detect_error : `${v.corners_px.length} corners${v.partial ? " (part of the board)" : ""}`);
  if (v.rms_px != null) parts.push(`reprojection rms ${v.rms_px.toFixed(3)} px`);
  if (v.axes_why) parts.push(v.axes_why);
  $("capture-note").textContent = parts.join("; ") + ".";
  document.body.dataset.boardView = JSON.stringify({ index, k, corners: v.corners_px, axes: v.axes_px });
}

// --- Light --------------------------------------------------------------------------------

export async function refreshLight() {
  const l = await hooks.api("/api/light");
  panel.light = l;
  panel.circle = l.circle ? { cx: l.circle.cx, cy: l.circle.cy, r: l.circle.r } : null;
  panel.ballImage = await loadImage(l.photo.path);
  drawBall();
  $("circle-note").textContent = l.circle
    ? `probe.circle = "${l.circle_setting}"` + (l.circle.found ? ` (found, confidence ${l.circle.confidence.toFixed(2)})` : "") + ` on ${l.photo.path}.`
    : l.circle_error || "";
  if (document.activeElement !== $("rotate")) $("rotate").value = l.rotate_deg;
  $("rotate-range").value = l.rotate_deg;
  const c = $("env-canvas");
  const body = $("lights").querySelector("tbody");
  body.replaceChildren();
  if (l.env) {
    const img = await loadImage(l.env.path);
    const k = zoom(img.naturalWidth, $("env-block").clientWidth);
    const g = sizeCanvas(c, img, k);
    l.lights.forEach((light, i) => {
      const x = (light.px[0] + 0.5) * k;
      const y = (light.px[1] + 0.5) * k;
      // The disc's angular radius on the map: W pixels are 360°.
      const rad = Math.max(6, (light.radius_deg / 360) * img.naturalWidth * k);
      g.strokeStyle = COLOURS.light;
      g.lineWidth = 2;
      g.beginPath();
      g.arc(x, y, rad, 0, 2 * Math.PI);
      g.stroke();
      g.fillStyle = COLOURS.light;
      g.font = "bold 13px system-ui, sans-serif";
      // The number beside the disc, inside the picture.
      const right = x + rad + 14 < c.width;
      g.textAlign = right ? "left" : "right";
      g.fillText(String(i + 1), right ? x + rad + 3 : x - rad - 3, Math.max(12, y - rad + 4));
      g.textAlign = "left";
      const tr = document.createElement("tr");
      cell(tr, String(i + 1));
      cell(tr, light.azimuth_deg.toFixed(1));
      cell(tr, light.elevation_deg.toFixed(1));
      cell(tr, (2 * light.radius_deg).toFixed(1));
      cell(tr, light.illuminance.toPrecision(3));
      body.appendChild(tr);
    });
    $("env-note").textContent = `${l.env.path}, ${l.env.size[0]}×${l.env.size[1]} lat-long at ${zoomText(k)} (centre: +X, left quarter: +Y, top: zenith); ` +
      (l.lights.length ? `${l.lights.length} bright source(s) found.` : "no bright source stands out.");
  } else {
    c.width = 1;
    c.height = 1;
    $("env-note").textContent = l.lights_error || l.env_why || "";
  }
  document.body.dataset.light = JSON.stringify({
    circle: panel.circle, rotate: l.rotate_deg, t: Date.now(),
    lights: l.lights.map((x) => ({ azimuth_deg: x.azimuth_deg, elevation_deg: x.elevation_deg, px: x.px })),
  });
}

function drawBall() {
  const img = panel.ballImage;
  if (!img) return;
  const c = $("ball-canvas");
  const k = zoom(img.naturalWidth, $("ball-block").clientWidth);
  panel.k = k;
  const g = sizeCanvas(c, img, k);
  const o = panel.circle;
  if (!o) return;
  const [x, y, r] = [(o.cx + 0.5) * k, (o.cy + 0.5) * k, o.r * k];
  g.strokeStyle = COLOURS.circle;
  g.lineWidth = 2;
  g.beginPath();
  g.arc(x, y, r, 0, 2 * Math.PI);
  g.stroke();
  g.beginPath();
  g.moveTo(x - 8, y);
  g.lineTo(x + 8, y);
  g.moveTo(x, y - 8);
  g.lineTo(x, y + 8);
  g.stroke();
  for (const [hx, hy] of [[x, y], [x + r, y]]) {
    g.fillStyle = COLOURS.handle;
    g.strokeStyle = "#000";
    g.lineWidth = 1;
    g.fillRect(hx - 4, hy - 4, 8, 8);
    g.strokeRect(hx - 4, hy - 4, 8, 8);
  }
}

async function saveCircle() {
  const o = panel.circle;
  try {
    const r = await hooks.api("/api/light/circle", {
      method: "PUT",
      headers: { "content-type": "application/json" },
      body: JSON.stringify({ cx: o.cx, cy: o.cy, r: o.r }),
    });
    $("circle-note").textContent = `saved probe.circle = "${r.circle}": the probe stage uses it from its next run.`;
    document.body.dataset.circleSaved = r.circle;
  } catch (e) {
    hooks.log(`error: ${e.message}`, "error");
  }
}

function wireBall() {
  const c = $("ball-canvas");
  const photo = (ev) => [ev.offsetX / panel.k - 0.5, ev.offsetY / panel.k - 0.5];
  c.addEventListener("pointerdown", (ev) => {
    const o = panel.circle;
    if (!o) return;
    const [px, py] = photo(ev);
    const k = panel.k;
    const d = Math.hypot(px - o.cx, py - o.cy) * k;
    if (d <= HANDLE_PX) panel.drag = { kind: "centre", dx: o.cx - px, dy: o.cy - py };
    else if (Math.abs(d - o.r * k) <= HANDLE_PX) panel.drag = { kind: "edge" };
    else return;
    c.setPointerCapture(ev.pointerId);
  });
  c.addEventListener("pointermove", (ev) => {
    const o = panel.circle;
    const d = panel.drag;
    if (!d || !o) return;
    const [px, py] = photo(ev);
    if (d.kind === "centre") {
      o.cx = px + d.dx;
      o.cy = py + d.dy;
    } else {
      o.r = Math.max(1, Math.hypot(px - o.cx, py - o.cy));
    }
    drawBall();
  });
  c.addEventListener("pointerup", (ev) => {
    if (!panel.drag) return;
    // Where the pointer let go, in photo pixels (for a test or a person checking the page).
    document.body.dataset.ballPointer = JSON.stringify(photo(ev));
    panel.drag = null;
    saveCircle();
  });
}

async function saveRotation(deg) {
  try {
    const r = await hooks.api("/api/light/rotation", {
      method: "PUT",
      headers: { "content-type": "application/json" },
      body: JSON.stringify({ deg }),
    });
    $("rotate-note").textContent = `saved probe.rotate = ${r.rotate_deg}°; previewing…`;
    document.body.dataset.rotationSaved = String(r.rotate_deg);
    hooks.requestPreview();
  } catch (e) {
    hooks.log(`error: ${e.message}`, "error");
  }
}

/// A refinement of the live preview arrived: shown here too, and the probe it used.
export function previewArrived(e, src) {
  $("light-preview").src = src;
  $("light-preview-note").textContent = `${e.spp} spp, ${e.seconds.toFixed(2)} s after the request`;
  if (e.level === 0 && !$("light").hidden) refreshLight().catch((x) => hooks.log(`error: ${x.message}`, "error"));
}

/// A run finished or failed: the panels show the files as they are now.
export function runEnded() {
  if (!$("captures").hidden) refreshCaptures().catch((e) => hooks.log(`error: ${e.message}`, "error"));
  if (!$("light").hidden) refreshLight().catch((e) => hooks.log(`error: ${e.message}`, "error"));
}

export function setUpPanels(h) {
  hooks = h;
  wireBall();
  $("rotate").addEventListener("change", () => {
    $("rotate-range").value = $("rotate").value;
    saveRotation(Number($("rotate").value));
  });
  $("rotate-range").addEventListener("input", () => {
    $("rotate").value = $("rotate-range").value;
  });
  $("rotate-range").addEventListener("change", () => saveRotation(Number($("rotate-range").value)));
  $("run-probe").addEventListener("click", () => hooks.runUntil("probe"));
}
