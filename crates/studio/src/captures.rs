//! The project's raw captures as the page lists them: the chessboard views (each with the
//! corners the calibrate stage's detector finds in it and, once the stage has run, the world
//! axes through that view's pose), the mirror-ball brackets with their exposure times, the
//! ball photos, the real objects' photos. Everything is read or computed by the pipeline
//! library; this module only shapes it for the page.

use std::path::Path;
use std::sync::Arc;

use axum::extract::{Path as UrlPath, State};
use axum::http::StatusCode;
use axum::Json;
use glam::DVec3;
use inlay_pipeline::project::{record_file, Project};
use serde::Serialize;

use crate::api::{bad, chain, load, Problem};
use crate::AppState;

/// Length of the drawn world axes, in board squares.
const AXIS_SQUARES: f64 = 3.0;

/// A file of the project as the page names it, with its size when it is a readable picture.
#[derive(Serialize)]
struct Picture {
    path: String,
    size: Option<[usize; 2]>,
}

fn picture(root: &Path, rel: &str) -> Picture {
    let size = inlay_io::read_rgb8(&root.join(rel)).ok().map(|i| [i.width, i.height]);
    Picture { path: rel.to_string(), size }
}

/// Whether a stage's record is there.
fn done(root: &Path, p: &Project, record: &str) -> bool {
    record_file(&root.join(&p.out), record).is_file()
}

/// The calibration the calibrate stage wrote, with its per-view report (a camera file of
/// another origin has none).
fn calibration(root: &Path, p: &Project) -> Option<inlay_calibrate::Calibration> {
    let text = inlay_io::read_text(&root.join(&p.out).join("camera.json")).ok()?;
    serde_json::from_str(&text).ok()
}

/// One chessboard view in the list.
#[derive(Serialize)]
struct BoardView {
    index: usize,
    #[serde(flatten)]
    picture: Picture,
    reference: bool,
    /// `to do` (not calibrated yet), `used`, `not used`, `not found`, `missing`.
    status: &'static str,
    rms_px: Option<f64>,
    reason: Option<String>,
}

/// `GET /api/captures`: every capture the project names, with its status.
pub(crate) async fn list(State(s): State<Arc<AppState>>) -> Result<Json<serde_json::Value>, Problem> {
    let p = load(&s.root)?;
    let root = &s.root;
    let cal = if done(root, &p, "calibrate") { calibration(root, &p) } else { None };
    let views: Vec<BoardView> = p
        .calibrate
        .images
        .iter()
        .enumerate()
        .map(|(index, rel)| {
            let picture = picture(root, rel);
            let report = cal.as_ref().and_then(|c| c.views.get(index));
            let status = match report {
                _ if picture.size.is_none() => "missing",
                None => "to do",
                Some(v) if v.used => "used",
                Some(v) if v.found => "not used",
                Some(_) => "not found",
            };
            BoardView {
                index,
                picture,
                reference: *rel == p.calibrate.reference,
                status,
                rms_px: report.and_then(|v| v.rms_px),
                reason: report.and_then(|v| v.reason.clone()),
            }
        })
        .collect();
    let brackets: Vec<serde_json::Value> = p
        .ball
        .iter()
        .enumerate()
        .map(|(i, b)| {
            let images: Vec<std::path::PathBuf> = b.images.iter().map(|x| root.join(x)).collect();
            let hs = inlay_pipeline::hdr::HdrSettings::new(
                images,
                inlay_pipeline::hdr::Times::File(root.join(&b.times)),
            );
            let (times, why) = match inlay_pipeline::hdr::exposure_times(&hs) {
                Ok(t) => (t.into_iter().map(Some).collect(), None),
                Err(e) => (vec![None; b.images.len()], Some(format!("error: {}", chain(&e)))),
            };
            let record = format!("hdr_{i}");
            let radiance = format!("{}/ball_{i}.png", p.out);
            serde_json::json!({
                "index": i,
                "stage": record,
                "done": done(root, &p, &record),
                "times_file": b.times,
                "error": why,
                "images": b.images.iter().zip(times).map(|(x, t)| serde_json::json!({
                    "path": x, "time_s": t, "size": picture(root, x).size,
                })).collect::<Vec<_>>(),
                "radiance": root.join(&radiance).is_file().then_some(radiance),
            })
        })
        .collect();
    let real: Vec<serde_json::Value> = p
        .real
        .iter()
        .map(|r| {
            let (kind, photos) =
                if r.model.is_some() { ("stereo pair", &r.stereo) } else { ("views", &r.views) };
            serde_json::json!({
                "name": r.name, "kind": kind, "model": r.model,
                "photos": photos.iter().map(|x| picture(root, x)).collect::<Vec<_>>(),
                "masks": r.masks,
            })
        })
        .collect();
    Ok(Json(serde_json::json!({
        "plate": picture(root, &p.plate),
        "calibration": {
            "board": p.calibrate.board, "square_m": p.calibrate.square,
            "calibrated": cal.is_some(), "rms_px": cal.as_ref().map(|c| c.rms_px),
            "views": views,
        },
        "brackets": brackets,
        "real": real,
    })))
}

