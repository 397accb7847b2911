//! A stereo fixture rendered by inlay: a table (the ground, a multi-octave noise albedo) with
//! a textured box, a textured sphere and the textured Stanford bunny (when the shared data is
//! present), seen by two cameras 10 cm apart; the depth pass of the rectified cameras is the
//! truth.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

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

/// The bunny: centre of its footprint (x, y), metres.
pub const BUNNY_CENTER: [f64; 2] = [0.28, -0.04];
/// The bunny's height, metres (it stands on Z = 0).
pub const BUNNY_HEIGHT: f64 = 0.14;
/// Yaw of the bunny, degrees.
pub const BUNNY_YAW_DEG: f64 = -60.0;
/// Metres of the bunny's surface per tile of its texture (planar UVs).
const BUNNY_TILE_M: f64 = 0.08;
/// Cell size of the bunny's triangle grid, metres.
const BUNNY_CELL_M: f64 = 0.005;
/// Farthest distance [`bunny_distance`] resolves, metres (beyond, it answers this).
pub const BUNNY_REACH_M: f64 = 0.03;

/// The bunny placed in the scene (world frame, metres) with a uniform grid over its triangles
/// for nearest-triangle queries.
pub struct Bunny {
    /// Vertex positions.
    pub positions: Vec<DVec3>,
    /// Triangles as vertex indices.
    pub triangles: Vec<[u32; 3]>,
    lo: DVec3,
    dims: [usize; 3],
    /// Per cell, the triangles whose bounds (grown by a cell) touch it.
    cells: Vec<Vec<u32>>,
}

/// The bunny, loaded once (`data/meshes/stanford_bunny/bun_zipper.ply` of the shared data,
/// Y up in the file: turned Z up, scaled to [`BUNNY_HEIGHT`], yawed, standing on the table at
/// [`BUNNY_CENTER`]), or why it is absent.
pub fn bunny() -> Result<&'static Bunny, String> {
    static B: OnceLock<Result<Bunny, String>> = OnceLock::new();
    B.get_or_init(|| {
        let path = inlay_testkit::shared::shared_path("data/meshes/stanford_bunny/bun_zipper.ply")?;
        let file = inlay_io::load_mesh(&path).map_err(|e| e.to_string())?;
        let mut raw = Vec::new();
        let mut triangles = Vec::new();
        for m in &file.meshes {
            let base = raw.len() as u32;
            // Y up in the file: (x, y, z) -> (x, -z, y) is +90° about X, Z up.
            raw.extend(m.positions.iter().map(|p| DVec3::new(p[0] as f64, -(p[2] as f64), p[1] as f64)));
            triangles.extend(m.indices.iter().map(|t| t.map(|i| i + base)));
        }
        let (lo, hi) = bounds(&raw);
        let scale = BUNNY_HEIGHT / (hi.z - lo.z);
        let foot = DVec3::new((lo.x + hi.x) / 2.0, (lo.y + hi.y) / 2.0, lo.z);
        let (sn, cs) = BUNNY_YAW_DEG.to_radians().sin_cos();
        let positions: Vec<DVec3> = raw
            .iter()
            .map(|&p| {
                let q = (p - foot) * scale;
                DVec3::new(cs * q.x - sn * q.y + BUNNY_CENTER[0], sn * q.x + cs * q.y + BUNNY_CENTER[1], q.z)
            })
            .collect();
        Ok(Bunny::new(positions, triangles))
    })
    .as_ref()
    .map_err(|e| e.clone())
}

fn bounds(p: &[DVec3]) -> (DVec3, DVec3) {
    p.iter().fold((DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)), |(lo, hi), &q| {
        (lo.min(q), hi.max(q))
    })
}

impl Bunny {
    fn new(positions: Vec<DVec3>, triangles: Vec<[u32; 3]>) -> Self {
        let (lo, hi) = bounds(&positions);
        let lo = lo - DVec3::splat(BUNNY_CELL_M);
        let ext = hi + DVec3::splat(BUNNY_CELL_M) - lo;
        let dims = [0, 1, 2].map(|a| ((ext[a] / BUNNY_CELL_M).ceil() as usize).max(1));
        let mut cells = vec![Vec::new(); dims[0] * dims[1] * dims[2]];
        for (k, t) in triangles.iter().enumerate() {
            let (a, b) = bounds(&t.map(|i| positions[i as usize]));
            let (ca, cb) = (cell_of(lo, dims, a), cell_of(lo, dims, b));
            for z in ca[2]..=cb[2] {
                for y in ca[1]..=cb[1] {
                    for x in ca[0]..=cb[0] {
                        cells[(z * dims[1] + y) * dims[0] + x].push(k as u32);
                    }
                }
            }
        }
        Self { positions, triangles, lo, dims, cells }
    }

    /// Distance from `p` to the nearest triangle (exact up to [`BUNNY_REACH_M`]; farther
    /// points get that value).
    pub fn distance(&self, p: DVec3) -> f64 {
        self.distance_within(p, BUNNY_REACH_M)
    }

