//! A stereo fixture rendered by inlay: a table (the ground, a multi-octave noise albedo) with
//! a textured box and a textured sphere, seen by two cameras 10 cm apart; the depth pass of
//! the rectified cameras is the truth.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use glam::DVec3;
use inlay_core::{Image, PinholeCamera, Rgb};
use inlay_render::{render, RenderOptions, RenderScene, Visibility};

/// The box: centre of its footprint (x, y), half sizes, yaw.
pub const BOX_CENTER: [f64; 2] = [0.11, 0.06];
/// Half sizes of the box, metres (x, y, z; it stands on Z = 0).
pub const BOX_HALF: [f64; 3] = [0.06, 0.05, 0.05];
/// Yaw of the box, degrees.
pub const BOX_YAW_DEG: f64 = 25.0;
/// The sphere's centre, metres.
pub const SPHERE_CENTER: [f64; 3] = [-0.12, 0.1, 0.075];
/// The sphere's radius, metres.
pub const SPHERE_RADIUS: f64 = 0.075;

/// OBJ text of a UV sphere (`seg` around, `seg / 2` from pole to pole).
fn sphere_obj(seg: usize) -> String {
    let rings = seg / 2;
    let c = DVec3::from_array(SPHERE_CENTER);
    let mut text = String::new();
    for j in 0..=rings {
        let theta = std::f64::consts::PI * j as f64 / rings as f64;
        for i in 0..=seg {
            let phi = std::f64::consts::TAU * i as f64 / seg as f64;
            let n = DVec3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos());
            let p = c + n * SPHERE_RADIUS;
            text.push_str(&format!(
                "v {} {} {}\nvt {} {}\n",
                p.x,
                p.y,
                p.z,
                2.0 * i as f64 / seg as f64,
                j as f64 / rings as f64
            ));
        }
    }
    let idx = |i: usize, j: usize| j * (seg + 1) + i + 1;
    for j in 0..rings {
        for i in 0..seg {
            let (a, b, c2, d) = (idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1));
            text.push_str(&format!("f {a}/{a} {c2}/{c2} {b}/{b}\nf {a}/{a} {d}/{d} {c2}/{c2}\n"));
        }
    }
    text
}

/// The fixture's folder (scene assets) under the target dir.
pub fn fixture_dir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/test-out/stereo").join(name);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Writes the scene's assets into `dir` (textures and meshes) and returns the scene JSON
/// without its camera.
pub fn write_assets(dir: &Path) -> serde_json::Value {
    inlay_io::write_rgb(&dir.join("ground.png"), &inlay_core::pattern::noise_texture(1024, 1)).unwrap();
    inlay_io::write_rgb(&dir.join("box.png"), &inlay_core::pattern::noise_texture(128, 2)).unwrap();
    inlay_io::write_rgb(&dir.join("sphere.png"), &inlay_core::pattern::noise_texture(256, 3)).unwrap();
    std::fs::write(dir.join("box.obj"), inlay_core::pattern::box_obj(BOX_HALF)).unwrap();
    std::fs::write(dir.join("sphere.obj"), sphere_obj(96)).unwrap();
    serde_json::json!({
        "environment": {"radiance": [1.0, 1.0, 1.0]},
        "ground": {"z": 0.0, "size": 2.0, "albedo": [0.5, 0.5, 0.5], "texture": "ground.png", "shadow_catcher": false},
        "objects": [
            {"type": "mesh", "path": "box.obj", "two_sided": true,
             "transform": {"translate": [BOX_CENTER[0], BOX_CENTER[1], 0.0], "rotate_deg": [0.0, 0.0, BOX_YAW_DEG]},
             "material": {"type": "diffuse", "texture": "box.png"}},
            {"type": "mesh", "path": "sphere.obj", "two_sided": true,
             "material": {"type": "diffuse", "texture": "sphere.png"}}
        ],
        "render": {"spp": 4, "max_depth": 1, "seed": 0}
    })
}

