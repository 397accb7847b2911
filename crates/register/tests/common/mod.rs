//! Fixtures with known truth: a model placed at a known pose, scanned from one or two
//! cameras (z-buffer visibility, faces toward the camera), with noise and outliers.
#![allow(dead_code)]

use std::time::Instant;

use glam::{DMat3, DVec3};
use inlay_core::PinholeCamera;
use inlay_register::rng::Rng;
use inlay_register::{register, Model, PointCloud, Pose, RegisterError, RegisterSettings};

/// The test box: 12 × 8 × 6 cm, centred on its origin.
pub fn test_box() -> Model {
    Model::cuboid(DVec3::new(-0.06, -0.04, -0.03), DVec3::new(0.06, 0.04, 0.03))
}

/// The proper rotations that map the test box onto itself.
pub fn box_symmetries() -> Vec<DMat3> {
    vec![
        DMat3::IDENTITY,
        DMat3::from_rotation_x(std::f64::consts::PI),
        DMat3::from_rotation_y(std::f64::consts::PI),
        DMat3::from_rotation_z(std::f64::consts::PI),
    ]
}

/// The bunny (Stanford), turned Z up, or why it is absent.
pub fn bunny(file: &str) -> Option<Model> {
    let path = match inlay_testkit::shared::shared_path(format!("data/meshes/stanford_bunny/{file}")) {
        Ok(p) => p,
        Err(why) => {
            println!("skipped: the bunny: {why}");
            return None;
        }
    };
    let m = inlay_register::load_model(&path, inlay_register::Units::M).expect("the bunny loads");
    // The scan's Y is up: turn it +90° about X so that +Z is up.
    Some(m.transformed(&Pose::new(DMat3::from_rotation_x(std::f64::consts::FRAC_PI_2), DVec3::ZERO)))
}

/// A camera `dist` from `target` at azimuth `az_deg` and elevation `el_deg`.
pub fn camera(target: DVec3, az_deg: f64, el_deg: f64, dist: f64, width: u32, fx: f64) -> PinholeCamera {
    let (a, e) = (az_deg.to_radians(), el_deg.to_radians());
    let eye = target + DVec3::new(e.cos() * a.cos(), e.cos() * a.sin(), e.sin()) * dist;
    PinholeCamera::look_at(width, width * 3 / 4, fx, eye, target, DVec3::Z)
}

/// What a scan holds.
#[derive(Clone, Copy, Debug)]
pub struct Scan {
    /// Gaussian noise per axis (m).
    pub noise_m: f64,
    /// Fraction of all points that are outliers (uniform in the scan's grown bounds).
    pub outliers: f64,
    /// Add the ground plane Z = 0 (a 0.6 m square) to the scanned scene.
    pub table: bool,
    /// Camera azimuths (deg).
    pub views: &'static [f64],
    /// Image width (px); height = 3/4.
    pub width: u32,
}

/// Scans `model` placed at `truth` (world_from_model).
pub fn scan(model: &Model, truth: &Pose, sc: &Scan, seed: u64) -> PointCloud {
    let mut world = model.transformed(truth);
    if sc.table {
        let base = world.positions.len() as u32;
        let c = truth.t;
        for (x, y) in [(-0.3, -0.3), (0.3, -0.3), (0.3, 0.3), (-0.3, 0.3)] {
            world.positions.push(DVec3::new(c.x + x, c.y + y, 0.0));
        }
        world.triangles.push([base, base + 1, base + 2]);
        world.triangles.push([base, base + 2, base + 3]);
    }
    let mut pts = Vec::new();
    let mut nrm = Vec::new();
    for (k, &az) in sc.views.iter().enumerate() {
        let cam = camera(truth.t, az, 40.0, 0.5, sc.width, sc.width as f64 * 0.9);
        let s = inlay_register::raster::simulate_scan(&world, &cam, sc.noise_m, seed * 31 + k as u64);
        pts.extend(s.points);
        nrm.extend(s.normals.unwrap());
    }
    // Outliers uniform in the bounds of the scanned points grown by a quarter of their size
    // per side.
    let mut rng = Rng::new(seed ^ 0xABCD);
    let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
    for p in &pts {
        lo = lo.min(*p);
        hi = hi.max(*p);
    }
    let g = (hi - lo) * 0.25;
    let (lo, hi) = (lo - g, hi + g);
    let n_out = (pts.len() as f64 * sc.outliers / (1.0 - sc.outliers)).round() as usize;
    for _ in 0..n_out {
        pts.push(lo + (hi - lo) * DVec3::new(rng.f64(), rng.f64(), rng.f64()));
        let n = DVec3::new(rng.normal(), rng.normal(), rng.normal()).normalize_or(DVec3::Z);
        nrm.push(n);
    }
    PointCloud { points: pts, normals: Some(nrm), colours: None }
}

