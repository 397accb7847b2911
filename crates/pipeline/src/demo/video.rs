//! `inlay demo --video`: a synthetic video shoot made with inlay's own renderer — a camera
//! moving along a known path over a table with a printed chessboard and a real box, under
//! the still demo's known sky — then the sequence pipeline (`inlay insert --frames`: each
//! frame's camera tracked from the board, the objects rendered with motion blur and
//! composited over each plate), checked frame by frame against a ground-truth render with
//! the synthetic objects really there: a ball bouncing on the table (Bézier keys with two
//! ground contacts) and a cloth (mass–spring, `inlay_sim`) dropped onto the box.
//!
//! Taken as known, because the still demo (`inlay demo`) already measures them: the
//! environment (the true sky map is the insertion's light), the exposure (given), the
//! camera's intrinsics (no lens distortion: the plates are pinhole renders), and the table's
//! albedo (the board's texture is the local scene's ground).

use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::{bail, Context, Observer, Result};
use glam::DVec3;
use inlay_core::color::luminance;
use inlay_core::{Image, PinholeCamera, Rgb};
use inlay_render::{render_differential, DifferentialScene, RenderOptions};
use inlay_sim::{simulate, Cloth, ClothSpec, Collider, TriangleMesh};

use super::{
    board_texture, compare_strip, cube_obj, rmse_where, scaled, sky_map, BOARD, FOCAL_PER_WIDTH,
    PHOTO_EXPOSURE, SKY_SIZE, SQUARE_M, TABLE_ALBEDO,
};
use crate::preview::{write_rgb_and_picture, Look};
use crate::write_text;
use inlay_composite::PreviewExposure;

/// Frames of the sequence by default.
pub const DEFAULT_FRAMES: u32 = 24;
/// Samples per pixel of the insertion by default.
const DEFAULT_SPP: u32 = 16;
/// Samples per pixel of the plates and the truth.
const SHOOT_SPP: u32 = 16;
/// The shoot's seed is the run's plus this (the plates are photos: their noise is not the
/// insertion's).
const SHOOT_SEED_OFFSET: u64 = 1000;
/// Longest path of every render.
const MAX_DEPTH: u32 = 4;
/// Frames per second, and the shutter interval in frame units (motion blur).
const FPS: f64 = 24.0;
const SHUTTER: f64 = 0.5;
/// Camera keys over the shutter of a plate (start, middle, end).
const SHUTTER_CAMERA_KEYS: usize = 3;

/// The table (ground plane Z = 0): edge, texels of its texture.
const TABLE_M: f64 = 1.6;
const TABLE_TEXELS: usize = 1280;
/// The real box (a proxy in the insertion): centre, edges, albedo. It stands behind the
/// board as the camera sees it, so the board is never hidden.
const BOX_CENTER: [f64; 3] = [0.16, 0.27, 0.06];
const BOX_SIZE: [f64; 3] = [0.16, 0.12, 0.12];
const BOX_ALBEDO: [f32; 3] = [0.55, 0.5, 0.42];

/// The camera path: azimuth, elevation (degrees) and distance (metres) at the first and the
/// last frame (linear in between), looking at TARGET.
const TARGET: [f64; 3] = [0.24, 0.06, 0.05];
const PATH_START: (f64, f64, f64) = (-104.0, 34.0, 1.05);
const PATH_END: (f64, f64, f64) = (-78.0, 40.0, 0.95);

