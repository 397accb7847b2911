//! The studio's routes: the page and its assets, the project's state, files of the project,
//! the local scene's outline, runs of the pipeline with their events.

use std::convert::Infallible;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use axum::body::Body;
use axum::extract::{DefaultBodyLimit, Path as UrlPath, State};
use axum::http::{header, StatusCode};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post, put};
use axum::{Json, Router};
use inlay_pipeline::project::Project;
use serde::{Deserialize, Serialize};
use tokio_stream::StreamExt;

use crate::{assets, inside, AppState, MAX_BODY_BYTES};

/// The router with every route behind the security guard.
pub(crate) fn router(state: Arc<AppState>) -> Router {
    Router::new()
        .route("/", get(assets::index))
        .route("/app.js", get(assets::script))
        .route("/panels.js", get(assets::panels))
        .route("/style.css", get(assets::style))
        .route("/api/state", get(project_state))
        .route("/api/polygon", put(save_polygon))
        .route("/api/grid", get(grid))
        .route("/api/objects", get(list_objects).post(add_object))
        .route("/api/meshes", get(crate::meshes::list))
        .route("/api/captures", get(crate::captures::list))
        .route("/api/captures/board/{index}", get(crate::captures::board_view))
        .route("/api/light", get(crate::light::light))
        .route("/api/light/circle", put(crate::light::save_circle))
        .route("/api/light/rotation", put(crate::light::save_rotation))
        .route("/api/objects/{index}", put(edit_object))
        .route("/api/camera-match", post(camera_match))
        .route("/api/preview", post(preview))
        .route("/api/run", post(run))
        .route("/api/cancel", post(cancel))
        .route("/api/events", get(events))
        .route("/files/{*path}", get(file))
        .fallback(|| async { (StatusCode::NOT_FOUND, "no such page\n") })
        .layer(DefaultBodyLimit::max(MAX_BODY_BYTES))
        .layer(axum::middleware::from_fn_with_state(state.clone(), crate::security::guard))
        .with_state(state)
}

/// A 4xx or 5xx with a one-line message (the CLI's message for pipeline errors).
pub(crate) struct Problem(pub StatusCode, pub String);

impl IntoResponse for Problem {
    fn into_response(self) -> Response {
        (self.0, Json(serde_json::json!({"error": self.1}))).into_response()
    }
}

pub(crate) fn bad(msg: impl Into<String>) -> Problem {
    Problem(StatusCode::BAD_REQUEST, msg.into())
}

/// An error and its causes on one line, as the CLI prints them ([`inlay_pipeline::error_line`]).
pub(crate) fn chain(e: &(dyn std::error::Error + 'static)) -> String {
    inlay_pipeline::error_line(e)
}

pub(crate) fn load(root: &Path) -> Result<Project, Problem> {
    Project::load(root).map_err(|e| Problem(StatusCode::UNPROCESSABLE_ENTITY, chain(&e)))
}

/// The calibrated camera (`out/camera.json`), when the calibrate stage has run.
pub(crate) fn camera(root: &Path, p: &Project) -> Option<inlay_core::PinholeCamera> {
    inlay_io::read_camera(&root.join(&p.out).join("camera.json")).ok()
}

/// One stage's record in `out/`.
#[derive(Serialize)]
struct StageState {
    /// The record's name (`hdr_1`).
    stage: String,
    /// The stage it is a run of (`hdr`): what a run up to it names.
    kind: &'static str,
    status: &'static str,
    seconds: Option<f64>,
}

/// The stages of the project in order (the pipeline's record names), each done (its record is
/// there) or not.
fn stages(root: &Path, p: &Project) -> Vec<StageState> {
    let out = root.join(&p.out);
    p.stage_records()
        .into_iter()
        .map(|(kind, stage)| {
            let record = std::fs::read_to_string(inlay_pipeline::project::record_file(&out, &stage))
                .ok()
                .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
            let seconds = record.as_ref().and_then(|r| r["seconds"].as_f64());
            StageState {
                stage,
                kind: kind.name(),
                status: if record.is_some() { "done" } else { "to do" },
                seconds,
            }
        })
        .collect()
}

/// `GET /api/state`: the project as its files say now.
async fn project_state(State(s): State<Arc<AppState>>) -> Result<Json<serde_json::Value>, Problem> {
    let p = load(&s.root)?;
    let plate = inlay_io::read_rgb8(&s.root.join(&p.plate)).ok().map(|i| [i.width, i.height]);
    let polygon = p.scene.local.as_ref().and_then(|l| l.ground_pixels.clone()).unwrap_or_default();
    let running = s.running.lock().map(|r| r.is_some()).unwrap_or(false);
    Ok(Json(serde_json::json!({
        "project": p,
        "plate": {"path": p.plate, "size": plate},
        "calibrated": camera(&s.root, &p).is_some(),
        "polygon": polygon,
        "stages": stages(&s.root, &p),
        "running": running,
    })))
}

/// The outline of `PUT /api/polygon`: pixels on the plate, in order round it.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PolygonBody {
    pixels: Vec<[f64; 2]>,
}

