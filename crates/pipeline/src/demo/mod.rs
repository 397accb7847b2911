//! The demo: a synthetic photo shoot made with inlay's own renderer, then the whole pipeline
//! ([`crate::project::run_project`]) on it, checked against a ground-truth render.
//!
//! Needs no input files. Under a known procedural environment the renderer makes the captures
//! a user would take: chessboard photos from 6 viewpoints plus the reference view (the
//! background's viewpoint) through a distorting lens (Brown–Conrady, by resampling the pinhole
//! render), the plate (the reference view without board or object), and bracketed 8-bit photos
//! of a mirror ball from two directions 90° apart through a known S-shaped response with a
//! times file. They are written as a project (`DIR/project.toml`, `DIR/capture/`) and run
//! through the pipeline (artifacts in `DIR/out/`); the truth (the object really there, true
//! light and lens) goes to `DIR/truth/`, and the calibration, probe and final errors to
//! `DIR/report.json`, with `DIR/compare.png` (plate | final | truth | 4×|final − truth|).

pub mod real;
pub mod video;

pub use real::{RealBox, REAL_BOX_NAMES};

use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::{bail, Context, Observer, Result};
use glam::{DVec2, DVec3, Vec3};
use inlay_core::{Distortion, Image, PinholeCamera, Rgb};
use inlay_render::{RenderOptions, RenderScene, Visibility};
use inlay_scene::LoadedScene;
use rayon::prelude::*;

use crate::write_text;

/// What the demo needs, validated.
#[derive(Clone, Debug)]
pub struct DemoSettings {
    /// Output folder (the project folder).
    pub out: PathBuf,
    /// Samples per pixel of the insertion renders (None: 64; 16 for the video).
    pub spp: Option<u32>,
    /// Width of the photos in pixels (height 3/4 of it).
    pub width: u32,
    /// Seed of every render of the shoot and the pipeline.
    pub seed: u64,
    /// Worker threads (None: all cores).
    pub threads: Option<usize>,
    /// Frames of the video demo.
    pub frames: u32,
    /// The still demo's real box and how the pipeline knows it.
    pub real_box: RealBox,
    /// The video demo's insertion renders every K-th frame and reprojects the rest
    /// (`insert --interpolate K`); None: every frame in full.
    pub interpolate: Option<u32>,
}

/// Narrowest photos the demo works with. Measured over the multiples of 4 (seed 0): below 176
/// the reference view's squares are too small to find the 9×6 board (a 9×3 or 9×4 grid is
/// found at 160–172), at 180–192 some corners are lost; 176, every width from 196 to 256, 272
/// and 320 work, and 196, 200 and 224 with seeds 1 and 2 too.
pub const MIN_WIDTH: u32 = 196;
/// Widest photos of the demo.
pub const MAX_WIDTH: u32 = 4096;

impl DemoSettings {
    /// Checks the settings: a width that is a multiple of 4 in
    /// [`MIN_WIDTH`]..=[`MAX_WIDTH`], at least 1 spp, 1..=1024 threads.
    pub fn validate(&self) -> Result<()> {
        if self.width < MIN_WIDTH {
            bail!(
                "--width {}: the demo needs photos at least {MIN_WIDTH} pixels wide (narrower, the \
                 chessboard's squares are too small to find in the reference view)",
                self.width
            );
        }
        if self.width > MAX_WIDTH || !self.width.is_multiple_of(4) {
            bail!("--width {}: must be a multiple of 4 in {MIN_WIDTH}..={MAX_WIDTH}", self.width);
        }
        let render = inlay_scene::RenderOverrides { spp: self.spp, ..Default::default() };
        crate::settings::Overrides::flags(render, self.threads).validate()
    }
}

/// Samples per pixel of the still demo's insertion by default.
const DEFAULT_SPP: u32 = 64;

// --- The known world of the shoot -------------------------------------------------------

/// Inner corners of the printed board (cols × rows; 10 × 7 squares, not symmetric under a
/// half turn, so its corner 0 is found the same way from every side).
pub(crate) const BOARD: (usize, usize) = (9, 6);
/// Side of one square, metres.
pub(crate) const SQUARE_M: f64 = 0.04;
/// White margin around the squares, in squares.
const MARGIN_SQUARES: f64 = 0.75;
/// Albedo of the board's light and dark squares.
const BOARD_LIGHT: f32 = 0.85;
const BOARD_DARK: f32 = 0.04;
/// The table's (plain) albedo.
pub(crate) const TABLE_ALBEDO: [f32; 3] = [0.5, 0.42, 0.34];
/// Edge of the square table, metres (centred on the world origin).
const GROUND_SIZE_M: f64 = 2.4;
/// Texels along each side of the table's texture (1.5 mm a texel).
const TEXTURE_TEXELS: usize = 3200;
/// Exposure of every photo of the table — the chessboard photos, the reference view and the
/// plate, as one camera setting would give (keeps the white squares below clipping) — and so
/// of the truth. `exposure = "board"` measures it on the reference view's white squares.
pub(crate) const PHOTO_EXPOSURE: f32 = 0.6;
/// Samples per pixel of the chessboard photos, the ball photos, and the plate and truth.
const BOARD_SPP: u32 = 16;
const BALL_SPP: u32 = 32;
const PLATE_SPP: u32 = 64;
/// Longest path of the plate, truth and insertion renders.
const MAX_DEPTH: u32 = 4;