/// The ball: radius; its keys as (fraction of [`DEFAULT_FRAMES`], x, y, z): it bounces
/// twice on the table (z = radius at the contacts).
const BALL_RADIUS: f64 = 0.035;
const BALL_KEYS: [(f64, f64, f64, f64); 5] = [
    (0.0, 0.64, -0.04, 0.24),
    (0.27, 0.59, 0.0, BALL_RADIUS),
    (0.52, 0.55, 0.04, 0.14),
    (0.76, 0.51, 0.07, BALL_RADIUS),
    (1.0, 0.48, 0.09, 0.08),
];
/// The cloth: side, particles per side, mass, thickness, drop height of its centre, albedo.
const CLOTH_M: f64 = 0.24;
const CLOTH_N: u32 = 24;
const CLOTH_MASS: f64 = 0.02;
const CLOTH_THICKNESS: f64 = 0.004;
const CLOTH_DROP_Z: f64 = 0.30;
const CLOTH_ALBEDO: [f32; 3] = [0.8, 0.7, 0.18];
/// Integration steps are this fraction of the springs' stable step.
const STEP_SAFETY: f64 = 0.8;
/// Pixels that the objects cover, or where the truth's luminance differs from the plate's by
/// more than this (linear, after the exposure) averaged over a square of CHANGED_BOX_PX
/// pixels, count as changed by the objects. The average keeps the selection from following
/// the truth's own noise (which would bias the errors measured over it).
const CHANGED_THRESHOLD: f32 = 0.005;
const CHANGED_BOX_PX: usize = 7;

fn dir_of(a: &super::DemoSettings) -> PathBuf {
    a.out.join("video")
}

/// The true camera at time `t` (frames) of a sequence of frames 1..=`n`: it moves along the
/// path (PATH_START at frame 1, PATH_END at frame [`DEFAULT_FRAMES`], at the same speed in a
/// shorter or longer run) and stands still before frame 1 and after frame `n`.
fn true_camera(w: u32, h: u32, t: f64, n: u32) -> PinholeCamera {
    let s = (t.clamp(1.0, n as f64) - 1.0) / (DEFAULT_FRAMES - 1) as f64;
    let lerp = |a: f64, b: f64| a + (b - a) * s;
    let (az, el) = (lerp(PATH_START.0, PATH_END.0).to_radians(), lerp(PATH_START.1, PATH_END.1).to_radians());
    let dist = lerp(PATH_START.2, PATH_END.2);
    let target = DVec3::from_array(TARGET);
    let eye = target + dist * DVec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
    PinholeCamera::look_at(w, h, FOCAL_PER_WIDTH * w as f64, eye, target, DVec3::Z)
}

/// Simulates the cloth over `n` frames onto the box and the table; writes
/// `cloth/cloth_0001.obj` … (frame f is the state at the start of its exposure). Returns
/// (substeps per frame, seconds).
fn simulate_cloth(dir: &Path, n: u32) -> Result<(u32, f64)> {
    let t0 = Instant::now();
    let spec = ClothSpec {
        size: [CLOTH_M, CLOTH_M],
        resolution: [CLOTH_N, CLOTH_N],
        mass: CLOTH_MASS,
        thickness: CLOTH_THICKNESS,
        frame_rate: FPS,
        initial_transform: inlay_core::ObjectTransform {
            translate: [BOX_CENTER[0], BOX_CENTER[1], CLOTH_DROP_Z],
            rotate_deg: [0.0, 0.0, 25.0],
            ..Default::default()
        },
        ..Default::default()
    };
    let c = DVec3::from_array(BOX_CENTER);
    let half = DVec3::from_array(BOX_SIZE) / 2.0;
    let cuboid = TriangleMesh::cuboid(c - half, c + half).context("the box collider")?;
    let colliders = [Collider::mesh(cuboid), Collider::plane(DVec3::ZERO, DVec3::Z)];
    let stable = Cloth::new(&spec)?.stable_step();
    let substeps = (1.0 / (FPS * STEP_SAFETY * stable)).ceil().max(1.0) as u32;
    let frames = simulate(&spec, &colliders, n as usize, substeps)?;
    for (k, frame) in frames.iter().enumerate() {
        let p = dir.join(format!("cloth/cloth_{:04}.obj", k + 1));
        inlay_io::mesh_write::write_obj(&p, &frame.to_mesh_data())?;
    }
    Ok((substeps, t0.elapsed().as_secs_f64()))
}

