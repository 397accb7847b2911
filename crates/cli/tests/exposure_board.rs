//! `inlay insert --exposure board`: the exposure scale measured on the chessboard's white
//! squares in the reference view recovers a known factor, through a linear and an 8-bit
//! reference; bad references are one clear error.
//!
//! Self-contained: the reference view is rendered by `inlay render` under a known lat-long
//! map (a sky gradient and a sun) with a real sphere standing on the board (a proxy in the
//! insertion scene, so its shadow and occlusion are predicted), then scaled by the known
//! exposure.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use inlay_core::glam::DVec3;
use inlay_core::{Image, PinholeCamera, Rgb};

/// The known exposure factor between the renders and the photos.
const EXPOSURE: f32 = 0.37;
/// The board: inner corners and square side; white and dark reflectance; the table's.
const COLS: usize = 9;
const ROWS: usize = 6;
const SQUARE_M: f64 = 0.03;
const WHITE: f32 = 0.85;
const DARK: f32 = 0.04;
const TABLE: f32 = 0.45;
/// The ground square (metres) and its texture's texels per side.
const GROUND_M: f64 = 1.2;
const TEXELS: usize = 1600;
/// The real sphere standing on the board's far corner (a proxy when inserting).
const PROXY: ([f64; 3], f64) = ([0.255, -0.17, 0.035], 0.035);
/// Measured 2026-12-12: linear −0.15 %, 8-bit −0.15 % (32 white squares, spread 0.8 %);
/// the bound is the one the issue asks for.
const MAX_REL_ERROR: f64 = 0.01;

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("inlay_exposure_board_{}_{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

fn inlay(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_inlay")).args(args).output().expect("run inlay")
}

fn ok(o: &Output) -> String {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn s(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}

/// The reference camera: 0.7 m from the board's middle, 40° up.
fn camera() -> PinholeCamera {
    let target = DVec3::new(0.12, -0.075, 0.0);
    let (az, el) = ((-60f64).to_radians(), 40f64.to_radians());
    let eye = target + 0.7 * DVec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
    PinholeCamera::look_at(320, 240, 300.0, eye, target, DVec3::Z)
}

/// A sky: blue gradient, a warm sun 50° up at azimuth 120°, a dim floor.
fn sky(w: usize, h: usize) -> Image<Rgb> {
    let sun = {
        let (a, e) = (120f32.to_radians(), 50f32.to_radians());
        inlay_core::glam::Vec3::new(e.cos() * a.cos(), e.cos() * a.sin(), e.sin())
    };
    let mut img = Image::new(w, h, Rgb::ZERO);
    for y in 0..h {
        for x in 0..w {
            let d = inlay_core::latlong::direction_from_st(
                (x as f32 + 0.5) / w as f32,
                (y as f32 + 0.5) / h as f32,
            );
            let mut c = if d.z > 0.0 {
                Rgb::new(0.9, 0.95, 1.0) * (1.0 - d.z) + Rgb::new(0.3, 0.45, 0.9) * d.z
            } else {
                Rgb::splat(0.2)
            };
            if d.dot(sun) > 10f32.to_radians().cos() {
                c += Rgb::new(12.0, 11.0, 9.0);
            }
            *img.get_mut(x, y) = c;
        }
    }
    img
}

/// The table with the printed board (CONVENTIONS.md: corner (i, j) at (i·s, −j·s), the square
/// between corners 0, 1, cols, cols + 1 dark), row 0 at +Y, 2×2 samples a texel.
fn board_texture() -> Image<Rgb> {
    let albedo = |x: f64, y: f64| {
        let (u, v) = (x / SQUARE_M, -y / SQUARE_M);
        let inside = |m: f64| u >= -1.0 - m && u < COLS as f64 + m && v >= -1.0 - m && v < ROWS as f64 + m;
        if !inside(0.5) {
            TABLE
        } else if !inside(0.0) || (u.floor() as i64 + v.floor() as i64).rem_euclid(2) == 1 {
            WHITE
        } else {
            DARK
        }
    };
    let n = TEXELS;
    let mut img = Image::new(n, n, Rgb::ZERO);
    for row in 0..n {
        for col in 0..n {
            let mut a = 0.0;
            for (dx, dy) in [(0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)] {
                let x = (col as f64 + dx) / n as f64 * GROUND_M - GROUND_M / 2.0;
                let y = GROUND_M / 2.0 - (row as f64 + dy) / n as f64 * GROUND_M;
                a += albedo(x, y) / 4.0;
            }
            *img.get_mut(col, row) = Rgb::splat(a);
        }
    }
    img
}

fn sphere(proxy: bool) -> serde_json::Value {
    serde_json::json!({"type": "sphere", "center": PROXY.0, "radius": PROXY.1, "proxy": proxy,
                       "material": {"type": "diffuse", "albedo": [0.6, 0.3, 0.2]}})
}

/// Writes the sky, the reference view (rendered, scaled by EXPOSURE; `ref.exr` and an 8-bit
/// `ref.png`) and the insertion scene into `dir`.
fn setup(dir: &Path) {
    inlay_io::write_rgb(&dir.join("sky.exr"), &sky(128, 64)).unwrap();
    inlay_io::write_rgb(&dir.join("board.exr"), &board_texture()).unwrap();
    let cam = serde_json::to_value(camera()).unwrap();
    let env = serde_json::json!({"path": "sky.exr"});
    let shoot = serde_json::json!({
        "camera": cam, "environment": env,
        "ground": {"size": GROUND_M, "albedo": [1.0, 1.0, 1.0], "texture": "board.exr"},
        "objects": [sphere(false)],
        "render": {"spp": 32, "max_depth": 4, "seed": 11}
    });
    std::fs::write(dir.join("shoot.json"), shoot.to_string()).unwrap();
    ok(&inlay(&["render", &s(&dir.join("shoot.json")), "--out", &s(&dir.join("raw.exr"))]));
    let raw = inlay_io::read_rgb(&dir.join("raw.exr")).unwrap();
    let reference = raw.map(|c| *c * EXPOSURE);
    inlay_io::write_rgb(&dir.join("ref.exr"), &reference).unwrap();
    inlay_io::write_rgb(&dir.join("ref.png"), &reference).unwrap();
    // The insertion: a plain table, the sphere as a proxy, a synthetic ball beside it.
    let scene = serde_json::json!({
        "camera": cam, "environment": env,
        "ground": {"size": GROUND_M, "albedo": [TABLE, TABLE, TABLE]},
        "objects": [sphere(true), {"type": "sphere", "center": [0.1, -0.05, 0.03], "radius": 0.03,
                    "material": {"type": "diffuse", "albedo": [0.2, 0.5, 0.8]}}],
        "render": {"spp": 8, "max_depth": 4, "seed": 3}
    });
    std::fs::write(dir.join("scene.json"), scene.to_string()).unwrap();
}

/// `inlay insert --exposure board` with `reference` into `out` (the reference view doubles as
/// the plate: only the scale matters here).
fn insert_board(dir: &Path, reference: &str, out: &Path) -> Output {
    let board = format!("{COLS}x{ROWS}");
    let (square, white) = (SQUARE_M.to_string(), WHITE.to_string());
    let (scene, plate, out, reference) =
        (s(&dir.join("scene.json")), s(&dir.join("ref.exr")), s(out), s(&dir.join(reference)));
    inlay(&[
        "insert",
        &scene,
        "--background",
        &plate,
        "--out",
        &out,
        "--exposure",
        "board",
        "--reference",
        &reference,
        "--board",
        &board,
        "--square",
        &square,
        "--reflectance",
        &white,
        "--json",
    ])
}

/// Runs the board estimate with `reference`; returns (scale, record).
fn board_scale(dir: &Path, reference: &str) -> (f64, serde_json::Value) {
    let out = dir.join(format!("final_{}.exr", reference.replace('.', "_")));
    let stdout = ok(&insert_board(dir, reference, &out));
    let summary: serde_json::Value = serde_json::from_str(stdout.trim()).expect("--json summary");
    let record_path =
        out.with_file_name(format!("{}.exposure.json", out.file_stem().unwrap().to_string_lossy()));
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&record_path).expect("exposure record")).unwrap();
    let scale = summary["exposure_scale"].as_f64().unwrap();
    assert_eq!(record["scale"].as_f64().unwrap() as f32, scale as f32, "record and summary disagree");
    (scale, record)
}