/// `PUT /api/polygon`: saves the outline into `project.toml` (`[scene.local] ground_pixels`).
async fn save_polygon(
    State(s): State<Arc<AppState>>,
    body: Result<Json<PolygonBody>, axum::extract::rejection::JsonRejection>,
) -> Result<Json<serde_json::Value>, Problem> {
    let Json(body) = body.map_err(|e| Problem(e.status(), e.body_text()))?;
    let mut p = load(&s.root)?;
    let size = inlay_io::read_rgb8(&s.root.join(&p.plate)).map_err(|e| bad(e.to_string()))?;
    let (w, h) = (size.width as f64, size.height as f64);
    if body.pixels.len() > 1000 {
        return Err(bad(format!("{} points: at most 1000", body.pixels.len())));
    }
    for (i, q) in body.pixels.iter().enumerate() {
        if !(q[0].is_finite()
            && q[1].is_finite()
            && q[0] >= -0.5
            && q[1] >= -0.5
            && q[0] <= w - 0.5
            && q[1] <= h - 0.5)
        {
            return Err(bad(format!("point {i} ({}, {}) is outside the {w}x{h} plate", q[0], q[1])));
        }
    }
    if body.pixels.len() >= 3 {
        if let Some(cam) = camera(&s.root, &p) {
            crate::geometry::ground_overlay(&cam, &body.pixels, 0.0).map_err(bad)?;
        }
    }
    let mut local = p.scene.local.clone().unwrap_or_default();
    local.ground_pixels = (!body.pixels.is_empty()).then(|| body.pixels.clone());
    local.ground_points = None;
    p.scene.local = (local.ground_pixels.is_some() || local.albedo != Default::default()).then_some(local);
    p.validate().map_err(|e| bad(e.to_string()))?;
    p.save(&s.root).map_err(|e| Problem(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?;
    Ok(Json(serde_json::json!({"saved": body.pixels.len()})))
}

/// `GET /api/grid`: the saved outline back-projected onto the table with its metric grid.
async fn grid(State(s): State<Arc<AppState>>) -> Result<Json<serde_json::Value>, Problem> {
    let p = load(&s.root)?;
    let Some(cam) = camera(&s.root, &p) else {
        return Ok(Json(serde_json::json!({"grid": null, "why": "no camera yet: run the calibrate stage"})));
    };
    let pixels = p.scene.local.as_ref().and_then(|l| l.ground_pixels.clone()).unwrap_or_default();
    if pixels.len() < 3 {
        return Ok(Json(serde_json::json!({"grid": null, "why": "click at least 3 points"})));
    }
    match crate::geometry::ground_overlay(&cam, &pixels, 0.0) {
        Ok(o) => Ok(Json(serde_json::json!({"grid": o}))),
        Err(why) => Ok(Json(serde_json::json!({"grid": null, "why": why}))),
    }
}

/// The observer of a run started from the page: every event goes to the page as JSON.
struct PageObserver {
    events: tokio::sync::broadcast::Sender<String>,
    cancel: Arc<AtomicBool>,
}

impl PageObserver {
    fn send(&self, v: serde_json::Value) {
        let _ = self.events.send(v.to_string());
    }
}

impl inlay_pipeline::Observer for PageObserver {
    fn progress(&self, what: &str, done: usize, total: usize) {
        self.send(serde_json::json!({"kind": "progress", "what": what, "done": done, "total": total}));
    }
    fn note(&self, line: &str) {
        self.send(serde_json::json!({"kind": "note", "line": line}));
    }
    fn status(&self, line: &str) {
        self.send(serde_json::json!({"kind": "status", "line": line}));
    }
    fn cancel_flag(&self) -> &AtomicBool {
        &self.cancel
    }
}

/// `POST /api/run` body (optional): stop after this stage (`{"until": "probe"}`; default: the
/// whole project).
#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RunBody {
    #[serde(default)]
    until: Option<String>,
}

/// `POST /api/run`: runs the project's stages (those whose inputs changed), all of them or up
/// to `until`, on a thread of its own; 409 while a run is under way.
async fn run(State(s): State<Arc<AppState>>, body: axum::body::Bytes) -> Result<Response, Problem> {
    let body: RunBody = if body.iter().all(|b| b.is_ascii_whitespace()) {
        RunBody::default()
    } else {
        serde_json::from_slice(&body).map_err(|e| bad(format!("the run's body: {e}")))?
    };
    let until =
        body.until.as_deref().map(inlay_pipeline::Stage::parse).transpose().map_err(|e| bad(chain(&e)))?;
    if until == Some(inlay_pipeline::Stage::Track) {
        return Err(bad("track is not a stage of a project's run"));
    }
    let cancel = Arc::new(AtomicBool::new(false));
    {
        let mut running =
            s.running.lock().map_err(|_| Problem(StatusCode::INTERNAL_SERVER_ERROR, "state".into()))?;
        if running.is_some() {
            return Err(Problem(StatusCode::CONFLICT, "a run is under way: stop it first".into()));
        }
        *running = Some(cancel.clone());
    }
    let state = s.clone();
    std::thread::spawn(move || {
        let obs = PageObserver { events: state.events.clone(), cancel };
        obs.send(serde_json::json!({"kind": "started", "until": until.map(|u| u.name())}));
        let settings = inlay_pipeline::project::RunSettings { until, ..Default::default() };
        let result = inlay_pipeline::project::run_project(&state.root, &settings, &obs);
        if let Ok(mut r) = state.running.lock() {
            *r = None;
        }
        match result {
            Ok(reports) => obs.send(serde_json::json!({"kind": "done", "stages": reports})),
            Err(e) => obs.send(serde_json::json!({"kind": "error", "line": format!("error: {}", chain(&e)),
                                                   "cancelled": e.is_cancelled()})),
        }
    });
    Ok((StatusCode::ACCEPTED, Json(serde_json::json!({"started": true}))).into_response())
}

/// `POST /api/cancel`: asks the run under way to stop (it stops at the next tile or stage).
async fn cancel(State(s): State<Arc<AppState>>) -> Json<serde_json::Value> {
    let flag = s.running.lock().ok().and_then(|r| r.clone());
    if let Some(f) = &flag {
        f.store(true, Ordering::SeqCst);
    }
    Json(serde_json::json!({"cancelled": flag.is_some()}))
}

/// `GET /api/events`: the runs' events as server-sent events.
async fn events(
    State(s): State<Arc<AppState>>,
) -> Sse<impl tokio_stream::Stream<Item = Result<Event, Infallible>>> {
    let rx = tokio_stream::wrappers::BroadcastStream::new(s.events.subscribe());
    let stream = rx.filter_map(|m| m.ok()).map(|text| Ok(Event::default().data(text)));
    Sse::new(stream).keep_alive(KeepAlive::default())
}

/// The content type of a file the page may load.
fn content_type(path: &Path) -> Option<&'static str> {
    let ext = path.extension()?.to_str()?.to_ascii_lowercase();
    Some(match ext.as_str() {
        "png" => "image/png",
        "jpg" | "jpeg" => "image/jpeg",
        "json" => "application/json",
        "txt" | "toml" => "text/plain; charset=utf-8",
        _ => return None,
    })
}