/// The insertion scene (`DIR/scene.json`): the table with its known texture, the box as a
/// proxy, the ball and the cloth; the sequence's plates and board-tracked cameras.
fn scene_json(w: u32, h: u32, n: u32, spp: u32, seed: u64) -> serde_json::Value {
    let last = (DEFAULT_FRAMES - 1) as f64;
    let keys: Vec<serde_json::Value> = BALL_KEYS
        .iter()
        .map(|(u, x, y, z)| serde_json::json!({"frame": 1.0 + u * last, "translate": [x, y, z]}))
        .collect();
    serde_json::json!({
        "version": 1,
        "camera": true_camera(w, h, 1.0, n),
        "environment": {"path": "sky.exr", "rotation_deg": 0.0, "intensity": 1.0},
        "ground": {"z": 0.0, "size": TABLE_M, "albedo": TABLE_ALBEDO, "texture": "table.exr", "shadow_catcher": true},
        "objects": [
            {"type": "mesh", "path": "objects/box.obj", "proxy": true, "face_normals": true,
             "transform": {"translate": BOX_CENTER, "scale": BOX_SIZE},
             "material": {"type": "diffuse", "albedo": BOX_ALBEDO}},
            {"type": "sphere", "center": [0.0, 0.0, 0.0], "radius": BALL_RADIUS,
             "animation": {"interpolation": "bezier", "keys": keys},
             "material": {"type": "roughplastic", "albedo": [0.8, 0.2, 0.1], "alpha": 0.12, "ior": 1.5}},
            {"type": "mesh", "path": "cloth/cloth_%04d.obj", "two_sided": true,
             "material": {"type": "diffuse", "albedo": CLOTH_ALBEDO}}
        ],
        "render": {"spp": spp, "max_depth": MAX_DEPTH, "seed": seed, "filter": "box", "shutter": SHUTTER, "fps": FPS},
        "sequence": {
            "frames": format!("1-{n}"),
            "plates": "plates/frame_%04d.png",
            "cameras": {"board": {"cols": BOARD.0, "rows": BOARD.1, "square": SQUARE_M}}
        }
    })
}

/// One frame of the shoot: the plate (the real scene: table and box) and the truth (with
/// the ball and the cloth), both at the photos' exposure, from one differential render (the
/// same sample streams: a path that never meets the ball or the cloth is the plate's and the
/// truth's).
fn shoot_frame(
    scene_path: &Path,
    (w, h, n): (u32, u32, u32),
    f: u32,
    seed: u64,
    threads: Option<usize>,
) -> Result<ShotFrame> {
    let t0 = Instant::now();
    let mut scene = inlay_scene::load_scene_frame(scene_path, f as i64)?;
    scene.camera = true_camera(w, h, f as f64, n);
    // The camera moves during the exposure too (motion blur of the camera's own motion).
    scene.camera_keys = (0..SHUTTER_CAMERA_KEYS)
        .map(|i| {
            let t = f as f64 + SHUTTER * i as f64 / (SHUTTER_CAMERA_KEYS - 1) as f64;
            (t, true_camera(w, h, t, n))
        })
        .collect();
    let load_s = t0.elapsed().as_secs_f64();
    let t0 = Instant::now();
    let opts = RenderOptions { spp: SHOOT_SPP, seed, frame: f, threads, ..Default::default() };
    let (truth, plate) = render_differential(&DifferentialScene::build_frame(&scene, f as i64), &opts)?;
    let render_s = t0.elapsed().as_secs_f64();
    Ok(ShotFrame {
        plate: scaled(&plate.beauty_image(), PHOTO_EXPOSURE),
        truth: scaled(&truth.beauty_image(), PHOTO_EXPOSURE),
        mask: truth.mask,
        load_s,
        render_s,
    })
}