#[test]
fn board_exposure_recovers_a_known_factor_and_rejects_bad_references() {
    let dir = temp_dir("known");
    setup(&dir);
    for reference in ["ref.exr", "ref.png"] {
        let (scale, record) = board_scale(&dir, reference);
        let rel = (scale - EXPOSURE as f64) / EXPOSURE as f64;
        println!(
            "{reference}: scale {scale:.5} (true {EXPOSURE}, {:+.3} %), {} white squares, spread {:.3} %, {} occluded",
            100.0 * rel,
            record["white_squares"],
            100.0 * record["spread_relative"].as_f64().unwrap(),
            record["rejected"]["occluded"]
        );
        assert!(rel.abs() < MAX_REL_ERROR, "{reference}: scale {scale} vs {EXPOSURE}");
        assert!(record["white_squares"].as_u64().unwrap() >= 20, "{record}");
        // The proxy stands on the board: the squares it covers are left out.
        assert!(record["rejected"]["occluded"].as_u64().unwrap() >= 1, "{record}");
    }

    // A reference of the wrong size: one line, exit 2, nothing written.
    let small = Image::new(160, 120, Rgb::splat(0.3));
    inlay_io::write_rgb(&dir.join("small.exr"), &small).unwrap();
    // A reference without the board (the plain table, the plate).
    let plate_scene =
        std::fs::read_to_string(dir.join("shoot.json")).unwrap().replace("\"board.exr\"", "null");
    std::fs::write(dir.join("plain.json"), plate_scene).unwrap();
    ok(&inlay(&["render", &s(&dir.join("plain.json")), "--out", &s(&dir.join("plain.exr")), "--spp", "4"]));
    for (reference, says) in
        [("small.exr", "160x120"), ("plain.exr", "chessboard not found"), ("missing.exr", "missing.exr")]
    {
        let out = dir.join("bad.exr");
        let o = insert_board(&dir, reference, &out);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{reference}: {err}");
        let last = err.trim().lines().last().unwrap_or_default();
        assert!(last.starts_with("error:") && last.contains(says), "{reference}: {err}");
        assert!(!out.exists(), "{reference}: a final was written");
    }
    // Missing flags are reported before any rendering.
    let o = inlay(&[
        "insert",
        &s(&dir.join("scene.json")),
        "--out",
        &s(&dir.join("x.exr")),
        "--exposure",
        "board",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--reference"));
    let _ = std::fs::remove_dir_all(&dir);
}