/// `GET /files/PATH`: a picture or text file from inside the project.
async fn file(State(s): State<Arc<AppState>>, UrlPath(path): UrlPath<String>) -> Result<Response, Problem> {
    let Some(full) = inside(&s.root, &path) else {
        return Err(Problem(StatusCode::FORBIDDEN, format!("{path}: not a file inside the project")));
    };
    let Some(kind) = content_type(&full) else {
        return Err(Problem(
            StatusCode::FORBIDDEN,
            format!("{path}: only pictures and text files are served"),
        ));
    };
    let bytes = inlay_io::read_bytes(&full, inlay_core::FileKind::Image)
        .map_err(|e| Problem(StatusCode::NOT_FOUND, e.to_string()))?;
    Ok(([(header::CONTENT_TYPE, kind)], Body::from(bytes)).into_response())
}

/// The built-in box's model, written into the project when a box is first added.
const BOX_MODEL: &str = "objects/studio_box.obj";

/// A scene object's place on the table as the page shows it: its ground position and, through
/// the lens, its footprint's outline and its vertical axis in pixels.
#[derive(Serialize)]
struct ObjectView {
    index: usize,
    kind: String,
    proxy: bool,
    position_m: [f64; 3],
    rotate_z_deg: f64,
    scale: f64,
    /// What the page's size field edits: a sphere's radius, a mesh's scale (m).
    size: f64,
    footprint_px: Vec<[f64; 2]>,
    axis_px: Vec<[f64; 2]>,
}

