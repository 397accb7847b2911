//! `--exposure board`: the exposure scale between the probe's
//! light and the photos, measured on the chessboard's white squares in the reference view.
//!
//! The reference view is the photo taken from the plate's viewpoint with the board lying on
//! the table (shot with the plate's exposure), and the calibrated camera's pose is its pose,
//! so the board sits at the world origin (CONVENTIONS.md). The squares' known reflectance
//! turns the probe's light into a predicted radiance: the local scene (ground, proxies, the
//! probe; not the synthetic objects) is rendered from the camera with the ground's albedo set
//! to that reflectance, which includes the proxies' shadows and interreflection, and warped to
//! the lens. [`inlay_composite::estimate_board_exposure`] takes the median over the white
//! squares of measured / predicted. The scale, its count and spread and every square's ratio
//! are recorded beside the output (`FINAL.exposure.json`).

use std::path::{Path, PathBuf};

use crate::{bail, Context, Result};
use inlay_composite::{
    estimate_board_exposure, BoardExposure, BoardExposureOptions, Chessboard, DistortionWarp,
    DEFAULT_SQUARE_INTERIOR,
};
use inlay_core::glam::DVec2;
use inlay_core::{Image, Rgb};
use inlay_render::{RenderOptions, RenderScene, Visibility};
use inlay_scene::LoadedScene;

/// Samples per pixel of the prediction render at most (each square averages hundreds of
/// pixels, so its noise is far below the squares' spread).
pub const BOARD_RENDER_SPP_MAX: u32 = 16;
/// A pixel is the board's when its rendered depth is within this fraction of the ground
/// plane's depth along its ray (anything nearer is a proxy in front).
const GROUND_DEPTH_TOLERANCE: f32 = 2e-3;
/// The prediction's ground reaches at least this many squares beyond the board.
const GROUND_MARGIN_SQUARES: f64 = 3.0;

/// `--exposure board` with its flags checked.
#[derive(Clone, Debug, PartialEq)]
pub struct BoardExposureSpec {
    /// The reference view.
    pub reference: PathBuf,
    /// The board.
    pub layout: Chessboard,
    /// The white squares' reflectance.
    pub reflectance: f32,
}

impl BoardExposureSpec {
    /// Checks what `--exposure board` needs: the reference view, the board, its squares'
    /// reflectance in (0, 1].
    pub fn new(reference: PathBuf, board: inlay_calibrate::Chessboard, reflectance: f32) -> Result<Self> {
        if !(reflectance.is_finite() && reflectance > 0.0 && reflectance <= 1.0) {
            bail!("--reflectance must be in (0, 1], got {reflectance}");
        }
        let layout = Chessboard { cols: board.cols, rows: board.rows, square: board.square };
        Ok(Self { reference, layout, reflectance })
    }
}

/// The record written beside the output.
pub fn record_path(out: &Path) -> PathBuf {
    let stem = out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "final".into());
    out.with_file_name(format!("{stem}.exposure.json"))
}