/// The true lens: focal length as a fraction of the width, principal-point offset from the
/// image centre (fractions of width and height), distortion [k1 k2 p1 p2 k3].
pub(crate) const FOCAL_PER_WIDTH: f64 = 0.9;
const PRINCIPAL_OFFSET: (f64, f64) = (0.015, -0.01);
const LENS: [f64; 5] = [-0.10, 0.02, 0.0005, -0.0004, 0.0];
/// Extra pinhole border rendered on each side (fraction of the width) so the distorted photo
/// never samples outside the pinhole render.
const PAD_PER_WIDTH: f64 = 0.12;

/// Where the cameras look (the board's middle) and the views as (azimuth°, elevation°,
/// distance m, roll°): the reference view first.
const TARGET: [f64; 3] = [0.16, -0.11, 0.0];
const REFERENCE_VIEW: (f64, f64, f64, f64) = (-60.0, 38.0, 0.78, 0.0);
const BOARD_VIEWS: [(f64, f64, f64, f64); 6] = [
    (-100.0, 45.0, 0.58, 10.0),
    (-20.0, 42.0, 0.60, -12.0),
    (-150.0, 40.0, 0.62, 5.0),
    (30.0, 50.0, 0.58, 15.0),
    (-60.0, 75.0, 0.50, -8.0),
    (-70.0, 32.0, 0.66, 20.0),
];

/// Sun: direction (azimuth°, elevation°), angular radius, radiance.
const SUN_AZ_EL: (f32, f32) = (150.0, 45.0);
const SUN_RADIUS_DEG: f32 = 8.0;
const SUN_RADIANCE: f32 = 25.0;
/// Size of the true environment map.
pub(crate) const SKY_SIZE: (usize, usize) = (512, 256);

/// The mirror ball: radius, distance of its cameras, photo size, azimuth of the first camera
/// (seen from the ball, degrees; the second is 90° further round), exposures and response.
const BALL_RADIUS_M: f64 = 0.5;
const BALL_DISTANCE_M: f64 = 50.0;
const BALL_PHOTO_PX: u32 = 160;
const BALL_RADIUS_PX: f64 = 72.0;
const BALL_AZIMUTH_DEG: f64 = 200.0;
const BALL_TIMES: [f64; 5] = [1.0 / 64.0, 1.0 / 16.0, 0.25, 1.0, 4.0];
/// The ball camera's response: code = 255·X^a / (X^a + k^a) (S-shaped in log exposure).
const RESPONSE_A: f64 = 1.6;
const RESPONSE_K: f64 = 0.35;

/// The synthetic objects (paths relative to the project); with a real box, a mirror ball
/// beside it too.
fn objects(real_box: RealBox) -> serde_json::Value {
    let mut list = serde_json::json!([
        {"type": "sphere", "center": [0.10, -0.07, 0.05], "radius": 0.05,
         "material": {"type": "roughplastic", "albedo": [0.75, 0.18, 0.12], "alpha": 0.1, "ior": 1.5}},
        {"type": "mesh", "path": "objects/cube.obj", "face_normals": true,
         "transform": {"translate": [0.24, -0.15, 0.035], "rotate_deg": [0.0, 0.0, 25.0], "scale": 0.07},
         "material": {"type": "diffuse", "albedo": [0.2, 0.45, 0.8]}}
    ]);
    if real_box != RealBox::None {
        if let Some(a) = list.as_array_mut() {
            a.push(real::mirror_ball());
        }
    }
    list
}

/// The true distant light: a sky gradient, a soft sun, a bright window and a red wall (so the
/// two probe views have features to register), a dim floor below the horizon.
pub fn sky_radiance(d: Vec3) -> Rgb {
    let az = d.y.atan2(d.x).to_degrees().rem_euclid(360.0);
    let el = d.z.clamp(-1.0, 1.0).asin().to_degrees();
    let mut c = if el >= 0.0 {
        let t = d.z.sqrt();
        Rgb::new(0.85, 0.9, 1.0) * (1.0 - t) + Rgb::new(0.25, 0.42, 0.85) * t
    } else {
        Rgb::new(0.3, 0.26, 0.22)
    };
    if (255.0..320.0).contains(&az) && (0.0..22.0).contains(&el) {
        c = Rgb::new(0.7, 0.25, 0.15);
    }
    if (20.0..50.0).contains(&az) && (8.0..32.0).contains(&el) {
        c = Rgb::new(3.0, 2.9, 2.6);
    }
    let (sa, se) = (SUN_AZ_EL.0.to_radians(), SUN_AZ_EL.1.to_radians());
    let sun = Vec3::new(se.cos() * sa.cos(), se.cos() * sa.sin(), se.sin());
    let angle = d.dot(sun).clamp(-1.0, 1.0).acos().to_degrees();
    // A disk with a one-degree soft edge.
    let w = ((SUN_RADIUS_DEG + 0.5 - angle) / 1.0).clamp(0.0, 1.0);
    c + Rgb::new(1.0, 0.95, 0.85) * (SUN_RADIANCE * w)
}

