//! The light panel's routes: the first mirror-ball photo with the ball's circle (as the probe
//! stage takes it: given in `probe.circle`, or found), a corrected circle saved back into
//! `probe.circle`, the unwrapped probe (the probe stage's picture of `env.exr`) with the bright
//! sources the pipeline extracts from it, and the probe's turn about +Z (`probe.rotate`).

use std::path::Path;
use std::sync::Arc;

use axum::extract::State;
use axum::http::StatusCode;
use axum::Json;
use inlay_pipeline::probe::{Circle, MAX_ANGLE_DEG};
use inlay_pipeline::project::Project;
use serde::Deserialize;

use crate::api::{bad, chain, load, Problem};
use crate::AppState;

/// The picture of the first ball view the page draws the circle on, and the photo the probe
/// stage finds the ball in: the hdr stage's radiance map and its picture once it has run,
/// else the bracket's middle exposure (same pixels).
fn ball_photo(root: &Path, p: &Project) -> (String, Option<std::path::PathBuf>) {
    let exr = root.join(&p.out).join("ball_0.exr");
    let png = format!("{}/ball_0.png", p.out);
    if exr.is_file() && root.join(&png).is_file() {
        return (png, Some(exr));
    }
    let images = &p.ball[0].images;
    let middle = images[images.len() / 2].clone();
    let full = root.join(&middle);
    (middle, Some(full))
}

