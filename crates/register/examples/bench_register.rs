//! Timing of a registration at the size the issue sets: the Stanford bunny (69,451
//! triangles) placed on 300k measured points (two simulated scans with 2 mm noise, 30 %
//! outliers), from a random pose. Writes the points and the truth for the Open3D comparison
//! (`benches/open3d_register.py`).
//!
//! `cargo run --release -p inlay-register --example bench_register [-- OUT_DIR]`

use std::time::Instant;

use glam::{DMat3, DVec3};
use inlay_core::PinholeCamera;
use inlay_register::rng::Rng;
use inlay_register::{load_model, register, PointCloud, Pose, RegisterSettings, Units};

fn main() {
    let out = std::env::args()
        .nth(1)
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| "target/bench_register".into());
    let shared = std::env::var_os("INLAY_SHARED")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared"));
    let mesh = shared
        .join("data/meshes/stanford_bunny")
        .join(std::env::var("BENCH_MODEL").unwrap_or("bun_zipper.ply".into()));
    if !mesh.is_file() {
        println!("skipped: {} is absent", mesh.display());
        return;
    }
    let t0 = Instant::now();
    let model = load_model(&mesh, Units::M).expect("the bunny loads");
    let load_s = t0.elapsed().as_secs_f64();
    let mut rng = Rng::new(42);
    let yaw = rng.f64() * std::f64::consts::TAU;
    let truth = Pose::new(
        DMat3::from_rotation_z(yaw)
            * DMat3::from_rotation_x(
                std::env::var("BENCH_TILT").ok().and_then(|v| v.parse().ok()).unwrap_or(1.4),
            ),
        DVec3::new(0.05, -0.1, 0.08),
    );
    let world = model.transformed(&truth);
    let (lo, hi) = world.bounds();
    let centre = (lo + hi) * 0.5;
    let mut pts = Vec::new();
    let mut nrm = Vec::new();
    for (k, az) in [-60.0f64, 20.0].iter().enumerate() {
        let (a, e) = (az.to_radians(), 40f64.to_radians());
        let eye = centre + DVec3::new(e.cos() * a.cos(), e.cos() * a.sin(), e.sin()) * 0.5;
        let cam = PinholeCamera::look_at(1480, 1110, 1330.0, eye, centre, DVec3::Z);
        let s = inlay_register::raster::simulate_scan(
            &world,
            &cam,
            std::env::var("BENCH_NOISE").ok().and_then(|v| v.parse().ok()).unwrap_or(0.002),
            k as u64,
        );
        pts.extend(s.points);
        nrm.extend(s.normals.unwrap());
    }
    let target: usize = std::env::var("BENCH_POINTS").ok().and_then(|v| v.parse().ok()).unwrap_or(300_000);
    let outlier_fraction: f64 =
        std::env::var("BENCH_OUTLIERS").ok().and_then(|v| v.parse().ok()).unwrap_or(0.3);
    let inl = pts.len().min((target as f64 * (1.0 - outlier_fraction)).round() as usize);
    pts.truncate(inl);
    nrm.truncate(inl);
    let g = (hi - lo) * 0.25;
    while pts.len() < inl + ((inl as f64) * outlier_fraction / (1.0 - outlier_fraction)).round() as usize {
        pts.push(lo - g + (hi - lo + 2.0 * g) * DVec3::new(rng.f64(), rng.f64(), rng.f64()));
        nrm.push(DVec3::new(rng.normal(), rng.normal(), rng.normal()).normalize_or(DVec3::Z));
    }
    let cloud = PointCloud { points: pts, normals: Some(nrm), colours: None };
    std::fs::create_dir_all(&out).unwrap();
    inlay_io::write_point_cloud(&out.join("points.ply"), &cloud, "").unwrap();
    let m = truth.matrix().transpose().to_cols_array_2d();
    std::fs::write(
        out.join("truth.json"),
        format!(
            "{{\"world_from_model\": {m:?}, \"model\": {:?}, \"inliers\": {inl}}}\n",
            mesh.display().to_string()
        ),
    )
    .unwrap();
    println!(
        "model {} triangles, {} points ({} on the bunny, {} outliers); threads {}",
        model.triangles.len(),
        cloud.points.len(),
        inl,
        cloud.points.len() - inl,
        rayon::current_num_threads()
    );
    let mut s = RegisterSettings::default();
    if let Some(n) = std::env::var("BENCH_ICP_POINTS").ok().and_then(|v| v.parse().ok()) {
        s.icp_points = n;
    }
    if let Some(k) = std::env::var("BENCH_KEEP").ok().and_then(|v| v.parse().ok()) {
        s.keep = k;
    }
    if std::env::var_os("BENCH_CHECK").is_some() {
        let samples = model.sample_surface(40_000, 1);
        let index = inlay_register::icp::ModelIndex::new(&samples, model.area());
        let f = inlay_register::icp::evaluate(&index, &cloud.points, &truth, 0.006, 0.0003);
        println!(
            "at the truth: matched {} inliers {} rms {:.3} mm sigma {:.3} mm",
            f.matched,
            f.inliers,
            f.rms_m * 1e3,
            f.sigma_m * 1e3
        );
    }
    let mut times = Vec::new();
    let mut cpu = Vec::new();
    for _ in 0..std::env::var("BENCH_RUNS").ok().and_then(|v| v.parse().ok()).unwrap_or(5) {
        let (t, c) = (Instant::now(), cpu_s());
        let r = register(&model, &cloud, &s).expect("registers");
        times.push(t.elapsed().as_secs_f64());
        cpu.push(cpu_s() - c);
        let (deg, dt) = r.pose.distance(&truth);
        println!(
            "  {:.3} s: error {:.4}° {:.3} mm; rms {:.3} mm, inliers {:.1} %, σ t {:.3?} mm, σ r {:.4?}°",
            times.last().unwrap(),
            deg,
            dt * 1000.0,
            r.rms_m * 1000.0,
            r.inlier_fraction * 100.0,
            r.sigma_translation_mm,
            r.sigma_rotation_deg
        );
        if std::env::var_os("BENCH_POSE").is_some() {
            // Every bit of the pose, to compare runs (thread counts).
            let m = r.pose.matrix().to_cols_array();
            let bits: Vec<String> = [0, 1, 2, 4, 5, 6, 8, 9, 10, 12, 13, 14]
                .iter()
                .map(|&k| format!("{:016x}", m[k].to_bits()))
                .collect();
            println!("    pose bits: {}", bits.join(" "));
        }
        let laps: Vec<String> = r.timings.iter().map(|(n, t)| format!("{n} {:.0}", t * 1000.0)).collect();
        println!("    ms: {}", laps.join(", "));
    }
    times.sort_by(f64::total_cmp);
    cpu.sort_by(f64::total_cmp);
    let t = Instant::now();
    let again = inlay_io::read_point_cloud(&out.join("points.ply")).unwrap();
    let read_s = t.elapsed().as_secs_f64();
    assert_eq!(again.points.len(), cloud.points.len());
    println!(
        "register: median {:.3} s, best {:.3} s, CPU (user + system, all threads) median {:.3} s (model load {load_s:.3} s, PLY read {read_s:.3} s); points in {}",
        times[times.len() / 2],
        times[0],
        cpu[cpu.len() / 2],
        out.display()
    );
}

/// CPU time of the process so far (user + system, every thread; Linux's `/proc/self/stat`,
/// clock ticks of 10 ms), or 0 elsewhere.
fn cpu_s() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else { return 0.0 };
    // After the command name (in parentheses) come the state (field 3) … utime (14), stime (15).
    let rest = stat.rsplit_once(')').map_or("", |r| r.1);
    let f: Vec<&str> = rest.split_whitespace().collect();
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (tick(11) + tick(12)) / 100.0
}
