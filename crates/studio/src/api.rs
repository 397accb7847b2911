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
        .route("/style.css", get(assets::style))
        .route("/api/state", get(project_state))
        .route("/api/polygon", put(save_polygon))
        .route("/api/grid", get(grid))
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
struct Problem(StatusCode, String);

impl IntoResponse for Problem {
    fn into_response(self) -> Response {
        (self.0, Json(serde_json::json!({"error": self.1}))).into_response()
    }
}

fn bad(msg: impl Into<String>) -> Problem {
    Problem(StatusCode::BAD_REQUEST, msg.into())
}

fn load(root: &Path) -> Result<Project, Problem> {
    Project::load(root).map_err(|e| Problem(StatusCode::UNPROCESSABLE_ENTITY, e.to_string()))
}

/// The calibrated camera (`out/camera.json`), when the calibrate stage has run.
fn camera(root: &Path, p: &Project) -> Option<inlay_core::PinholeCamera> {
    inlay_io::read_camera(&root.join(&p.out).join("camera.json")).ok()
}

/// One stage's record in `out/`.
#[derive(Serialize)]
struct StageState {
    stage: String,
    status: &'static str,
    seconds: Option<f64>,
}

/// The stages of the project in order, each done (its record is there) or not.
fn stages(root: &Path, p: &Project) -> Vec<StageState> {
    let out = root.join(&p.out);
    let mut names: Vec<String> = Vec::new();
    for stage in inlay_pipeline::Stage::ORDER {
        use inlay_pipeline::Stage as S;
        match stage {
            S::Hdr => names.extend((0..p.ball.len()).map(|i| format!("hdr_{i}"))),
            S::Stereo => names
                .extend(p.real.iter().filter(|r| r.model.is_some()).map(|r| format!("stereo_{}", r.name))),
            S::Register => names
                .extend(p.real.iter().filter(|r| r.model.is_some()).map(|r| format!("register_{}", r.name))),
            S::Hull => {
                names.extend(p.real.iter().filter(|r| r.model.is_none()).map(|r| format!("hull_{}", r.name)))
            }
            other => names.push(other.name().to_string()),
        }
    }
    names
        .into_iter()
        .map(|stage| {
            let record = std::fs::read_to_string(out.join(format!("{stage}.stage.json")))
                .ok()
                .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
            let seconds = record.as_ref().and_then(|r| r["seconds"].as_f64());
            StageState { stage, status: if record.is_some() { "done" } else { "to do" }, seconds }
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

/// `POST /api/run`: runs the project's stages (those whose inputs changed) on a thread of its
/// own; 409 while a run is under way.
async fn run(State(s): State<Arc<AppState>>) -> Result<Response, Problem> {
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
        obs.send(serde_json::json!({"kind": "started"}));
        let settings = inlay_pipeline::project::RunSettings::default();
        let result = inlay_pipeline::project::run_project(&state.root, &settings, &obs);
        if let Ok(mut r) = state.running.lock() {
            *r = None;
        }
        match result {
            Ok(reports) => obs.send(serde_json::json!({"kind": "done", "stages": reports})),
            Err(e) => obs.send(serde_json::json!({"kind": "error", "line": format!("error: {e}"),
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