/// The true environment as a lat-long map (`w × h`, 3×3 samples a pixel).
pub fn sky_map(w: usize, h: usize) -> Image<Rgb> {
    let mut img = Image::new(w, h, Rgb::ZERO);
    img.data.par_chunks_mut(w).enumerate().for_each(|(y, line)| {
        for (x, px) in line.iter_mut().enumerate() {
            let mut s = Rgb::ZERO;
            for j in 0..3 {
                for i in 0..3 {
                    let d = inlay_core::latlong::direction_from_st(
                        (x as f32 + (i as f32 + 0.5) / 3.0) / w as f32,
                        (y as f32 + (j as f32 + 0.5) / 3.0) / h as f32,
                    );
                    s += sky_radiance(d);
                }
            }
            *px = s / 9.0;
        }
    });
    img
}

/// Albedo of the table with the printed board at world point (x, y): corner (i, j) of the
/// board is at `(i·s, −j·s)` and the square bounded by corners 0, 1, cols, cols + 1 is dark,
/// the corner order `inlay_calibrate` documents, so the board's frame is the world frame.
fn board_albedo(x: f64, y: f64) -> Rgb {
    let (cols, rows) = (BOARD.0 as f64, BOARD.1 as f64);
    let (u, v) = (x / SQUARE_M, -y / SQUARE_M);
    let inside = |m: f64| u >= -1.0 - m && u < cols + m && v >= -1.0 - m && v < rows + m;
    if !inside(MARGIN_SQUARES) {
        return Rgb::from_array(TABLE_ALBEDO);
    }
    if !inside(0.0) {
        return Rgb::splat(BOARD_LIGHT);
    }
    let (i, j) = (u.floor() as i64, v.floor() as i64);
    Rgb::splat(if (i + j).rem_euclid(2) == 0 { BOARD_DARK } else { BOARD_LIGHT })
}

/// The table's texture with the board (row 0 at +Y, as the ground texture is laid out), 2×2
/// samples a texel: `n` texels over a `size`-metre square.
pub(crate) fn board_texture(n: usize, size: f64) -> Image<Rgb> {
    let mut img = Image::new(n, n, Rgb::ZERO);
    img.data.par_chunks_mut(n).enumerate().for_each(|(row, line)| {
        for (col, px) in line.iter_mut().enumerate() {
            let mut s = Rgb::ZERO;
            for (a, b) in [(0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)] {
                let x = (col as f64 + a) / n as f64 * size - size / 2.0;
                let y = size / 2.0 - (row as f64 + b) / n as f64 * size;
                s += board_albedo(x, y);
            }
            *px = s / 4.0;
        }
    });
    img
}

/// A unit cube as OBJ text (centred on the origin, edge 1).
pub fn cube_obj() -> String {
    let mut s = String::from("# inlay demo cube\n");
    for z in [-0.5, 0.5] {
        for y in [-0.5, 0.5] {
            for x in [-0.5, 0.5] {
                s.push_str(&format!("v {x} {y} {z}\n"));
            }
        }
    }
    // Faces (1-based), counter-clockwise seen from outside.
    for f in ["1 3 4 2", "5 6 8 7", "1 2 6 5", "3 7 8 4", "1 5 7 3", "2 4 8 6"] {
        s.push_str(&format!("f {f}\n"));
    }
    s
}

/// The true camera of a view (azimuth°, elevation°, distance, roll°) of the board's middle
/// with the true lens.
fn view_camera(w: u32, h: u32, view: (f64, f64, f64, f64)) -> PinholeCamera {
    view_camera_at(w, h, view, TARGET)
}

/// The true camera of a view (azimuth°, elevation°, distance, roll°) of `target`.
fn view_camera_at(w: u32, h: u32, view: (f64, f64, f64, f64), target: [f64; 3]) -> PinholeCamera {
    let (az, el, dist, roll) = (view.0.to_radians(), view.1.to_radians(), view.2, view.3.to_radians());
    let target = DVec3::from_array(target);
    let eye = target + dist * DVec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
    let fwd = (target - eye).normalize();
    let right = fwd.cross(DVec3::Z).normalize();
    let up0 = right.cross(fwd);
    let up = up0 * roll.cos() + right * roll.sin();
    let fx = FOCAL_PER_WIDTH * w as f64;
    let mut cam = PinholeCamera::look_at(w, h, fx, eye, target, up);
    cam.k[0][2] = (w as f64 - 1.0) / 2.0 + PRINCIPAL_OFFSET.0 * w as f64;
    cam.k[1][2] = (h as f64 - 1.0) / 2.0 + PRINCIPAL_OFFSET.1 * h as f64;
    cam.dist = Distortion(LENS);
    cam
}