/// One frame of the shoot.
struct ShotFrame {
    /// The real scene (table and box).
    plate: Image<Rgb>,
    /// With the ball and the cloth really there.
    truth: Image<Rgb>,
    /// The truth's coverage by the ball and the cloth.
    mask: Vec<f32>,
    /// Seconds loading the frame's scene, and rendering it.
    load_s: f64,
    render_s: f64,
}

/// Errors of one frame against the truth.
#[derive(serde::Serialize)]
struct FrameError {
    frame: u32,
    final_rmse: f64,
    plate_rmse: f64,
    final_rmse_changed: f64,
    plate_rmse_changed: f64,
    final_rmse_objects: f64,
    final_bias_changed: f64,
    final_bias_objects: f64,
    changed_pixels: usize,
    camera_centre_error_mm: Option<f64>,
    camera_rotation_error_deg: Option<f64>,
    camera_centre_error_mid_exposure_mm: Option<f64>,
    tracking: Option<String>,
}

/// The mean over the (2r + 1)² square around each pixel (clipped at the edges).
fn box_mean(img: &Image<f32>, r: usize) -> Image<f32> {
    let (w, h) = (img.width, img.height);
    let pass = |src: &[f32], horizontal: bool| -> Vec<f32> {
        let mut out = vec![0.0; w * h];
        for y in 0..h {
            for x in 0..w {
                let (c, n) = if horizontal { (x, w) } else { (y, h) };
                let (lo, hi) = (c.saturating_sub(r), (c + r).min(n - 1));
                let mut s = 0.0;
                for k in lo..=hi {
                    s += if horizontal { src[y * w + k] } else { src[k * w + x] };
                }
                out[y * w + x] = s / (hi - lo + 1) as f32;
            }
        }
        out
    };
    let rows = pass(&img.data, true);
    Image { width: w, height: h, data: pass(&rows, false) }
}

/// Mean of `a − b` over all channels of the pixels `keep` selects (a bias, unlike the RMSE).
fn mean_difference(a: &Image<Rgb>, b: &Image<Rgb>, keep: impl Fn(usize) -> bool) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for (i, (p, q)) in a.data.iter().zip(&b.data).enumerate() {
        if keep(i) {
            let d = (*p - *q).as_dvec3();
            s += d.x + d.y + d.z;
            n += 3;
        }
    }
    s / n.max(1) as f64
}

/// Angle of the rotation between two `camera_from_world` rotations, degrees.
fn rotation_angle_deg(a: glam::DMat3, b: glam::DMat3) -> f64 {
    let d = a * b.transpose();
    ((d.x_axis.x + d.y_axis.y + d.z_axis.z - 1.0) / 2.0).clamp(-1.0, 1.0).acos().to_degrees()
}

/// The tracked pose of each frame from the sequence's camera report, by frame number.
/// A tracked camera of the report: frame, how it was found, centre, camera_from_world rotation.
type TrackedPose = (u32, String, DVec3, glam::DMat3);

fn tracked_poses(out: &Path, n: u32) -> Result<Vec<TrackedPose>> {
    let path = out.join(format!("cameras_{:04}-{n:04}.json", 1));
    let text = inlay_io::read_text(&path)?;
    let v: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
    let mut poses = Vec::new();
    for fr in v["frames"].as_array().map(Vec::as_slice).unwrap_or_default() {
        let num = |x: &serde_json::Value| x.as_f64().unwrap_or(f64::NAN);
        let c = DVec3::new(num(&fr["center"][0]), num(&fr["center"][1]), num(&fr["center"][2]));
        let r = glam::DMat3::from_cols_array_2d(&[
            [num(&fr["R"][0][0]), num(&fr["R"][1][0]), num(&fr["R"][2][0])],
            [num(&fr["R"][0][1]), num(&fr["R"][1][1]), num(&fr["R"][2][1])],
            [num(&fr["R"][0][2]), num(&fr["R"][1][2]), num(&fr["R"][2][2])],
        ]);
        let f = fr["frame"].as_u64().unwrap_or(0) as u32;
        poses.push((f, fr["status"].as_str().unwrap_or("?").to_string(), c, r));
    }
    Ok(poses)
}