/// Rotation (deg) and translation (m) errors, the best over the model's symmetries.
pub fn pose_error(est: &Pose, truth: &Pose, symmetries: &[DMat3]) -> (f64, f64) {
    symmetries
        .iter()
        .map(|s| est.distance(&Pose::new(truth.r * *s, truth.t)))
        .fold((f64::INFINITY, f64::INFINITY), |a, b| if b.0 < a.0 { b } else { a })
}

/// A random truth: yaw uniform, `tilt_deg` about a random horizontal axis, placed at `t`.
pub fn random_truth(rng: &mut Rng, tilt_deg: f64, t: DVec3) -> Pose {
    let yaw = rng.f64() * std::f64::consts::TAU;
    let axis_az = rng.f64() * std::f64::consts::TAU;
    let axis = DVec3::new(axis_az.cos(), axis_az.sin(), 0.0);
    let tilt = (rng.f64() * 2.0 - 1.0) * tilt_deg.to_radians();
    Pose::new(DMat3::from_axis_angle(axis, tilt) * DMat3::from_rotation_z(yaw), t)
}

/// The outcome of 20 runs.
pub struct Trials {
    /// (rotation error deg, translation error mm, seconds) per run.
    pub runs: Vec<Result<(f64, f64, f64), String>>,
}

impl Trials {
    /// Runs within `deg` and `mm`.
    pub fn good(&self, deg: f64, mm: f64) -> usize {
        self.runs.iter().filter(|r| r.as_ref().is_ok_and(|&(a, t, _)| a <= deg && t <= mm)).count()
    }

    /// Prints median and worst errors and times.
    pub fn report(&self, name: &str) {
        let ok: Vec<&(f64, f64, f64)> = self.runs.iter().filter_map(|r| r.as_ref().ok()).collect();
        let stat = |f: fn(&(f64, f64, f64)) -> f64| {
            let mut v: Vec<f64> = ok.iter().map(|r| f(r)).collect();
            v.sort_by(f64::total_cmp);
            if v.is_empty() {
                (f64::NAN, f64::NAN)
            } else {
                (v[v.len() / 2], v[v.len() - 1])
            }
        };
        let (rm, rw) = stat(|r| r.0);
        let (tm, tw) = stat(|r| r.1);
        let (sm, sw) = stat(|r| r.2);
        println!(
            "{name}: {} of {} within 2 mm and 0.5°; rotation median {rm:.4}° worst {rw:.4}°; translation median {tm:.3} mm worst {tw:.3} mm; time median {:.0} ms worst {:.0} ms",
            self.good(0.5, 2.0),
            self.runs.len(),
            sm * 1000.0,
            sw * 1000.0
        );
        for (i, r) in self.runs.iter().enumerate() {
            if let Err(e) = r {
                println!("  run {i}: {e}");
            } else if let Ok((a, t, _)) = r {
                if *a > 0.5 || *t > 2.0 {
                    println!("  run {i}: {a:.3}° {t:.3} mm");
                }
            }
        }
    }
}

/// 20 registrations of `model` from random truths.
#[allow(clippy::too_many_arguments)]
pub fn trials(
    model: &Model,
    sym: &[DMat3],
    sc: &Scan,
    settings: &RegisterSettings,
    seed: u64,
    truth_of: impl Fn(&mut Rng) -> Pose,
    near: bool,
) -> Trials {
    let mut rng = Rng::new(seed);
    let runs = (0..20)
        .map(|k| {
            let truth = truth_of(&mut rng);
            let cloud = scan(model, &truth, sc, seed * 100 + k);
            let mut s = settings.clone();
            if near {
                s.near_xy = Some(glam::DVec2::new(truth.t.x + 0.02, truth.t.y - 0.01));
            }
            let t0 = Instant::now();
            let r: Result<_, RegisterError> = register(model, &cloud, &s);
            let dt = t0.elapsed().as_secs_f64();
            r.map(|reg| {
                let (deg, m) = pose_error(&reg.pose, &truth, sym);
                (deg, m * 1000.0, dt)
            })
            .map_err(|e| e.to_string())
        })
        .collect();
    Trials { runs }
}