/// Renders `scene` through `cam` with its lens: a pinhole render with a border, resampled at
/// each photo pixel's undistorted position (bilinear). Returns the photo and the objects'
/// coverage (the mask pass, resampled the same way, in every channel).
fn photo(
    scene: &mut LoadedScene,
    cam: &PinholeCamera,
    spp: u32,
    seed: u64,
    threads: Option<usize>,
) -> Result<(Image<Rgb>, Image<Rgb>)> {
    let pad = if cam.dist.is_zero() { 0 } else { (PAD_PER_WIDTH * cam.width as f64).ceil() as u32 };
    let mut pin = cam.clone();
    pin.dist = Distortion::default();
    pin.width += 2 * pad;
    pin.height += 2 * pad;
    pin.k[0][2] += pad as f64;
    pin.k[1][2] += pad as f64;
    scene.camera = pin;
    let rs = RenderScene::build(scene, Visibility::All);
    let opts = RenderOptions { spp, seed, threads, ..Default::default() };
    let passes = inlay_render::render(&rs, &opts)?;
    let img = passes.beauty_image();
    let mask = Image::from_vec(img.width, img.height, passes.mask.iter().map(|m| Rgb::splat(*m)).collect())
        .context("mask pass size")?;
    if pad == 0 {
        return Ok((img, mask));
    }
    let (f, c) = (cam.focal(), cam.principal_point());
    let (w, h) = (cam.width as usize, cam.height as usize);
    let mut out = Image::new(w, h, Rgb::ZERO);
    let mut out_mask = Image::new(w, h, Rgb::ZERO);
    for y in 0..h {
        for x in 0..w {
            let nd = DVec2::new((x as f64 - c.x) / f.x, (y as f64 - c.y) / f.y);
            let n = cam.dist.undistort(nd).unwrap_or(nd);
            let (u, v) = ((f.x * n.x + c.x) as f32 + pad as f32, (f.y * n.y + c.y) as f32 + pad as f32);
            *out.get_mut(x, y) = img.sample_bilinear(u, v);
            *out_mask.get_mut(x, y) = mask.sample_bilinear(u, v);
        }
    }
    Ok((out, out_mask))
}

/// A shoot scene: the true sky (`truth/sky.exr`), an optional ground, objects; paths relative
/// to `base`.
fn shoot_scene(ground: serde_json::Value, objects: serde_json::Value, base: &Path) -> Result<LoadedScene> {
    let cam = PinholeCamera::look_at(4, 4, 4.0, DVec3::new(0.0, -1.0, 1.0), DVec3::ZERO, DVec3::Z);
    let json = serde_json::json!({
        "version": 1,
        "camera": cam,
        "environment": {"path": "truth/sky.exr", "rotation_deg": 0.0, "intensity": 1.0},
        "ground": ground,
        "objects": objects,
        "render": {"spp": 1, "max_depth": MAX_DEPTH, "seed": 0, "filter": "box"}
    });
    Ok(inlay_scene::load_scene_str(&serde_json::to_string(&json)?, false, base)?)
}

pub(crate) fn scaled(img: &Image<Rgb>, k: f32) -> Image<Rgb> {
    img.map(|p| *p * k)
}

/// The ball camera's response to exposure X (code value).
fn ball_code(x: f32) -> u8 {
    let x = x.max(0.0) as f64;
    let xa = x.powf(RESPONSE_A);
    let f = xa / (xa + RESPONSE_K.powf(RESPONSE_A));
    (255.0 * f).round().clamp(0.0, 255.0) as u8
}

/// What the shoot knows that the pipeline must find.
struct Truth {
    /// The project the shoot wrote.
    project: crate::project::Project,
    camera: PinholeCamera,
}

fn rel_str(p: &Path) -> String {
    p.to_string_lossy().replace('\\', "/")
}