/// The system load (1, 5, 15 minutes), if the platform says.
fn load_average() -> Option<[f64; 3]> {
    let text = std::fs::read_to_string("/proc/loadavg").ok()?;
    let v: Vec<f64> = text.split_whitespace().take(3).filter_map(|s| s.parse().ok()).collect();
    (v.len() == 3).then(|| [v[0], v[1], v[2]])
}

/// Runs the video demo (into `OUT/video`); returns its report.
pub fn run(a: &super::DemoSettings, observer: &dyn Observer) -> Result<serde_json::Value> {
    let n = a.frames;
    let spp = a.spp.unwrap_or(DEFAULT_SPP);
    if !(2..=1000).contains(&n) {
        bail!("--frames {n}: the video demo needs 2..=1000 frames");
    }
    a.validate()?;
    let load_before = load_average();
    let t_all = Instant::now();
    let (w, h) = (a.width, a.width * 3 / 4);
    let dir = dir_of(a);
    for sub in ["plates", "truth", "cloth", "objects", "out"] {
        std::fs::create_dir_all(dir.join(sub))
            .with_context(|| format!("{}: cannot create", dir.join(sub).display()))?;
    }

    // The known world: sky, table, box; the cloth simulated onto the box.
    let t0 = Instant::now();
    let (sky, table) =
        rayon::join(|| sky_map(SKY_SIZE.0, SKY_SIZE.1), || board_texture(TABLE_TEXELS, TABLE_M));
    write_rgb_and_picture(&dir.join("sky.exr"), &sky, Look::Radiance(PreviewExposure::Auto))?;
    write_rgb_and_picture(&dir.join("table.exr"), &table, Look::Radiance(PreviewExposure::Scale(1.0)))?;
    write_text(&dir.join("objects/box.obj"), &cube_obj())?;
    let world_s = t0.elapsed().as_secs_f64();
    let (substeps, sim_s) = simulate_cloth(&dir, n)?;
    let scene_path = dir.join("scene.json");
    let scene = scene_json(w, h, n, spp, a.seed);
    write_text(&scene_path, &inlay_io::to_json_pretty(&scene)?)?;
    observer.status(&format!(
        "demo --video: sky, table and box in {world_s:.2} s; cloth {CLOTH_N}x{CLOTH_N} over {n} frames ({substeps} substeps a frame) in {sim_s:.2} s"
    ));

    // The shoot: plates and truth along the camera path.
    let t0 = Instant::now();
    let shot = shoot_sequence(&dir, &scene_path, (w, h, n), a)?;
    let (truth_cams, masks, load_s, render_s) = (shot.cameras, shot.masks, shot.load_s, shot.render_s);
    let shoot_s = t0.elapsed().as_secs_f64();
    observer.status(&format!(
        "demo --video: shot {n} plates and truth frames ({w}x{h}, {SHOOT_SPP} spp) in {shoot_s:.2} s (loading {load_s:.2} s, rendering {render_s:.2} s)"
    ));

    // The sequence pipeline.
    let t0 = Instant::now();
    let out = dir.join("out");
    let mut settings = crate::insert::InsertSettings::new(scene_path.clone(), out.clone());
    settings.overrides = crate::settings::Overrides::flags(
        inlay_scene::RenderOverrides { spp: Some(spp), seed: Some(a.seed), ..Default::default() },
        a.threads,
    );
    settings.exposure = crate::insert::Exposure::Given(PHOTO_EXPOSURE);
    settings.sequence = Some(crate::insert::SequenceSettings {
        frames: inlay_scene::FrameRange { first: 1, last: n, step: 1 },
        fps: 24.0,
        video: true,
        tile: None,
        layers: None,
        interpolate: a.interpolate,
    });
    let summary = crate::insert::run(&settings, observer).context("demo --video: inlay insert --frames")?;
    let insert_s = t0.elapsed().as_secs_f64();
    // What the insertion rendered: seconds, and the share of the sequence's pixels.
    let insert_render_s = summary["render_s"].as_f64().unwrap_or(f64::NAN);
    let shares: Vec<f64> = summary["frames"]
        .as_array()
        .map(|v| v.iter().filter_map(|f| f["rendered_share"].as_f64()).collect())
        .unwrap_or_default();
    let rendered_share = shares.iter().sum::<f64>() / shares.len().max(1) as f64;

    // Errors against the truth.
    let t0 = Instant::now();
    let poses = tracked_poses(&out, n)?;
    let mut errors = Vec::new();
    let (mut sum_final, mut sum_plate, mut sum_final_ch, mut sum_plate_ch, mut n_ch) =
        (0.0, 0.0, 0.0, 0.0, 0usize);
    let mut sum_bias_ch = 0.0;
    let mid = n.div_ceil(2);
    for f in 1..=n {
        let cam = &truth_cams[(f - 1) as usize];
        let (e, count, px) = frame_error(&dir, (w, h, n), f, &masks[(f - 1) as usize], cam, &poses)?;
        sum_final += e.final_rmse.powi(2) * px;
        sum_plate += e.plate_rmse.powi(2) * px;
        sum_final_ch += e.final_rmse_changed.powi(2) * count as f64;
        sum_plate_ch += e.plate_rmse_changed.powi(2) * count as f64;
        sum_bias_ch += e.final_bias_changed * count as f64;
        n_ch += count;
        errors.push(e);
    }
    let total_px = (n as f64) * (w as f64) * (h as f64);
    let final_rmse = (sum_final / total_px).sqrt();
    let plate_rmse = (sum_plate / total_px).sqrt();
    let final_changed = (sum_final_ch / n_ch.max(1) as f64).sqrt();
    let plate_changed = (sum_plate_ch / n_ch.max(1) as f64).sqrt();
    let max_of = |g: &dyn Fn(&FrameError) -> Option<f64>| errors.iter().filter_map(g).fold(0.0f64, f64::max);
    let centre_max = max_of(&|e| e.camera_centre_error_mm);
    let rotation_max = max_of(&|e| e.camera_rotation_error_deg);
    let centre_mid_max = max_of(&|e| e.camera_centre_error_mid_exposure_mm);
    let tracked = errors.iter().filter(|e| e.tracking.as_deref() == Some("tracked")).count();
    let metrics_s = t0.elapsed().as_secs_f64();
    let total_s = t_all.elapsed().as_secs_f64();
    let mp4 = out.join("final.mp4");
    let report = serde_json::json!({
        "size": [w, h],
        "frames": n,
        "fps": FPS,
        "shutter": SHUTTER,
        "spp": spp,
        "shoot_spp": SHOOT_SPP,
        "max_depth": MAX_DEPTH,
        "seed": a.seed,
        "known": {
            "environment": "the true sky map (the still demo measures probe capture)",
            "exposure": PHOTO_EXPOSURE,
            "intrinsics": "the true K, no lens distortion (the still demo measures calibration)",
            "table_albedo": "the board's texture is the local scene's ground",
        },
        "cameras": {"source": "chessboard tracked in each plate (PnP)", "tracked_frames": tracked,
                    "centre_error_max_mm": centre_max, "rotation_error_max_deg": rotation_max,
                    "centre_error_mid_exposure_max_mm": centre_mid_max,
                    "note": "errors against the true pose at the start of each frame's exposure; the plates carry the camera's motion blur over [f, f + shutter), so a board tracked in them sits nearer the middle of the exposure"},
        "cloth": {"particles": [CLOTH_N, CLOTH_N], "substeps_per_frame": substeps, "simulate_s": sim_s},
        "final": {
            "rmse": final_rmse, "plate_rmse": plate_rmse, "ratio": final_rmse / plate_rmse.max(1e-30),
            "rmse_changed_pixels": final_changed, "plate_rmse_changed_pixels": plate_changed,
            "bias_changed_pixels": sum_bias_ch / n_ch.max(1) as f64, "changed_pixels": n_ch,
            "changed_pixels_definition": format!("truth object coverage > 0, or |luminance(truth − plate)| averaged over {CHANGED_BOX_PX}x{CHANGED_BOX_PX} pixels > {CHANGED_THRESHOLD}"),
        },
        "per_frame": errors,
        "interpolate": a.interpolate,
        "rendered_share": rendered_share,
        "rendered_share_per_frame": shares,
        "timings_s": {"insert_render": insert_render_s, "world": world_s, "cloth": sim_s, "shoot": shoot_s, "shoot_loading": load_s,
                      "shoot_rendering": render_s, "insert": insert_s,
                      "metrics": metrics_s, "total": total_s},
        "machine": {"cores": std::thread::available_parallelism().map(|c| c.get()).unwrap_or(1),
                    "threads": a.threads, "load_average_before": load_before, "load_average_after": load_average()},
        "outputs": {
            "plates": "plates/frame_%04d.png", "truth": "truth/frame_%04d.exr", "finals": "out/frame_%04d.exr",
            "mp4": if mp4.is_file() { serde_json::json!("out/final.mp4") } else { serde_json::json!(null) },
            "mp4_note": if mp4.is_file() { "" } else { "no ffmpeg on this machine: no MP4" },
            "camera_report": format!("out/cameras_0001-{n:04}.json"),
            "compare": format!("compare.png (frame {mid}: plate | final | truth | 4×|final − truth|)"),
        }
    });
    write_text(&dir.join("report.json"), &inlay_io::to_json_pretty(&report)?)?;
    observer.status(&format!(
        "demo --video: cameras tracked in {tracked} of {n} frames (centre within {centre_max:.1} mm, rotation within {rotation_max:.3}°)"
    ));
    observer.status(&format!(
        "demo --video: final vs truth RMSE {final_rmse:.5} (plate alone {plate_rmse:.5}); where the objects change the image {final_changed:.5} (plate alone {plate_changed:.5})"
    ));
    observer.status(&format!(
        "demo --video: {total_s:.1} s total (shoot {shoot_s:.1} s, insert {insert_s:.1} s); wrote {} and {}",
        dir.join("report.json").display(),
        dir.join("compare.png").display()
    ));
    Ok(report)
}

