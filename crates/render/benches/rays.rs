//! Ray throughput of inlay's BVH: build time and single-ray rates for the camera rays and
//! shadow rays of `bunny_sky`, over its bunny and over the bunny subdivided to 1.1M and 10M
//! triangles. With `--out DIR` it also writes each case's triangles, rays and inlay's answers
//! for the Embree 3 harness (`benches/embree/`), which traces the same rays; run both with
//! `bash benches/embree_rays.sh`.
//!
//! ```text
//! cargo bench -p inlay-render --bench rays -- [--out DIR] [--cases bunny,1m,10m] [--runs 3]
//! ```
//!
//! Rays: one camera ray through every pixel centre of bunny_sky's camera; from every first
//! hit (the bunny, or the scene's ground plane z = 0 where the camera ray misses it) one
//! shadow ray toward a cosine-distributed direction about the surface normal (unbounded: an
//! occlusion query toward the sky). Both sides trace them one at a time on one thread.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use glam::{DVec2, Vec3};
use inlay_render::bvh::Bvh;
use inlay_render::math::Ray;

/// One bench case: its name and each bunny triangle cut into k² triangles.
const CASES: [(&str, usize); 3] = [("bunny", 1), ("1m", 4), ("10m", 12)];

/// A ray as the file holds it: origin, direction, t_far.
#[derive(Clone, Copy)]
struct FileRay {
    o: Vec3,
    d: Vec3,
    t_far: f32,
}

struct Args {
    out: Option<PathBuf>,
    cases: Vec<String>,
    runs: usize,
}

fn parse_args() -> Result<Args, String> {
    let mut a = Args { out: None, cases: CASES.iter().map(|c| c.0.to_string()).collect(), runs: 3 };
    let mut it = std::env::args().skip(1);
    while let Some(arg) = it.next() {
        match arg.as_str() {
            "--out" => a.out = Some(it.next().ok_or("--out needs a folder")?.into()),
            "--cases" => {
                let list = it.next().ok_or("--cases needs a list")?;
                a.cases = list.split(',').map(str::to_string).collect();
                for c in &a.cases {
                    if !CASES.iter().any(|k| k.0 == c) {
                        let valid: Vec<&str> = CASES.iter().map(|k| k.0).collect();
                        return Err(format!("unknown case {c:?}; valid: {}", valid.join(", ")));
                    }
                }
            }
            "--runs" => {
                a.runs =
                    it.next().and_then(|n| n.parse().ok()).filter(|&n| n > 0).ok_or("--runs needs N ≥ 1")?
            }
            // `cargo bench` passes --bench.
            "--bench" => {}
            other => return Err(format!("unknown argument {other:?}")),
        }
    }
    Ok(a)
}

/// Each triangle cut into k² triangles (a regular grid in its barycentric coordinates).
fn subdivide(tris: &[[Vec3; 3]], k: usize) -> Vec<[Vec3; 3]> {
    if k == 1 {
        return tris.to_vec();
    }
    let mut out = Vec::with_capacity(tris.len() * k * k);
    let kf = k as f32;
    for t in tris {
        let p = |i: usize, j: usize| t[0] + (t[1] - t[0]) * (i as f32 / kf) + (t[2] - t[0]) * (j as f32 / kf);
        for i in 0..k {
            for j in 0..k - i {
                out.push([p(i, j), p(i + 1, j), p(i, j + 1)]);
                if i + j + 1 < k {
                    out.push([p(i + 1, j), p(i + 1, j + 1), p(i, j + 1)]);
                }
            }
        }
    }
    out
}

/// A direction about `n` with density cos θ / π (Malley's method).
fn cosine_about(n: Vec3, u1: f32, u2: f32) -> Vec3 {
    let r = u1.sqrt();
    let phi = std::f32::consts::TAU * u2;
    let (t, b) = n.any_orthonormal_pair();
    (t * (r * phi.cos()) + b * (r * phi.sin()) + n * (1.0 - u1).max(0.0).sqrt()).normalize()
}

fn secs_min(runs: usize, mut f: impl FnMut() -> f64) -> (f64, Vec<f64>) {
    let all: Vec<f64> = (0..runs).map(|_| f()).collect();
    (all.iter().copied().fold(f64::INFINITY, f64::min), all)
}

fn put_rays(w: &mut impl Write, rays: &[FileRay]) -> std::io::Result<()> {
    w.write_all(&(rays.len() as u64).to_le_bytes())?;
    for r in rays {
        for v in [r.o.x, r.o.y, r.o.z, r.d.x, r.d.y, r.d.z, r.t_far] {
            w.write_all(&v.to_le_bytes())?;
        }
    }
    Ok(())
}

/// Writes the case for the Embree harness (format in `benches/embree/embree_rays.c`).
fn write_case(
    path: &Path,
    tris: &[[Vec3; 3]],
    camera: &[FileRay],
    camera_t: &[f32],
    shadow: &[FileRay],
    occluded: &[bool],
) -> std::io::Result<()> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    w.write_all(b"INLAYRAY")?;
    w.write_all(&1u32.to_le_bytes())?;
    w.write_all(&(tris.len() as u64).to_le_bytes())?;
    for t in tris {
        for p in t {
            for v in p.to_array() {
                w.write_all(&v.to_le_bytes())?;
            }
        }
    }
    put_rays(&mut w, camera)?;
    for t in camera_t {
        w.write_all(&t.to_le_bytes())?;
    }
    put_rays(&mut w, shadow)?;
    w.write_all(&occluded.iter().map(|&o| o as u8).collect::<Vec<u8>>())?;
    w.flush()
}