/// Renders the captures into `dir` and writes `project.toml`.
fn shoot(dir: &Path, a: &DemoSettings) -> Result<Truth> {
    let (w, h) = (a.width, a.width * 3 / 4);
    for sub in ["capture/board", "capture/ball_a", "capture/ball_b", "truth", "objects"] {
        std::fs::create_dir_all(dir.join(sub))
            .with_context(|| format!("{}: cannot create", dir.join(sub).display()))?;
    }
    crate::preview::write_rgb_and_picture(
        &dir.join("truth/sky.exr"),
        &sky_map(SKY_SIZE.0, SKY_SIZE.1),
        crate::preview::Look::Radiance(inlay_composite::PreviewExposure::Auto),
    )?;
    write_text(&dir.join("objects/cube.obj"), &cube_obj())?;
    let table =
        serde_json::json!({"z": 0.0, "size": GROUND_SIZE_M, "albedo": TABLE_ALBEDO, "shadow_catcher": true});
    let with_box = a.real_box != RealBox::None;
    let real_objects = if with_box {
        real::write_assets(dir)?;
        serde_json::json!([real::shoot_object()])
    } else {
        serde_json::json!([])
    };

    // Chessboard photos (before the real box is put on the table): the reference view last.
    let mut board_scene = shoot_scene(table.clone(), serde_json::json!([]), dir)?;
    let printed = std::sync::Arc::new(board_texture(TEXTURE_TEXELS, GROUND_SIZE_M));
    board_scene.ground_texture = Some(printed.clone());
    let mut board_images = Vec::new();
    for (i, v) in BOARD_VIEWS.iter().chain(std::iter::once(&REFERENCE_VIEW)).enumerate() {
        let cam = view_camera(w, h, *v);
        let (img, _) = photo(&mut board_scene, &cam, BOARD_SPP, a.seed + i as u64, a.threads)?;
        let name = if i == BOARD_VIEWS.len() {
            "capture/board/reference.png".to_string()
        } else {
            format!("capture/board/view_{i:02}.png")
        };
        inlay_io::write_rgb(&dir.join(&name), &scaled(&img, PHOTO_EXPOSURE))?;
        board_images.push(name);
    }
    let camera = view_camera(w, h, REFERENCE_VIEW);

    // The key photos of the real box, with the board still on the table.
    if with_box {
        real::shoot_key_photos(dir, a, printed, &table)?;
    }

    // The plate: the reference view, plain table, no synthetic object (the real box if any).
    let mut plate_scene = shoot_scene(table, real_objects, dir)?;
    let (plate, _) = photo(&mut plate_scene, &camera, PLATE_SPP, a.seed, a.threads)?;
    inlay_io::write_rgb(&dir.join("capture/plate.png"), &scaled(&plate, PHOTO_EXPOSURE))?;

    // The mirror ball, far from everything (no table), from two directions 90° apart.
    let ball = serde_json::json!([{"type": "sphere", "center": [0.0, 0.0, 0.0], "radius": BALL_RADIUS_M,
                                   "material": {"type": "mirror", "albedo": [1.0, 1.0, 1.0]}}]);
    let mut ball_scene = shoot_scene(serde_json::Value::Null, ball, dir)?;
    let fx = BALL_RADIUS_PX / (BALL_RADIUS_M / BALL_DISTANCE_M).asin().tan();
    let mut balls = Vec::new();
    for (k, name) in ["ball_a", "ball_b"].iter().enumerate() {
        let az = (BALL_AZIMUTH_DEG + 90.0 * k as f64).to_radians();
        let eye = BALL_DISTANCE_M * DVec3::new(az.cos(), az.sin(), 0.0);
        let cam = PinholeCamera::look_at(BALL_PHOTO_PX, BALL_PHOTO_PX, fx, eye, DVec3::ZERO, DVec3::Z);
        let (radiance, _) = photo(&mut ball_scene, &cam, BALL_SPP, a.seed + 100 + k as u64, a.threads)?;
        let mut times = String::from("# exposure times, seconds\n");
        let mut images = Vec::new();
        for (e, t) in BALL_TIMES.iter().enumerate() {
            let file = format!("exp_{e}.png");
            let codes = radiance.map(|p| {
                [ball_code(p.x * *t as f32), ball_code(p.y * *t as f32), ball_code(p.z * *t as f32)]
            });
            inlay_io::write_rgb8(&dir.join(format!("capture/{name}/{file}")), &codes)?;
            times.push_str(&format!("{file} {t}\n"));
            images.push(format!("capture/{name}/{file}"));
        }
        write_text(&dir.join(format!("capture/{name}/times.txt")), &times)?;
        balls.push((images, format!("capture/{name}/times.txt")));
    }
    let c = (BALL_PHOTO_PX as f64 - 1.0) / 2.0;

    // The project, as a value: written for the user, then run as it is.
    let albedo = TABLE_ALBEDO.map(|v| ((v as f64 * 1e6).round() / 1e6) as f32);
    let mut objects = objects(a.real_box);
    if a.real_box == RealBox::Given {
        if let Some(list) = objects.as_array_mut() {
            list.push(real::given_proxy());
        }
    }
    let objects = match toml::Value::try_from(objects)? {
        toml::Value::Array(list) => list,
        other => vec![other],
    };
    let project = crate::project::Project {
        out: "out".into(),
        plate: "capture/plate.png".into(),
        calibrate: crate::project::CalibrateCfg {
            reference: board_images.last().cloned().unwrap_or_default(),
            images: board_images,
            board: format!("{}x{}", BOARD.0, BOARD.1),
            square: SQUARE_M,
            fix_k3: true,
            zero_tangent: false,
            fix_aspect: false,
        },
        ball: balls.into_iter().map(|(images, times)| crate::project::BallCfg { images, times }).collect(),
        probe: crate::project::ProbeCfg {
            circle: format!("{c},{c},{BALL_RADIUS_PX}"),
            rotate: BALL_AZIMUTH_DEG,
            second_angle: 90.0,
            width: 256,
        },
        scene: crate::project::SceneCfg {
            ground_size: GROUND_SIZE_M,
            ground_albedo: albedo,
            objects,
            spp: a.spp.unwrap_or(DEFAULT_SPP),
            seed: a.seed,
            max_depth: MAX_DEPTH,
            exposure: "board".into(),
            board_reflectance: BOARD_LIGHT,
            local: None,
        },
        real: if matches!(a.real_box, RealBox::Found | RealBox::Hull) {
            vec![real::real_entry(a.real_box)]
        } else {
            Vec::new()
        },
    };
    project.validate()?;
    let header = format!(
        "# inlay project written by `inlay demo` (a synthetic shoot); run it with `inlay run {}`.\n\
         # Paths are relative to this folder; every artifact goes to `out`. The keys are documented\n\
         # in README.md (\"Projects\").\n",
        rel_str(dir)
    );
    project.save_with_header(dir, &header)?;
    Ok(Truth { camera, project })
}

/// Root-mean-square difference over all channels of the pixels `keep` selects.
pub(crate) fn rmse_where(a: &Image<Rgb>, b: &Image<Rgb>, keep: impl Fn(usize) -> bool) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for (i, (p, q)) in a.data.iter().zip(&b.data).enumerate() {
        if keep(i) {
            s += (*p - *q).as_dvec3().length_squared();
            n += 1;
        }
    }
    (s / (3 * n.max(1)) as f64).sqrt()
}