/// Where an object of the project stands.
struct Placement {
    /// The centre of its footprint on the table (x, y) and the height of its base.
    at: [f64; 3],
    /// Turn about +Z, degrees.
    yaw: f64,
    scale: f64,
    /// Its footprint's radius, metres.
    radius: f64,
    /// From the mesh's `translate` to `at` (its model's footprint centre, turned and scaled).
    offset: [f64; 2],
}

/// Where an object of the project stands; `None` for objects the studio does not place (a
/// mesh with a `to_world` matrix). A mesh's footprint is its model's (the built-in box's is a
/// unit square); one that cannot be read is drawn as the built-in box's.
fn placement(root: &Path, o: &toml::Value) -> Option<Placement> {
    let num = |v: &toml::Value| v.as_float().or_else(|| v.as_integer().map(|i| i as f64));
    let arr3 = |v: &toml::Value| -> Option<[f64; 3]> {
        let a = v.as_array()?;
        Some([num(a.first()?)?, num(a.get(1)?)?, num(a.get(2)?)?])
    };
    match o.get("type")?.as_str()? {
        "sphere" => {
            let c = arr3(o.get("center")?)?;
            let r = num(o.get("radius")?)?;
            Some(Placement { at: [c[0], c[1], c[2] - r], yaw: 0.0, scale: 1.0, radius: r, offset: [0.0; 2] })
        }
        "mesh" => {
            let t = o.get("transform");
            let tr = t.and_then(|t| t.get("translate")).and_then(arr3).unwrap_or([0.0; 3]);
            let yaw = t.and_then(|t| t.get("rotate_deg")).and_then(arr3).map_or(0.0, |r| r[2]);
            let scale = t.and_then(|t| t.get("scale")).and_then(num).unwrap_or(1.0);
            if o.get("to_world").is_some() {
                return None;
            }
            let f = o.get("path").and_then(|p| p.as_str()).and_then(|p| crate::meshes::footprint(root, p));
            let f = f.unwrap_or(crate::meshes::Footprint { centre: [0.0; 2], radius: 0.5 });
            let (s, c) = yaw.to_radians().sin_cos();
            let (x, y) = (scale * f.centre[0], scale * f.centre[1]);
            let offset = [c * x - s * y, s * x + c * y];
            Some(Placement {
                at: [tr[0] + offset[0], tr[1] + offset[1], tr[2]],
                yaw,
                scale,
                radius: scale * f.radius,
                offset,
            })
        }
        _ => None,
    }
}