    /// The smaller of `bound` and the distance from `p` to the nearest triangle: the
    /// triangles of the grid cells around `p`, nearest rings of cells first, stopping once a
    /// ring lies beyond the best distance so far.
    pub fn distance_within(&self, p: DVec3, bound: f64) -> f64 {
        let hi = self.lo
            + DVec3::new(self.dims[0] as f64, self.dims[1] as f64, self.dims[2] as f64) * BUNNY_CELL_M;
        if (p - p.clamp(self.lo, hi)).length() >= bound {
            return bound;
        }
        let c = (p - self.lo) / BUNNY_CELL_M;
        let reach = (bound / BUNNY_CELL_M).ceil() as i64 + 1;
        let ci = [c.x.floor() as i64, c.y.floor() as i64, c.z.floor() as i64];
        let mut best = bound;
        for ring in 0..=reach {
            // Every cell of this ring is at least (ring − 1) cells from p.
            if (ring - 1) as f64 * BUNNY_CELL_M > best {
                break;
            }
            for dz in -ring..=ring {
                for dy in -ring..=ring {
                    for dx in -ring..=ring {
                        if dx.abs().max(dy.abs()).max(dz.abs()) != ring {
                            continue;
                        }
                        let (x, y, z) = (ci[0] + dx, ci[1] + dy, ci[2] + dz);
                        if x < 0
                            || y < 0
                            || z < 0
                            || x >= self.dims[0] as i64
                            || y >= self.dims[1] as i64
                            || z >= self.dims[2] as i64
                        {
                            continue;
                        }
                        let cell =
                            &self.cells[(z as usize * self.dims[1] + y as usize) * self.dims[0] + x as usize];
                        for &k in cell {
                            let t = self.triangles[k as usize].map(|i| self.positions[i as usize]);
                            best = best.min((closest_on_triangle(p, t) - p).length());
                        }
                    }
                }
            }
        }
        best
    }

    /// OBJ text of the bunny with planar UVs: each face projected along the axis its normal
    /// is closest to, [`BUNNY_TILE_M`] per texture tile.
    pub fn obj(&self) -> String {
        let mut text = String::from("# the Stanford bunny, planar UVs\n");
        for p in &self.positions {
            text.push_str(&format!("v {} {} {}\n", p.x, p.y, p.z));
        }
        // Three UVs per vertex, one per projection axis.
        for p in &self.positions {
            let u = *p / BUNNY_TILE_M;
            text.push_str(&format!("vt {} {}\nvt {} {}\nvt {} {}\n", u.y, u.z, u.x, u.z, u.x, u.y));
        }
        for t in &self.triangles {
            let [a, b, c] = t.map(|i| self.positions[i as usize]);
            let n = (b - a).cross(c - a).abs();
            let axis = if n.x >= n.y && n.x >= n.z {
                0
            } else if n.y >= n.z {
                1
            } else {
                2
            };
            let f = t.map(|i| (i + 1, 3 * i + axis + 1));
            text.push_str(&format!("f {}/{} {}/{} {}/{}\n", f[0].0, f[0].1, f[1].0, f[1].1, f[2].0, f[2].1));
        }
        text
    }
}

fn cell_of(lo: DVec3, dims: [usize; 3], p: DVec3) -> [usize; 3] {
    let c = (p - lo) / BUNNY_CELL_M;
    [0, 1, 2].map(|a| (c[a].floor().max(0.0) as usize).min(dims[a] - 1))
}

/// The point of triangle `t` nearest to `p` (Ericson 2005, "Real-Time Collision Detection"
/// 5.1.5: the Voronoi regions of vertices, edges and face).
pub fn closest_on_triangle(p: DVec3, t: [DVec3; 3]) -> DVec3 {
    let [a, b, c] = t;
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}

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
    let mut scene = serde_json::json!({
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
    });
    match bunny() {
        Ok(b) => {
            inlay_io::write_rgb(&dir.join("bunny.png"), &inlay_core::pattern::noise_texture(256, 4)).unwrap();
            std::fs::write(dir.join("bunny.obj"), b.obj()).unwrap();
            scene["objects"].as_array_mut().unwrap().push(serde_json::json!(
                {"type": "mesh", "path": "bunny.obj", "two_sided": true,
                 "material": {"type": "diffuse", "texture": "bunny.png"}}));
        }
        Err(why) => println!("skipped: the bunny in the stereo fixture (box and sphere only): {why}"),
    }
    scene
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

/// Distance from `p` to the nearest true surface (ground, box, sphere, and the bunny when it
/// is in the fixture), metres.
pub fn surface_distance(p: DVec3) -> f64 {
    let d = primitive_distance(p);
    match bunny() {
        Ok(b) => b.distance_within(p, d.min(BUNNY_REACH_M)).min(d),
        Err(_) => d,
    }
}

/// Distance from `p` to the nearest of the ground, the box and the sphere, metres.
pub fn primitive_distance(p: DVec3) -> f64 {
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