/// The true cameras, coverage masks and timings of a shot sequence.
struct Shot {
    cameras: Vec<PinholeCamera>,
    masks: Vec<Vec<f32>>,
    load_s: f64,
    render_s: f64,
}

/// Renders every frame's plate and truth along the camera path into `dir/plates` and
/// `dir/truth`.
fn shoot_sequence(
    dir: &Path,
    scene_path: &Path,
    (w, h, n): (u32, u32, u32),
    a: &super::DemoSettings,
) -> Result<Shot> {
    let shoot_seed = a.seed + SHOOT_SEED_OFFSET;
    let mut truth_cams = Vec::new();
    let mut masks = Vec::new();
    let (mut load_s, mut render_s) = (0.0, 0.0);
    for f in 1..=n {
        let cam = true_camera(w, h, f as f64, n);
        let shot = shoot_frame(scene_path, (w, h, n), f, shoot_seed, a.threads)?;
        let (plate, truth, mask) = (shot.plate, shot.truth, shot.mask);
        load_s += shot.load_s;
        render_s += shot.render_s;
        inlay_io::write_rgb(&dir.join(format!("plates/frame_{f:04}.png")), &plate)?;
        write_rgb_and_picture(
            &dir.join(format!("truth/frame_{f:04}.exr")),
            &truth,
            Look::Radiance(PreviewExposure::Scale(1.0)),
        )?;
        masks.push(mask);
        truth_cams.push(cam);
    }
    write_text(&dir.join("truth/cameras.json"), &inlay_io::to_json_pretty(&truth_cams)?)?;
    Ok(Shot { cameras: truth_cams, masks, load_s, render_s })
}