/// Root-mean-square difference over all pixels and channels.
pub(crate) fn rmse(a: &Image<Rgb>, b: &Image<Rgb>) -> f64 {
    rmse_where(a, b, |_| true)
}

/// Probe error: the estimated map against the truth at its pixel centres after the best
/// scale (the probe's radiance scale is arbitrary); solid-angle weighted relative RMS.
/// With `skip_sun`, directions within 3° of the sun's rim are left out.
fn probe_error(est: &Image<Rgb>, skip_sun: bool) -> (f64, f64) {
    let truth = sky_map(est.width, est.height);
    let (mut te, mut ee, mut tt) = (0.0, 0.0, 0.0);
    let (sa, se) = (SUN_AZ_EL.0.to_radians(), SUN_AZ_EL.1.to_radians());
    let sun = Vec3::new(se.cos() * sa.cos(), se.cos() * sa.sin(), se.sin());
    let cos_skip = (SUN_RADIUS_DEG + 3.0).to_radians().cos();
    let (w, h) = (est.width as f32, est.height as f32);
    let weight = |x: usize, y: usize| {
        let d = inlay_core::latlong::direction_from_st((x as f32 + 0.5) / w, (y as f32 + 0.5) / h);
        if skip_sun && d.dot(sun) > cos_skip {
            return 0.0;
        }
        ((y as f64 + 0.5) / est.height as f64 * std::f64::consts::PI).sin()
    };
    for y in 0..est.height {
        for x in 0..est.width {
            let (t, e, w) = (truth.get(x, y).as_dvec3(), est.get(x, y).as_dvec3(), weight(x, y));
            te += w * t.dot(e);
            ee += w * e.dot(e);
            tt += w * t.dot(t);
        }
    }
    let s = if ee > 0.0 { te / ee } else { 0.0 };
    let mut err = 0.0;
    for y in 0..est.height {
        for x in 0..est.width {
            let d = est.get(x, y).as_dvec3() * s - truth.get(x, y).as_dvec3();
            err += weight(x, y) * d.length_squared();
        }
    }
    ((err / tt.max(1e-30)).sqrt(), s)
}

/// Irradiance (luminance) of a surface facing +Z under a lat-long map: Σ L·cos θ·dΩ over the
/// upper hemisphere, at the pixel centres.
fn horizontal_irradiance(map: &Image<Rgb>) -> f64 {
    let (w, h) = (map.width as f64, map.height as f64);
    let d_omega = |y: usize| {
        let theta = (y as f64 + 0.5) / h * std::f64::consts::PI;
        (2.0 * std::f64::consts::PI / w) * (std::f64::consts::PI / h) * theta.sin()
    };
    let mut e = 0.0;
    for y in 0..map.height {
        let theta = (y as f64 + 0.5) / h * std::f64::consts::PI;
        if theta >= std::f64::consts::FRAC_PI_2 {
            break;
        }
        let row: f64 = (0..map.width).map(|x| inlay_core::color::luminance(*map.get(x, y)) as f64).sum();
        e += row * theta.cos() * d_omega(y);
    }
    e
}

/// The true sky above the scaled estimate (display scale ½, sRGB).
fn probe_strip(est: &Image<Rgb>, scale: f64) -> Image<Rgb> {
    let truth = sky_map(est.width, est.height);
    let (w, h) = (est.width, est.height);
    let mut out = Image::new(w, 2 * h, Rgb::ZERO);
    for y in 0..h {
        for x in 0..w {
            *out.get_mut(x, y) = *truth.get(x, y) * 0.5;
            *out.get_mut(x, y + h) = *est.get(x, y) * (0.5 * scale as f32);
        }
    }
    out
}

/// Side-by-side strip: plate | final | truth | 4×|final − truth|.
pub(crate) fn compare_strip(plate: &Image<Rgb>, fin: &Image<Rgb>, truth: &Image<Rgb>) -> Image<Rgb> {
    let (w, h) = (plate.width, plate.height);
    let mut out = Image::new(4 * w, h, Rgb::ZERO);
    for y in 0..h {
        for x in 0..w {
            let diff = (*fin.get(x, y) - *truth.get(x, y)).abs() * 4.0;
            for (k, v) in [*plate.get(x, y), *fin.get(x, y), *truth.get(x, y), diff].into_iter().enumerate() {
                *out.get_mut(k * w + x, y) = v;
            }
        }
    }
    out
}