fn object_views(root: &Path, p: &Project, cam: Option<&inlay_core::PinholeCamera>) -> Vec<ObjectView> {
    p.scene
        .objects
        .iter()
        .enumerate()
        .filter_map(|(index, o)| {
            let Placement { at, yaw, scale, radius: r, .. } = placement(root, o)?;
            let project = |q: glam::DVec3| cam.and_then(|c| c.project(q)).map(|v| [v.x, v.y]);
            let footprint_px = (0..=48)
                .filter_map(|k| {
                    let a = k as f64 / 48.0 * std::f64::consts::TAU;
                    project(glam::DVec3::new(at[0] + r * a.cos(), at[1] + r * a.sin(), at[2]))
                })
                .collect();
            let axis_px = [0.0, 2.0 * r]
                .iter()
                .filter_map(|h| project(glam::DVec3::new(at[0], at[1], at[2] + h)))
                .collect();
            Some(ObjectView {
                index,
                kind: o.get("type").and_then(|t| t.as_str()).unwrap_or("").to_string(),
                proxy: o.get("proxy").and_then(|v| v.as_bool()).unwrap_or(false),
                position_m: at,
                rotate_z_deg: yaw,
                scale,
                size: if o.get("type").and_then(|t| t.as_str()) == Some("sphere") { r } else { scale },
                footprint_px,
                axis_px,
            })
        })
        .collect()
}

/// `GET /api/objects`: the scene's objects the studio can place, drawn through the lens.
async fn list_objects(State(s): State<Arc<AppState>>) -> Result<Json<serde_json::Value>, Problem> {
    let p = load(&s.root)?;
    let cam = camera(&s.root, &p);
    Ok(Json(
        serde_json::json!({"objects": object_views(&s.root, &p, cam.as_ref()), "calibrated": cam.is_some()}),
    ))
}

/// `POST /api/objects` body: a built-in object (`sphere`, `box`) or a mesh of the project
/// (`mesh` with its `path`) to add at the world origin.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct AddBody {
    kind: String,
    #[serde(default)]
    path: Option<String>,
}

fn save_objects(root: &Path, mut p: Project, objects: Vec<toml::Value>) -> Result<(), Problem> {
    p.scene.objects = objects;
    p.validate().map_err(|e| bad(e.to_string()))?;
    p.save(root).map_err(|e| Problem(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))
}