/// `GET /api/light`: the ball photo and its circle, the unwrapped probe and its lights, the
/// probe's rotation.
pub(crate) async fn light(State(s): State<Arc<AppState>>) -> Result<Json<serde_json::Value>, Problem> {
    let p = load(&s.root)?;
    let root = s.root.clone();
    let out = root.join(&p.out);
    let (photo, source) = ball_photo(&root, &p);
    let size = inlay_io::read_rgb8(&root.join(&photo)).ok().map(|i| [i.width, i.height]);
    let setting = p.probe.circle.clone();
    let circle = Circle::parse(&setting).map_err(|e| bad(chain(&e)))?;
    let env_picture = format!("{}/env.png", p.out);
    let env_exr = out.join("env.exr");
    let probe_done = inlay_pipeline::project::record_file(&out, "probe").is_file();
    // The detection and the light extraction read whole pictures: off the server's threads.
    let (found, lights) = tokio::task::spawn_blocking(move || {
        let found = source.map(|photo| inlay_pipeline::probe::find_circle(&circle, &photo));
        let lights = (probe_done && env_exr.is_file()).then(|| {
            let env = inlay_io::read_rgb(&env_exr)?;
            let lights = inlay_pipeline::probe::lights_of(&env)?;
            Ok::<_, inlay_pipeline::Error>((env.width, env.height, lights))
        });
        (found, lights)
    })
    .await
    .map_err(|e| Problem(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?;
    let (circle_json, circle_error) = match found {
        Some(Ok(r)) => (
            Some(serde_json::json!({"cx": r.circle.cx, "cy": r.circle.cy, "r": r.circle.radius,
                                    "found": r.found, "confidence": r.stats.confidence})),
            None,
        ),
        Some(Err(e)) => (None, Some(format!("error: {}", chain(&e)))),
        None => (None, None),
    };
    let (env, lights_json, lights_error) = match lights {
        Some(Ok((w, h, lights))) => {
            let list: Vec<serde_json::Value> = lights
                .iter()
                .map(|l| {
                    let d = glam::DVec3::from_array(l.direction);
                    let st = inlay_core::latlong::st_from_direction_f64(d);
                    let elevation = d.z.clamp(-1.0, 1.0).asin().to_degrees();
                    let azimuth = d.y.atan2(d.x).to_degrees();
                    // The disc of the same solid angle, as an angular radius.
                    let radius_deg =
                        (1.0 - l.solid_angle_sr / std::f64::consts::TAU).clamp(-1.0, 1.0).acos().to_degrees();
                    serde_json::json!({
                        "direction": l.direction, "solid_angle_sr": l.solid_angle_sr, "radiance": l.radiance,
                        "pixels": l.pixels, "illuminance": l.illuminance(),
                        "azimuth_deg": azimuth, "elevation_deg": elevation, "radius_deg": radius_deg,
                        "px": [st.x * w as f64 - 0.5, st.y * h as f64 - 0.5],
                    })
                })
                .collect();
            (Some(serde_json::json!({"path": env_picture, "size": [w, h]})), list, None)
        }
        Some(Err(e)) => (None, Vec::new(), Some(format!("error: {}", chain(&e)))),
        None => (None, Vec::new(), None),
    };
    Ok(Json(serde_json::json!({
        "photo": {"path": photo, "size": size},
        "circle_setting": setting,
        "circle": circle_json,
        "circle_error": circle_error,
        "circle_picture": format!("{}/{}", p.out, inlay_pipeline::probe::CIRCLE_PNG),
        "env": env,
        "env_why": (!probe_done).then_some("run the probe stage to unwrap the ball"),
        "lights": lights_json,
        "lights_error": lights_error,
        "rotate_deg": p.probe.rotate,
    })))
}

/// `PUT /api/light/circle` body: the ball's circle in the photo's pixels.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct CircleBody {
    cx: f64,
    cy: f64,
    r: f64,
}

/// A pixel coordinate as saved: to a hundredth of a pixel, without trailing zeros.
fn short(v: f64) -> String {
    let t = format!("{:.2}", (v * 100.0).round() / 100.0);
    let t = t.trim_end_matches('0').trim_end_matches('.');
    if t == "-0" {
        "0".into()
    } else {
        t.to_string()
    }
}

/// `PUT /api/light/circle`: saves the corrected circle as `probe.circle` (`CX,CY,R`), which
/// the probe stage takes as given from the next run on.
pub(crate) async fn save_circle(
    State(s): State<Arc<AppState>>,
    body: Result<Json<CircleBody>, axum::extract::rejection::JsonRejection>,
) -> Result<Json<serde_json::Value>, Problem> {
    let Json(c) = body.map_err(|e| Problem(e.status(), e.body_text()))?;
    let mut p = load(&s.root)?;
    let (photo, _) = ball_photo(&s.root, &p);
    let img = inlay_io::read_rgb8(&s.root.join(&photo)).map_err(|e| bad(chain(&e)))?;
    let (w, h) = (img.width as f64, img.height as f64);
    if !(c.cx.is_finite() && c.cy.is_finite() && c.r.is_finite()) {
        return Err(bad("the circle's cx, cy and r must be finite numbers"));
    }
    if !(-0.5..=w - 0.5).contains(&c.cx) || !(-0.5..=h - 0.5).contains(&c.cy) {
        return Err(bad(format!("centre ({}, {}) is outside the {w}x{h} photo {photo}", c.cx, c.cy)));
    }
    if !(c.r >= 1.0 && c.r <= w.max(h)) {
        return Err(bad(format!(
            "radius {}: must be in 1..={} pixels (the photo's longer side)",
            c.r,
            w.max(h)
        )));
    }
    let text = format!("{},{},{}", short(c.cx), short(c.cy), short(c.r));
    p.probe.circle = text.clone();
    p.validate().map_err(|e| bad(chain(&e)))?;
    p.save(&s.root).map_err(|e| Problem(StatusCode::INTERNAL_SERVER_ERROR, chain(&e)))?;
    Ok(Json(serde_json::json!({"circle": text})))
}

/// `PUT /api/light/rotation` body: the probe's turn about +Z, degrees.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RotationBody {
    deg: f64,
}

/// `PUT /api/light/rotation`: saves `probe.rotate` (the environment's turn about world +Z,
/// counter-clockwise seen from above); the next run's probe stage unwraps with it.
pub(crate) async fn save_rotation(
    State(s): State<Arc<AppState>>,
    body: Result<Json<RotationBody>, axum::extract::rejection::JsonRejection>,
) -> Result<Json<serde_json::Value>, Problem> {
    let Json(b) = body.map_err(|e| Problem(e.status(), e.body_text()))?;
    if !(b.deg.is_finite() && b.deg.abs() <= MAX_ANGLE_DEG) {
        return Err(bad(format!(
            "rotation {}: must be a finite angle in degrees, within ±{MAX_ANGLE_DEG}",
            b.deg
        )));
    }
    let mut p = load(&s.root)?;
    p.probe.rotate = b.deg;
    p.validate().map_err(|e| bad(chain(&e)))?;
    p.save(&s.root).map_err(|e| Problem(StatusCode::INTERNAL_SERVER_ERROR, chain(&e)))?;
    Ok(Json(serde_json::json!({"rotate_deg": b.deg})))
}