/// Runs the still demo; returns its report (also written to `DIR/report.json`).
pub fn run(a: &DemoSettings, observer: &dyn Observer) -> Result<serde_json::Value> {
    a.validate()?;
    let spp = a.spp.unwrap_or(DEFAULT_SPP);
    let t_all = Instant::now();
    let dir = a.out.clone();
    std::fs::create_dir_all(&dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    let t0 = Instant::now();
    let truth = shoot(&dir, a)?;
    let shoot_s = t0.elapsed().as_secs_f64();
    observer.status(&format!(
        "demo: synthetic shoot written to {} in {shoot_s:.2} s",
        dir.join("capture").display()
    ));

    let run_settings =
        crate::project::RunSettings { force: false, spp: None, threads: a.threads, until: None };
    let stages = crate::project::run_project_value(&dir, &truth.project, &run_settings, observer)?;

    // Ground truth: the objects really there, true light, true lens.
    let t0 = Instant::now();
    let table =
        serde_json::json!({"z": 0.0, "size": GROUND_SIZE_M, "albedo": TABLE_ALBEDO, "shadow_catcher": true});
    let mut truth_objects = objects(a.real_box);
    if let (Some(list), true) = (truth_objects.as_array_mut(), a.real_box != RealBox::None) {
        list.push(real::shoot_object());
    }
    let mut truth_scene = shoot_scene(table, truth_objects, &dir)?;
    let (truth_img, truth_mask) = photo(&mut truth_scene, &truth.camera, PLATE_SPP, a.seed, a.threads)?;
    let truth_img = scaled(&truth_img, PHOTO_EXPOSURE);
    inlay_io::write_rgb(&dir.join("truth/truth.exr"), &truth_img)?;
    inlay_io::write_rgb(&dir.join("truth/truth.png"), &truth_img)?;
    write_text(&dir.join("truth/camera.json"), &inlay_io::to_json_pretty(&truth.camera)?)?;
    let truth_s = t0.elapsed().as_secs_f64();

    // Errors.
    let out = dir.join("out");
    let cal_text = inlay_io::read_text(&out.join("camera.json"))?;
    let cal_json: serde_json::Value = serde_json::from_str(&cal_text)?;
    let cal: PinholeCamera =
        serde_json::from_value(cal_json.clone()).context("out/camera.json: not a camera")?;
    let (f_est, f_true) = (cal.focal(), truth.camera.focal());
    let (c_est, c_true) = (cal.principal_point(), truth.camera.principal_point());
    let centre_err_mm = (cal.center_world() - truth.camera.center_world()).length() * 1e3;
    // Angle of the rotation between the calibrated and the true camera_from_world.
    let r_delta = cal.camera_from_world_rotation() * truth.camera.camera_from_world_rotation().transpose();
    let rotation_err_deg = ((r_delta.x_axis.x + r_delta.y_axis.y + r_delta.z_axis.z - 1.0) / 2.0)
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees();
    let env = inlay_io::read_rgb(&out.join("env.exr"))?;
    let (probe_rel, probe_scale) = probe_error(&env, false);
    let (probe_rel_no_sun, _) = probe_error(&env, true);
    // The exposure the insertion needs: the photos' exposure times the true sky's irradiance
    // on the table over the recovered map's (what makes the recovered light give the true
    // radiance there), against the one measured on the board.
    let true_exposure = PHOTO_EXPOSURE as f64 * horizontal_irradiance(&sky_map(env.width, env.height))
        / horizontal_irradiance(&env);
    let exposure_path = out.join("final.exposure.json");
    let exposure_text = inlay_io::read_text(&exposure_path)?;
    let exposure_json: serde_json::Value = serde_json::from_str(&exposure_text)
        .with_context(|| format!("{}: not JSON", exposure_path.display()))?;
    let est_exposure = exposure_json["scale"].as_f64().unwrap_or(f64::NAN);
    inlay_io::write_rgb(&dir.join("probe_compare.png"), &probe_strip(&env, probe_scale))?;
    let fin = inlay_io::read_rgb(&out.join("final.exr"))?;
    let plate = inlay_io::read_rgb(&dir.join("capture/plate.png"))?;
    if fin.width != truth_img.width || fin.height != truth_img.height {
        bail!(
            "out/final.exr is {}x{}, the truth {}x{}",
            fin.width,
            fin.height,
            truth_img.width,
            truth_img.height
        );
    }
    let final_rmse = rmse(&fin, &truth_img);
    let plate_rmse = rmse(&plate, &truth_img);
    // Pixels the objects cover (mask > ½) and pixels they do not touch at all.
    let covered = |i: usize| truth_mask.data[i].x > 0.5;
    let uncovered = |i: usize| truth_mask.data[i].x <= 0.0;
    let final_objects = rmse_where(&fin, &truth_img, covered);
    let final_rest = rmse_where(&fin, &truth_img, uncovered);
    let plate_rest = rmse_where(&plate, &truth_img, uncovered);
    inlay_io::write_rgb(&dir.join("compare.png"), &compare_strip(&plate, &fin, &truth_img))?;
    let mut real_report = serde_json::json!({"variant": REAL_BOX_NAMES.name_of(a.real_box)});
    if a.real_box != RealBox::None {
        let region = real::region(&truth.camera);
        let inside = |i: usize| region[i];
        real_report["region_pixels"] = region.iter().filter(|r| **r).count().into();
        real_report["rmse_region"] = rmse_where(&fin, &truth_img, inside).into();
        real_report["plate_rmse_region"] = rmse_where(&plate, &truth_img, inside).into();
        observer.status(&format!(
            "demo: around the real box and the mirror ball ({} pixels) final vs truth RMSE {:.5} (plate alone {:.5})",
            real_report["region_pixels"],
            real_report["rmse_region"].as_f64().unwrap_or(f64::NAN),
            real_report["plate_rmse_region"].as_f64().unwrap_or(f64::NAN)
        ));
    }
    if a.real_box == RealBox::Found {
        real_report["found"] = real::pose_error(&dir)?;
        observer.status(&format!(
            "demo: the real box found {:.1} mm and {:.2}° (yaw) from where it stands",
            real_report["found"]["translation_error_mm"].as_f64().unwrap_or(f64::NAN),
            real_report["found"]["yaw_error_deg"].as_f64().unwrap_or(f64::NAN)
        ));
    }
    if a.real_box == RealBox::Hull {
        real_report["hull"] = real::hull_error(&dir)?;
        observer.status(&format!(
            "demo: the real box's visual hull holds {:.3} times its volume",
            real_report["hull"]["volume_over_box"].as_f64().unwrap_or(f64::NAN)
        ));
    }
    let total_s = t_all.elapsed().as_secs_f64();
    let report = serde_json::json!({
        "size": [truth_img.width, truth_img.height],
        "spp": spp,
        "seed": a.seed,
        "calibration": {
            "rms_px": cal_json["rms_px"],
            "fx": f_est.x, "fy": f_est.y, "cx": c_est.x, "cy": c_est.y,
            "fx_true": f_true.x, "fy_true": f_true.y, "cx_true": c_true.x, "cy_true": c_true.y,
            "focal_rel_error": ((f_est.x - f_true.x).abs() / f_true.x).max((f_est.y - f_true.y).abs() / f_true.y),
            "principal_error_px": (c_est - c_true).length(),
            "dist": cal.dist.0, "dist_true": LENS,
            "camera_centre_error_mm": centre_err_mm,
            "camera_rotation_error_deg": rotation_err_deg,
        },
        "probe": {"relative_rmse": probe_rel, "relative_rmse_without_sun": probe_rel_no_sun, "scale_to_truth": probe_scale},
        "exposure": {
            "method": "board", "estimated": est_exposure, "true": true_exposure,
            "relative_error": (est_exposure - true_exposure) / true_exposure,
            "white_squares": exposure_json["white_squares"], "spread_relative": exposure_json["spread_relative"],
            "photo_exposure": PHOTO_EXPOSURE, "board_reflectance": BOARD_LIGHT,
            "true_definition": "photo exposure × irradiance of a horizontal surface under the true sky / under the recovered env.exr"
        },
        "final": {
            "rmse": final_rmse, "plate_rmse": plate_rmse, "ratio": final_rmse / plate_rmse.max(1e-30),
            "rmse_object_pixels": final_objects, "rmse_non_object_pixels": final_rest,
            "plate_rmse_non_object_pixels": plate_rest,
        },
        "real_box": real_report,
        "stages": stages,
        "timings_s": {"shoot": shoot_s, "truth": truth_s, "total": total_s},
        "outputs": {
            "final": "out/final.png", "truth": "truth/truth.png", "compare": "compare.png",
            "contact_sheet": "out/passes/contact_sheet.png"
        }
    });
    write_text(&dir.join("report.json"), &inlay_io::to_json_pretty(&report)?)?;
    observer.status(&format!(
        "demo: calibration rms {:.3} px, fx {:.2} (true {:.2}, {:.2} %), principal point off by {:.2} px, reference pose off by {:.1} mm and {:.3}°",
        cal_json["rms_px"].as_f64().unwrap_or(f64::NAN),
        f_est.x,
        f_true.x,
        100.0 * (f_est.x - f_true.x).abs() / f_true.x,
        (c_est - c_true).length(),
        centre_err_mm,
        rotation_err_deg
    ));
    observer.status(&format!(
        "demo: probe relative RMSE {:.2} % against the true sky ({:.2} % away from the sun's rim; scale {probe_scale:.4})",
        100.0 * probe_rel,
        100.0 * probe_rel_no_sun
    ));
    observer.status(&format!(
        "demo: exposure from the board's white squares {est_exposure:.4} (true {true_exposure:.4}, {:+.2} %; {} squares)",
        100.0 * (est_exposure - true_exposure) / true_exposure,
        exposure_json["white_squares"]
    ));
    observer.status(&format!(
        "demo: final vs truth RMSE {final_rmse:.5} (plate alone {plate_rmse:.5}, ratio {:.3}); object pixels {final_objects:.5}, elsewhere {final_rest:.5} (plate alone {plate_rest:.5}); {total_s:.1} s total",
        final_rmse / plate_rmse.max(1e-30),
    ));
    observer.status(&format!(
        "demo: wrote {} (plate | final | truth | 4×|final − truth|), {}, {}",
        dir.join("compare.png").display(),
        out.join("final.png").display(),
        dir.join("report.json").display()
    ));
    Ok(report)
}

#[cfg(test)]
mod tests {
    /// The objects the still demo puts in its project fit the (strict) scene schema.
    #[test]
    fn the_demo_objects_fit_the_schema() {
        let objects: Vec<inlay_scene::ObjectSpec> =
            serde_json::from_value(super::objects(super::RealBox::None)).expect("objects");
        assert_eq!(objects.len(), 2);
        let with_box: Vec<inlay_scene::ObjectSpec> =
            serde_json::from_value(super::objects(super::RealBox::Found)).expect("objects");
        assert_eq!(with_box.len(), 3);
        let proxy: inlay_scene::ObjectSpec = serde_json::from_value(super::real::given_proxy()).unwrap();
        assert!(proxy.proxy);
    }
}