/// The albedo pass (the "photo": noise-free, the surfaces' own texture) and the depth pass of
/// `camera`.
pub fn render_view(
    dir: &Path,
    scene: &serde_json::Value,
    camera: &PinholeCamera,
    spp: u32,
) -> (Image<Rgb>, Vec<f32>) {
    let mut s = scene.clone();
    s["camera"] = serde_json::to_value(camera).unwrap();
    let loaded = inlay_scene::load_scene_str(&s.to_string(), false, dir).unwrap_or_else(|e| panic!("{e}"));
    let rs = RenderScene::build(&loaded, Visibility::All);
    let passes = render(&rs, &RenderOptions { spp, ..Default::default() }).unwrap();
    let img = Image { width: passes.width, height: passes.height, data: passes.albedo.clone() };
    (img, passes.depth)
}

/// The two cameras: `width`×`height`, focal `fx`, 10 cm apart, looking at the table from
/// about 0.9 m.
pub fn cameras(width: u32, height: u32, fx: f64) -> (PinholeCamera, PinholeCamera) {
    let target = DVec3::new(0.0, 0.05, 0.04);
    let left = PinholeCamera::look_at(width, height, fx, DVec3::new(-0.05, -0.75, 0.5), target, DVec3::Z);
    let right = PinholeCamera::look_at(width, height, fx, DVec3::new(0.05, -0.74, 0.51), target, DVec3::Z);
    (left, right)
}

/// Distance from `p` to the nearest true surface (ground, box, sphere), metres.
pub fn surface_distance(p: DVec3) -> f64 {
    let ground = p.z.abs();
    let sphere = ((p - DVec3::from_array(SPHERE_CENTER)).length() - SPHERE_RADIUS).abs();
    // The box in its own frame.
    let (s, c) = BOX_YAW_DEG.to_radians().sin_cos();
    let (dx, dy) = (p.x - BOX_CENTER[0], p.y - BOX_CENTER[1]);
    let q = DVec3::new(c * dx + s * dy, -s * dx + c * dy, p.z - BOX_HALF[2]);
    let h = DVec3::from_array(BOX_HALF);
    let d = q.abs() - h;
    let outside = d.max(DVec3::ZERO).length();
    let inside = d.max_element().min(0.0);
    let boxd = (outside + inside).abs();
    ground.min(sphere).min(boxd)
}

/// A chessboard lying on the table in front of the objects: `cols`×`rows` inner corners,
/// squares of `square` m, inner corner (0, 0) at world `origin` (x, y), board X along world X
/// and board Y along world Y (inlay's board convention: corner (i, j) at (i·s, −j·s, 0)), a
/// one-square white margin.
#[derive(Clone, Copy, Debug)]
pub struct TableBoard {
    /// Inner corners along a row.
    pub cols: usize,
    /// Inner corners along a column.
    pub rows: usize,
    /// Square side, metres.
    pub square: f64,
    /// World (x, y) of inner corner (0, 0).
    pub origin: [f64; 2],
}

/// The fixture's board.
pub const BOARD: TableBoard = TableBoard { cols: 7, rows: 5, square: 0.025, origin: [-0.23, -0.13] };

/// Like [`write_assets`], with [`BOARD`] printed into the table's texture.
pub fn write_assets_with_board(dir: &Path) -> serde_json::Value {
    let scene = write_assets(dir);
    let n = 2048usize;
    let half = 1.0f64; // the ground is 2 m wide
    let mut tex = inlay_core::pattern::noise_texture(n, 1);
    let b = BOARD;
    let s = b.square;
    for row in 0..n {
        for col in 0..n {
            let x = (col as f64 + 0.5) / n as f64 * 2.0 * half - half - b.origin[0];
            let y = half - (row as f64 + 0.5) / n as f64 * 2.0 * half - b.origin[1];
            // Board coordinates: squares i = floor(x/s), j = floor(−y/s), −1 ..= cols−1.
            let (i, j) = ((x / s).floor() as i64, (-y / s).floor() as i64);
            let on_board = (-1..b.cols as i64).contains(&i) && (-1..b.rows as i64).contains(&j);
            let on_margin = (-2..=b.cols as i64).contains(&i) && (-2..=b.rows as i64).contains(&j);
            if on_board {
                let v = if (i + j).rem_euclid(2) == 0 { 0.08 } else { 0.85 };
                tex.data[row * n + col] = Rgb::splat(v);
            } else if on_margin {
                tex.data[row * n + col] = Rgb::splat(0.85);
            }
        }
    }
    inlay_io::write_rgb(&dir.join("ground.png"), &tex).unwrap();
    scene
}