/// One frame's errors against the truth, the number of pixels the objects change, and the
/// frame's pixel count; the middle frame's comparison strip goes to `dir/compare.png`.
fn frame_error(
    dir: &Path,
    (w, h, n): (u32, u32, u32),
    f: u32,
    mask: &[f32],
    cam: &PinholeCamera,
    poses: &[TrackedPose],
) -> Result<(FrameError, usize, f64)> {
    let truth = inlay_io::read_rgb(&dir.join(format!("truth/frame_{f:04}.exr")))?;
    let plate = inlay_io::read_rgb(&dir.join(format!("plates/frame_{f:04}.png")))?;
    let fin_path = dir.join("out").join(format!("frame_{f:04}.exr"));
    let fin = inlay_io::read_rgb(&fin_path).with_context(|| format!("{}: the final", fin_path.display()))?;
    if (fin.width, fin.height) != (truth.width, truth.height) {
        bail!(
            "{} is {}x{}, the truth {}x{}",
            fin_path.display(),
            fin.width,
            fin.height,
            truth.width,
            truth.height
        );
    }
    let diff = box_mean(
        &Image {
            width: truth.width,
            height: truth.height,
            data: truth.data.iter().zip(&plate.data).map(|(t, p)| luminance(*t - *p)).collect(),
        },
        CHANGED_BOX_PX / 2,
    );
    let changed = |i: usize| mask[i] > 0.0 || diff.data[i].abs() > CHANGED_THRESHOLD;
    let count = (0..truth.data.len()).filter(|&i| changed(i)).count();
    let all = |_: usize| true;
    let pose = poses.iter().find(|p| p.0 == f);
    let e = FrameError {
        frame: f,
        final_rmse: rmse_where(&fin, &truth, all),
        plate_rmse: rmse_where(&plate, &truth, all),
        final_rmse_changed: rmse_where(&fin, &truth, changed),
        plate_rmse_changed: rmse_where(&plate, &truth, changed),
        final_rmse_objects: rmse_where(&fin, &truth, |i| mask[i] > 0.5),
        final_bias_changed: mean_difference(&fin, &truth, changed),
        final_bias_objects: mean_difference(&fin, &truth, |i| mask[i] > 0.5),
        changed_pixels: count,
        camera_centre_error_mm: pose.map(|p| (p.2 - cam.center_world()).length() * 1e3),
        camera_centre_error_mid_exposure_mm: pose.map(|p| {
            let mid = true_camera(w, h, f as f64 + SHUTTER / 2.0, n);
            (p.2 - mid.center_world()).length() * 1e3
        }),
        camera_rotation_error_deg: pose.map(|p| rotation_angle_deg(p.3, cam.camera_from_world_rotation())),
        tracking: pose.map(|p| p.1.clone()),
    };
    if f == n.div_ceil(2) {
        inlay_io::write_rgb(&dir.join("compare.png"), &compare_strip(&plate, &fin, &truth))?;
    }
    Ok((e, count, truth.data.len() as f64))
}

#[cfg(test)]
mod tests {
    /// The scene the video demo writes fits the (strict) scene schema.
    #[test]
    fn the_demo_scene_fits_the_schema() {
        let json = super::scene_json(160, 120, 4, 4, 0);
        let scene: inlay_scene::SceneFile = serde_json::from_value(json).expect("scene schema");
        assert_eq!(scene.objects.len(), 3);
        assert!(scene.sequence.is_some());
    }
}