/// What a detection depends on: the photo (path, modification time, length) and the board.
type DetectKey = (std::path::PathBuf, Option<std::time::SystemTime>, u64, String);

/// Detections already made (their outcome as the page shows it), kept for the last
/// [`DETECTIONS_KEPT`] photos asked for.
type Detections = Vec<(DetectKey, Result<inlay_calibrate::BoardCorners, String>)>;

/// Photos whose detection is kept.
const DETECTIONS_KEPT: usize = 64;

/// [`inlay_pipeline::calibrate::detect_view`], remembered per version of the photo and board.
fn detect_cached(
    photo: &Path,
    board: inlay_calibrate::Chessboard,
) -> Result<inlay_calibrate::BoardCorners, String> {
    static KEPT: std::sync::Mutex<Detections> = std::sync::Mutex::new(Vec::new());
    let meta = std::fs::metadata(photo).ok();
    let key: DetectKey = (
        photo.to_path_buf(),
        meta.as_ref().and_then(|m| m.modified().ok()),
        meta.as_ref().map_or(0, |m| m.len()),
        format!("{board:?}"),
    );
    if let Some((_, r)) = KEPT.lock().ok().and_then(|k| k.iter().find(|(k, _)| *k == key).cloned()) {
        return r;
    }
    let r = inlay_pipeline::calibrate::detect_view(photo, board).map_err(|e| format!("error: {}", chain(&e)));
    if let Ok(mut kept) = KEPT.lock() {
        if kept.len() >= DETECTIONS_KEPT {
            drop(kept.remove(0));
        }
        kept.push((key, r.clone()));
    }
    r
}

/// A line in plate pixels from `a` to `b`.
type Segment = [[f64; 2]; 2];

/// `GET /api/captures/board/N`: chessboard view N with the corners the calibrate stage's
/// detector finds in it and, once the stage has run, the world axes (X, Y, Z, each
/// [`AXIS_SQUARES`] squares long) through the view's pose and the calibrated lens.
pub(crate) async fn board_view(
    State(s): State<Arc<AppState>>,
    UrlPath(index): UrlPath<usize>,
) -> Result<Json<serde_json::Value>, Problem> {
    let p = load(&s.root)?;
    let n = p.calibrate.images.len();
    let Some(rel) = p.calibrate.images.get(index) else {
        return Err(Problem(StatusCode::NOT_FOUND, format!("view {index}: the project has {n}")));
    };
    let board =
        inlay_pipeline::calibrate::parse_board(&p.calibrate.board, p.calibrate.square, "calibrate.board")
            .map_err(|e| bad(chain(&e)))?;
    let photo = s.root.join(rel);
    let root = s.root.clone();
    // Detection takes a moment on a large photo: off the server's threads, once per version
    // of the photo and board.
    let found = tokio::task::spawn_blocking(move || detect_cached(&photo, board))
        .await
        .map_err(|e| Problem(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?;
    let (corners, ids, partial, why) = match found {
        Ok(b) => (b.pixels.iter().map(|q| [q.x, q.y]).collect::<Vec<_>>(), b.ids, b.partial, None),
        Err(line) => (Vec::new(), Vec::new(), false, Some(line)),
    };
    let cal = if done(&root, &p, "calibrate") { calibration(&root, &p) } else { None };
    let mut axes: Option<[Segment; 3]> = None;
    let mut axes_why = Some("run the calibrate stage to draw the world axes");
    if let Some(c) = &cal {
        match c.views.get(index).and_then(|v| v.r.zip(v.t)) {
            Some((r, t)) => {
                let cam = inlay_core::PinholeCamera { r, t, ..c.camera.clone() };
                let len = AXIS_SQUARES * p.calibrate.square;
                let ends = [DVec3::X, DVec3::Y, DVec3::Z].map(|d| cam.project(d * len));
                if let (Some(o), [Some(x), Some(y), Some(z)]) = (cam.project(DVec3::ZERO), ends) {
                    let seg = |e: glam::DVec2| [[o.x, o.y], [e.x, e.y]];
                    axes = Some([seg(x), seg(y), seg(z)]);
                    axes_why = None;
                } else {
                    axes_why = Some("the axes are behind the camera of this view");
                }
            }
            None => axes_why = Some("the calibration did not use this view: no pose"),
        }
    }
    let report = cal.as_ref().and_then(|c| c.views.get(index));
    Ok(Json(serde_json::json!({
        "index": index,
        "picture": picture(&root, rel),
        "board": p.calibrate.board,
        "corners_px": corners,
        "ids": ids,
        "partial": partial,
        "detect_error": why,
        "axes_px": axes,
        "axes_why": axes_why,
        "rms_px": report.and_then(|v| v.rms_px),
        "used": report.map(|v| v.used),
    })))
}