/// `POST /api/objects`: adds a built-in sphere or box (10 cm, grey diffuse), or a mesh file
/// from inside the project, on the table.
async fn add_object(
    State(s): State<Arc<AppState>>,
    body: Result<Json<AddBody>, axum::extract::rejection::JsonRejection>,
) -> Result<Json<serde_json::Value>, Problem> {
    let Json(body) = body.map_err(|e| Problem(e.status(), e.body_text()))?;
    let p = load(&s.root)?;
    let grey = serde_json::json!({"type": "diffuse", "albedo": [0.6, 0.6, 0.6]});
    if body.path.is_some() && body.kind != "mesh" {
        return Err(bad(format!("a path is for kind \"mesh\", not {:?}", body.kind)));
    }
    let object = match body.kind.as_str() {
        "mesh" => {
            let rel = body.path.as_deref().ok_or_else(|| bad("a mesh needs its path inside the project"))?;
            crate::meshes::object(&s.root, rel)?
        }
        "sphere" => {
            serde_json::json!({"type": "sphere", "center": [0.0, 0.0, 0.05], "radius": 0.05, "material": grey})
        }
        "box" => {
            let model = s.root.join(BOX_MODEL);
            if !model.exists() {
                if let Some(d) = model.parent() {
                    std::fs::create_dir_all(d)
                        .map_err(|e| Problem(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?;
                }
                let obj = inlay_core::pattern::box_obj([0.5, 0.5, 0.5]);
                inlay_pipeline::write_text(&model, &obj)
                    .map_err(|e| Problem(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?;
            }
            serde_json::json!({"type": "mesh", "path": BOX_MODEL, "face_normals": true,
                               "transform": {"translate": [0.0, 0.0, 0.0], "rotate_deg": [0.0, 0.0, 0.0], "scale": 0.1},
                               "material": grey})
        }
        other => return Err(bad(format!("unknown built-in object {other:?} (valid: sphere, box, mesh)"))),
    };
    let value = toml::Value::try_from(object).map_err(|e| bad(e.to_string()))?;
    let mut objects = p.scene.objects.clone();
    objects.push(value);
    let index = objects.len() - 1;
    save_objects(&s.root, p, objects)?;
    Ok(Json(serde_json::json!({"index": index})))
}

/// `PUT /api/objects/N` body: what to change; each field optional.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct EditBody {
    /// Put the object where the ray through this plate pixel meets the table.
    #[serde(default)]
    pixel: Option<[f64; 2]>,
    /// Turn about +Z, degrees (meshes).
    #[serde(default)]
    rotate_z_deg: Option<f64>,
    /// Uniform scale (meshes) or radius (spheres), metres.
    #[serde(default)]
    size: Option<f64>,
    /// A stand-in of a real object.
    #[serde(default)]
    proxy: Option<bool>,
    /// Its material (the scene schema's).
    #[serde(default)]
    material: Option<inlay_scene::MaterialSpec>,
}

/// `PUT /api/objects/N`: moves, turns, sizes an object, marks it a proxy, sets its material.
async fn edit_object(
    State(s): State<Arc<AppState>>,
    UrlPath(index): UrlPath<usize>,
    body: Result<Json<EditBody>, axum::extract::rejection::JsonRejection>,
) -> Result<Json<serde_json::Value>, Problem> {
    let Json(e) = body.map_err(|e| Problem(e.status(), e.body_text()))?;
    let p = load(&s.root)?;
    let mut objects = p.scene.objects.clone();
    let n = objects.len();
    let Some(o) = objects.get_mut(index) else {
        return Err(Problem(StatusCode::NOT_FOUND, format!("object {index}: the scene has {n}")));
    };
    let Some(Placement { at, offset, .. }) = placement(&s.root, o) else {
        return Err(bad(format!("object {index} is not a sphere or a mesh with a transform")));
    };
    let is_sphere = o.get("type").and_then(|t| t.as_str()) == Some("sphere");
    let mut position = at;
    if let Some(px) = e.pixel {
        let cam = camera(&s.root, &p).ok_or_else(|| bad("no camera yet: run the calibrate stage"))?;
        let q =
            inlay_scene::local::ground_point_from_pixel(&cam, px, 0.0, 0).map_err(|e| bad(e.to_string()))?;
        position = [q.x, q.y, at[2]];
    }
    let to_toml = |v: serde_json::Value| toml::Value::try_from(v).map_err(|e| bad(e.to_string()));
    let table = o.as_table_mut().ok_or_else(|| bad("not a table"))?;
    if is_sphere {
        let r = match e.size {
            Some(r) if r.is_finite() && r > 0.0 => r,
            Some(r) => return Err(bad(format!("size {r}: a sphere's radius must be positive"))),
            None => table.get("radius").and_then(|v| v.as_float()).unwrap_or(0.05),
        };
        table.insert("radius".into(), to_toml(r.into())?);
        table.insert(
            "center".into(),
            to_toml(serde_json::json!([position[0], position[1], position[2] + r]))?,
        );
    } else {
        let mut t = table.get("transform").cloned().unwrap_or(toml::Value::Table(Default::default()));
        let tt = t.as_table_mut().ok_or_else(|| bad("transform is not a table"))?;
        let translate = [position[0] - offset[0], position[1] - offset[1], position[2]];
        tt.insert("translate".into(), to_toml(serde_json::json!(translate))?);
        if let Some(yaw) = e.rotate_z_deg {
            if !yaw.is_finite() {
                return Err(bad("rotate_z_deg must be finite"));
            }
            let mut r = tt.get("rotate_deg").cloned().unwrap_or(to_toml(serde_json::json!([0.0, 0.0, 0.0]))?);
            if let Some(a) = r.as_array_mut() {
                if a.len() == 3 {
                    a[2] = to_toml(yaw.into())?;
                }
            }
            tt.insert("rotate_deg".into(), r);
        }
        if let Some(k) = e.size {
            if !(k.is_finite() && k > 0.0) {
                return Err(bad(format!("size {k}: a scale must be positive")));
            }
            tt.insert("scale".into(), to_toml(k.into())?);
        }
        table.insert("transform".into(), t);
    }
    if let Some(proxy) = e.proxy {
        table.insert("proxy".into(), toml::Value::Boolean(proxy));
    }
    if let Some(m) = &e.material {
        let mut v = serde_json::to_value(m).map_err(|e| bad(e.to_string()))?;
        // TOML has no null: absent optional fields are left out.
        if let Some(map) = v.as_object_mut() {
            map.retain(|_, x| !x.is_null());
        }
        table.insert("material".into(), to_toml(v)?);
    }
    save_objects(&s.root, p, objects)?;
    Ok(Json(serde_json::json!({"index": index, "position_m": position})))
}

/// Where the page saves a matched camera inside the project (as `inlay camera-match PLATE
/// --out camera_match.json` would).
pub(crate) const CAMERA_MATCH_FILE: &str = "camera_match.json";

/// `POST /api/camera-match` body: the rectangle's corners clicked on the plate and its size,
/// or two pairs of floor lines with an origin and a scale segment (`inlay camera-match
/// --lines`' file).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MatchBody {
    /// Corners in order round the rectangle, plate pixels.
    #[serde(default)]
    corners: Option<[[f64; 2]; 4]>,
    /// Sides (m): corner 1 → 2, then 2 → 3.
    #[serde(default)]
    size_m: Option<[f64; 2]>,
    /// The lines, as the `--lines` file holds them.
    #[serde(default)]
    lines: Option<inlay_calibrate::camera_match::Lines>,
    /// Write `camera_match.json` (and its picture) into the project.
    #[serde(default)]
    save: bool,
}

/// `POST /api/camera-match`: the plate's camera from a rectangle of known size on the floor,
/// or from two pairs of floor lines (the camera-match stage, focal length from the EXIF or
/// solved), with the floor grid and the horizon through that camera for the page to draw.
async fn camera_match(
    State(s): State<Arc<AppState>>,
    body: Result<Json<MatchBody>, axum::extract::rejection::JsonRejection>,
) -> Result<Json<serde_json::Value>, Problem> {
    use inlay_pipeline::camera_match as cm;
    let Json(b) = body.map_err(|e| Problem(e.status(), e.body_text()))?;
    let p = load(&s.root)?;
    let target = match (b.corners, b.size_m, b.lines) {
        (Some(corners_px), Some(size_m), None) => {
            cm::Target::Rectangle(inlay_calibrate::camera_match::Rectangle { corners_px, size_m })
        }
        (None, None, Some(lines)) => cm::Target::Lines(lines),
        _ => return Err(bad("give `corners` and `size_m` (a rectangle), or `lines`")),
    };
    let settings = cm::CameraMatchSettings::new(s.root.join(&p.plate), target, cm::FocalSetting::Auto, None)
        .map_err(|e| bad(chain(&e)))?;
    let matched = cm::run(&settings, &inlay_pipeline::Quiet::default()).map_err(|e| bad(chain(&e)))?;
    let cam = &matched.file.camera;
    if b.save {
        let out = s.root.join(CAMERA_MATCH_FILE);
        cm::save(&matched, &out).map_err(|e| Problem(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?;
        cm::write_picture(&matched, &cm::picture_path(&out))
            .map_err(|e| Problem(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?;
    }
    let floor = crate::geometry::floor_grid(cam, matched.grid_m, 6);
    let horizon = crate::geometry::horizon(cam);
    Ok(Json(serde_json::json!({
        "camera": cam, "rms_px": matched.file.rms_px, "report": matched.file.camera_match,
        "grid_px": floor, "grid_m": matched.grid_m, "horizon_px": horizon,
        "saved": b.save.then_some(CAMERA_MATCH_FILE),
    })))
}

/// Width of the preview insertion, pixels.
pub const PREVIEW_WIDTH: u32 = 320;
/// Samples per pixel of the preview's passes: each refinement adds the next pass's samples to
/// those before (a progressive insertion, 2 spp first, 32 in all).
pub const PREVIEW_PASSES: [u32; 9] = [2, 2, 4, 4, 4, 4, 4, 4, 4];

/// An observer that only carries a cancel flag (the preview reports through its own events).
struct Silent(Arc<AtomicBool>);

impl inlay_pipeline::Observer for Silent {
    fn progress(&self, _what: &str, _done: usize, _total: usize) {}
    fn note(&self, _line: &str) {}
    fn cancel_flag(&self) -> &AtomicBool {
        &self.0
    }
}

/// `POST /api/preview`: a progressive differential insertion at [`PREVIEW_WIDTH`] pixels (the
/// plate's width when it is narrower) in the passes of [`PREVIEW_PASSES`], every refinement
/// sent to the page (`preview` events) as it is written;
/// a new preview cancels the one under way. The stages up to the scene run first (skipped
/// when current), so the preview shows the project's files as they are now.
async fn preview(State(s): State<Arc<AppState>>) -> Result<Response, Problem> {
    let cancel = Arc::new(AtomicBool::new(false));
    {
        let mut slot =
            s.preview.lock().map_err(|_| Problem(StatusCode::INTERNAL_SERVER_ERROR, "state".into()))?;
        if let Some(previous) = slot.replace(cancel.clone()) {
            previous.store(true, Ordering::SeqCst);
        }
    }
    let state = s.clone();
    std::thread::spawn(move || {
        let t0 = std::time::Instant::now();
        let send = |v: serde_json::Value| {
            let _ = state.events.send(v.to_string());
        };
        if let Err(e) = preview_levels(&state, &cancel, t0, &send) {
            if !cancel.load(Ordering::SeqCst) {
                send(serde_json::json!({"kind": "preview-error", "line": format!("error: {}", chain(&e))}));
            }
        }
    });
    Ok((StatusCode::ACCEPTED, Json(serde_json::json!({"started": true}))).into_response())
}

fn preview_levels(
    s: &AppState,
    cancel: &Arc<AtomicBool>,
    t0: std::time::Instant,
    send: &dyn Fn(serde_json::Value),
) -> inlay_pipeline::Result<()> {
    use inlay_pipeline::insert;
    let obs = Silent(cancel.clone());
    let p = Project::load(&s.root)?;
    let until = inlay_pipeline::project::RunSettings {
        until: Some(inlay_pipeline::Stage::Scene),
        ..Default::default()
    };
    inlay_pipeline::project::run_project_value(&s.root, &p, &until, &obs)?;
    let out = s.root.join(&p.out);
    let dir = out.join("preview");
    let exposure = p.insert_exposure(&s.root)?;
    let mut is = insert::InsertSettings::new(out.join("scene.json"), dir.join("final_0.png"));
    is.overrides.render.seed = Some(p.scene.seed);
    is.exposure = exposure;
    // Smaller than the plate, never larger.
    let wide = camera(&s.root, &p).is_some_and(|c| c.width > PREVIEW_WIDTH);
    is.resize = if wide { insert::Resize::new(Some(PREVIEW_WIDTH), None, None)? } else { None };
    // A preview is cheap to redo and is replaced by the next edit's.
    is.checkpoint = inlay_pipeline::checkpoint::Checkpointing::Off;
    let rel = |f: &Path| f.strip_prefix(&s.root).unwrap_or(f).to_string_lossy().replace('\\', "/");
    let final_of = |k: usize| dir.join(format!("final_{k}.png"));
    let passes_of = |k: usize| Some(dir.join(format!("passes_{k}")));
    insert::progressive(&is, &PREVIEW_PASSES, &final_of, &passes_of, &obs, &mut |r| {
        send(serde_json::json!({
            "kind": "preview", "level": r.level, "levels": PREVIEW_PASSES.len(), "spp": r.spp,
            "final": rel(&final_of(r.level)), "passes": rel(&dir.join(format!("passes_{}", r.level))),
            "seconds": t0.elapsed().as_secs_f64(),
        }));
    })?;
    Ok(())
}