fn main() {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("rays bench: {e}");
            std::process::exit(2);
        }
    };
    let Some(scene_path) = inlay_testkit::shared::find_or_skip("bench/scenes/bunny_sky.json") else {
        return;
    };
    let scene = match inlay_scene::load_scene(&scene_path) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("rays bench: {}: {e}", scene_path.display());
            std::process::exit(1);
        }
    };
    let base: Vec<[Vec3; 3]> = scene
        .meshes
        .iter()
        .flat_map(|m| m.indices.iter().map(|t| t.map(|i| m.positions[i as usize])))
        .collect();
    let cam = &scene.camera;
    let centre = cam.center_world().as_vec3();
    let (w, h) = (cam.width as usize, cam.height as usize);
    let camera_rays: Vec<FileRay> = (0..w * h)
        .map(|i| {
            let px = DVec2::new((i % w) as f64, (i / w) as f64);
            FileRay { o: centre, d: cam.ray_direction_world(px).normalize().as_vec3(), t_far: f32::INFINITY }
        })
        .collect();
    if let Some(d) = &args.out {
        if let Err(e) = std::fs::create_dir_all(d) {
            eprintln!("rays bench: {}: {e}", d.display());
            std::process::exit(1);
        }
    }
    println!(
        "{:<6} {:>10} {:>9} {:>9} {:>12} {:>12} {:>9}",
        "case", "triangles", "build s", "B/tri", "camera Mr/s", "shadow Mr/s", "hit %"
    );
    for &(name, k) in CASES.iter().filter(|c| args.cases.iter().any(|n| n == c.0)) {
        let tris = subdivide(&base, k);
        let mut bvh = None;
        let (build_s, build_runs) = secs_min(args.runs, || {
            drop(bvh.take());
            let t0 = Instant::now();
            bvh = Some(Bvh::build(&tris));
            t0.elapsed().as_secs_f64()
        });
        let bvh = bvh.expect("built at least once");
        // Camera rays, then shadow rays from their first hits.
        let trace_camera = || -> Vec<f32> {
            camera_rays
                .iter()
                .map(|r| {
                    let ray = Ray { o: r.o, d: r.d, time: 0.0 };
                    bvh.intersect(&ray, r.t_far).map_or(f32::INFINITY, |hit| hit.t)
                })
                .collect()
        };
        let camera_t = trace_camera();
        let mut rng = inlay_core::rng::Pcg32::new(7, 1);
        let shadow: Vec<FileRay> = camera_rays
            .iter()
            .zip(&camera_t)
            .filter_map(|(r, &t)| {
                let (p, n) = if t.is_finite() {
                    let hit = bvh.intersect(&Ray { o: r.o, d: r.d, time: 0.0 }, r.t_far)?;
                    let tri = tris[hit.prim as usize];
                    let n = (tri[1] - tri[0]).cross(tri[2] - tri[0]).normalize();
                    (r.o + r.d * t, if n.dot(r.d) > 0.0 { -n } else { n })
                } else if r.d.z < 0.0 {
                    (r.o + r.d * (-r.o.z / r.d.z), Vec3::Z)
                } else {
                    return None;
                };
                let d = cosine_about(n, rng.next_f32(), rng.next_f32());
                Some(FileRay { o: p + n * 1e-4, d, t_far: f32::INFINITY })
            })
            .collect();
        let trace_shadow = || -> Vec<bool> {
            shadow.iter().map(|r| bvh.occluded(&Ray { o: r.o, d: r.d, time: 0.0 }, r.t_far)).collect()
        };
        let occluded = trace_shadow();
        let (camera_s, camera_runs) = secs_min(args.runs, || {
            let t0 = Instant::now();
            std::hint::black_box(trace_camera());
            t0.elapsed().as_secs_f64()
        });
        let (shadow_s, shadow_runs) = secs_min(args.runs, || {
            let t0 = Instant::now();
            std::hint::black_box(trace_shadow());
            t0.elapsed().as_secs_f64()
        });
        let hits = camera_t.iter().filter(|t| t.is_finite()).count();
        let bytes = bvh.memory_bytes() as f64 / tris.len() as f64;
        println!(
            "{name:<6} {:>10} {build_s:>9.3} {bytes:>9.1} {:>12.2} {:>12.2} {:>9.2}",
            tris.len(),
            camera_rays.len() as f64 / camera_s / 1e6,
            shadow.len() as f64 / shadow_s / 1e6,
            100.0 * hits as f64 / camera_rays.len() as f64
        );
        let json = serde_json::json!({
            "case": name, "triangles": tris.len(), "build_s": build_runs, "bvh_bytes_per_triangle": bytes,
            "camera_rays": camera_rays.len(), "camera_s": camera_runs, "camera_hits": hits,
            "shadow_rays": shadow.len(), "shadow_s": shadow_runs,
            "shadow_occluded": occluded.iter().filter(|&&o| o).count(),
        });
        eprintln!("{json}");
        if let Some(d) = &args.out {
            let path = d.join(format!("{name}.rays"));
            if let Err(e) = write_case(&path, &tris, &camera_rays, &camera_t, &shadow, &occluded) {
                eprintln!("rays bench: {}: {e}", path.display());
                std::process::exit(1);
            }
        }
    }
}
