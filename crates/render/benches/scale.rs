//! How render time and memory scale: bunny_sky with its bunny replaced by a sphere of T
//! triangles (a latitude–longitude tessellation of the bunny's bounding sphere), or at
//! another image size. One case a process, so that its peak resident memory is its own:
//!
//! ```text
//! cargo bench -p inlay-render --bench scale -- --triangles 1000000 [--spp 16] [--width 640 --height 480]
//! ```
//!
//! Prints one JSON line: triangles, pixels, spp, build and render seconds, seconds per
//! million samples, and the peak resident memory (VmHWM) before the mesh is made and at the
//! end. `benches/scale.sh` runs the series.

use std::time::Instant;

use glam::Vec3;
use inlay_render::{render, RenderOptions, RenderScene, Visibility};

fn vm_hwm_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse::<u64>().ok().map(|kb| kb * 1024)
}

/// A sphere of about `triangles` triangles: `rings` × `segments` quads, two triangles each
/// (the pole rows' are thin but whole).
fn sphere(centre: Vec3, radius: f32, triangles: usize) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let rings = ((triangles as f64 / 4.0).sqrt().round() as usize).max(2);
    let segments = (triangles / (2 * rings)).max(3);
    let mut positions = Vec::with_capacity((rings + 1) * segments);
    for r in 0..=rings {
        let theta = std::f32::consts::PI * r as f32 / rings as f32;
        for s in 0..segments {
            let phi = std::f32::consts::TAU * s as f32 / segments as f32;
            positions.push(
                centre + radius * Vec3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos()),
            );
        }
    }
    let mut indices = Vec::with_capacity(2 * rings * segments);
    for r in 0..rings {
        for s in 0..segments {
            let s1 = (s + 1) % segments;
            let (a, b) = ((r * segments + s) as u32, (r * segments + s1) as u32);
            let (c, d) = (((r + 1) * segments + s) as u32, ((r + 1) * segments + s1) as u32);
            indices.push([a, c, b]);
            indices.push([b, c, d]);
        }
    }
    (positions, indices)
}

fn main() {
    let mut triangles: Option<usize> = None;
    let (mut spp, mut size) = (16u32, None::<(u32, u32)>);
    let mut it = std::env::args().skip(1);
    let fail = |m: &str| -> ! {
        eprintln!("scale bench: {m}");
        std::process::exit(2)
    };
    while let Some(a) = it.next() {
        let mut num = |what: &str| -> u64 {
            it.next().and_then(|v| v.parse().ok()).unwrap_or_else(|| fail(&format!("{what} needs a number")))
        };
        match a.as_str() {
            "--triangles" => triangles = Some(num("--triangles") as usize),
            "--spp" => spp = num("--spp").max(1) as u32,
            "--width" => size = Some((num("--width") as u32, size.map_or(480, |s| s.1))),
            "--height" => size = Some((size.map_or(640, |s| s.0), num("--height") as u32)),
            "--bench" => {}
            other => {
                fail(&format!("unknown argument {other:?} (valid: --triangles, --spp, --width, --height)"))
            }
        }
    }
    let Some(path) = inlay_testkit::shared::find_or_skip("bench/scenes/bunny_sky.json") else { return };
    let mut scene = inlay_scene::load_scene(&path).unwrap_or_else(|e| fail(&e.to_string()));
    if let Some((w, h)) = size {
        scene.camera = scene.camera.rescaled(w, h);
    }
    let before_mesh = vm_hwm_bytes();
    if let Some(t) = triangles {
        // The bunny's bounding sphere.
        let mesh = scene.meshes.first_mut().unwrap_or_else(|| fail("bunny_sky has no mesh"));
        let (lo, hi) = mesh
            .positions
            .iter()
            .fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(lo, hi), p| (lo.min(*p), hi.max(*p)));
        let centre = (lo + hi) * 0.5;
        let radius = 0.5 * (hi - lo).min_element();
        let (positions, indices) = sphere(centre, radius, t);
        mesh.positions = positions.into();
        mesh.indices = indices.into();
        mesh.normals = None;
        mesh.uvs = None;
    }
    let tris: usize = scene.meshes.iter().map(|m| m.indices.len()).sum();
    let t0 = Instant::now();
    let rs = RenderScene::build(&scene, Visibility::All);
    let build_s = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let p = render(&rs, &RenderOptions { spp, seed: 0, ..Default::default() })
        .unwrap_or_else(|e| fail(&e.to_string()));
    let render_s = t1.elapsed().as_secs_f64();
    let pixels = p.width * p.height;
    let samples = pixels as f64 * spp as f64;
    let end = vm_hwm_bytes();
    println!(
        "{}",
        serde_json::json!({
            "triangles": tris, "width": p.width, "height": p.height, "pixels": pixels, "spp": spp,
            "build_s": build_s, "render_s": render_s, "s_per_msample": render_s / samples * 1e6,
            "peak_rss_before_mesh": before_mesh, "peak_rss": end,
            "peak_rss_per_triangle": end.map(|e| e as f64 / tris as f64),
        })
    );
}