/// The local scene seen by `scene`'s camera with a ground of albedo `reflectance` (no
/// texture), warped to the lens, and the weight of the pixels that see the ground plane
/// unoccluded. Returns (prediction, weight, render seconds).
pub fn predict_board(
    scene: &LoadedScene,
    layout: &Chessboard,
    reflectance: f32,
    threads: Option<usize>,
    observer: &dyn crate::Observer,
) -> Result<(Image<Rgb>, Image<f32>, f64)> {
    let mut s = scene.clone();
    let Some(g) = s.file.ground.as_mut() else {
        bail!("{}: --exposure board needs the scene's ground (`ground` is null)", scene.source.display())
    };
    if g.z != 0.0 {
        bail!(
            "{}: --exposure board needs the ground at z = 0 (the board's plane), got {}",
            scene.source.display(),
            g.z
        );
    }
    g.albedo = [reflectance; 3];
    g.texture = None;
    let reach = layout.square * (layout.cols.max(layout.rows) as f64 + GROUND_MARGIN_SQUARES);
    g.size = g.size.max(2.0 * reach);
    s.ground_texture = None;
    let rs = RenderScene::build(&s, Visibility::LocalOnly);
    let opts = RenderOptions {
        spp: s.file.render.spp.clamp(1, BOARD_RENDER_SPP_MAX),
        seed: s.file.render.seed,
        threads,
        ..Default::default()
    };
    let (passes, secs) = crate::render::render_observed(&rs, opts, "board prediction", observer)?;
    if !passes.complete {
        return Err(crate::Error::Cancelled("interrupted while rendering the board prediction".into()));
    }
    let cam = &scene.camera;
    let (w, h) = (passes.width, passes.height);
    let centre = cam.center_world();
    let mut weight = Image::new(w, h, 0.0f32);
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            // The ground's camera depth along this pixel's pinhole ray.
            let n = cam.normalized_from_pixel(DVec2::new(x as f64, y as f64));
            let d = cam.world_from_camera_dir(inlay_core::glam::DVec3::new(n.x, n.y, 1.0));
            let t = -centre.z / d.z;
            let want = t as f32;
            if t.is_finite() && t > 0.0 && passes.alpha[i] >= 0.999 {
                let ok = (passes.depth[i] - want).abs() <= GROUND_DEPTH_TOLERANCE * want;
                weight.data[i] = if ok { 1.0 } else { 0.0 };
            }
        }
    }
    let mut predicted = passes.beauty_image();
    if !cam.dist.is_zero() {
        let warp = DistortionWarp::new(cam)?;
        predicted = warp.warp_rgb(&predicted, Rgb::ZERO)?;
        weight = warp.warp_scalar(&weight, 0.0)?;
    }
    Ok((predicted, weight, secs))
}

/// The estimate and its record (JSON).
pub struct BoardEstimate {
    /// The measurement.
    pub exposure: BoardExposure,
    /// The prediction render's time, seconds.
    pub render_s: f64,
    /// The prediction render's samples per pixel.
    pub spp: u32,
}

impl BoardEstimate {
    /// The record: the scale with its count, spread and every square.
    pub fn record(&self, spec: &BoardExposureSpec) -> serde_json::Value {
        let e = &self.exposure;
        serde_json::json!({
            "method": "board",
            "scale": e.scale,
            "white_squares": e.squares,
            "pixels": e.pixels,
            "spread_relative": e.spread,
            "trimmed_mean": e.trimmed_mean,
            "range": e.range,
            "contrast": e.contrast,
            "reference": spec.reference,
            "board": format!("{}x{}", spec.layout.cols, spec.layout.rows),
            "square_m": spec.layout.square,
            "reflectance": spec.reflectance,
            "interior": DEFAULT_SQUARE_INTERIOR,
            "prediction_spp": self.spp,
            "prediction_render_s": self.render_s,
            "rejected": {"outside": e.rejected.outside, "clipped": e.rejected.clipped,
                         "occluded": e.rejected.occluded, "too_small": e.rejected.too_small},
            "squares": e.measures.iter().map(|m| serde_json::json!({
                "square": m.square, "white": m.white, "pixels": m.pixels,
                "measured": m.measured, "predicted": m.predicted, "ratio": m.ratio
            })).collect::<Vec<_>>(),
        })
    }
}

/// Measures the scale on `reference` (linear radiance; pixels at or above `clip` are clipped).
pub fn estimate(
    scene: &LoadedScene,
    spec: &BoardExposureSpec,
    reference: &Image<Rgb>,
    clip: f32,
    threads: Option<usize>,
    observer: &dyn crate::Observer,
) -> Result<BoardEstimate> {
    let cam = &scene.camera;
    if (reference.width, reference.height) != (cam.width as usize, cam.height as usize) {
        bail!(
            "the reference view {} is {}x{} but the camera of {} is {}x{}: it must be the photo the camera was calibrated for",
            spec.reference.display(),
            reference.width,
            reference.height,
            scene.source.display(),
            cam.width,
            cam.height
        );
    }
    let (predicted, weight, render_s) =
        predict_board(scene, &spec.layout, spec.reflectance, threads, observer)?;
    let opts = BoardExposureOptions { clip, ..Default::default() };
    let exposure = estimate_board_exposure(reference, &predicted, &weight, cam, &spec.layout, &opts)
        .with_context(|| format!("--exposure board on {}", spec.reference.display()))?;
    Ok(BoardEstimate { exposure, render_s, spp: scene.file.render.spp.clamp(1, BOARD_RENDER_SPP_MAX) })
}
